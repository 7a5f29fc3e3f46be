"""Figures of a robustness study: margins against the step, the Monte Carlo band, the
achievable front. One line per configuration apart from the step (algorithm, coupling,
controller, controller period)."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def group_of(row: dict, periods_follow_step: bool) -> str:
    """The label of a configuration without its step."""
    parts = [row["algorithm"], row["coupling"], row["controller"] or "scenario's controller"]
    parts.append("period = step" if periods_follow_step
                 else f"period {row['controller_period']:g} s")
    return "/".join(parts)


def _groups(rows, follow):
    out = {}
    for r in rows:
        out.setdefault(group_of(r, follow), []).append(r)
    return {g: sorted(rs, key=lambda r: r["step_size"]) for g, rs in sorted(out.items())}


def plot_margins(rows: list[dict], varies, criteria_text: str, follow: bool, out: Path):
    plt = _plt()
    fig, axes = plt.subplots(len(varies), 1, figsize=(7.5, 3.2 * len(varies)), squeeze=False)
    for ax, v in zip(axes[:, 0], varies):
        mine = [r for r in rows if r["parameter"] == v.name]
        for i, (label, rs) in enumerate(_groups(mine, follow).items()):
            colour = f"C{i % 10}"
            pts = [(r["step_size"], r["largest_passing"]) for r in rs
                   if r["kind"] in ("bisected", "at_least_hi")]
            if pts:
                ax.semilogx(*zip(*pts), "o-", color=colour, label=label)
            hi = [r["step_size"] for r in rs if r["kind"] == "at_least_hi"]
            if hi:
                ax.semilogx(hi, [v.hi] * len(hi), "^", color=colour, markersize=10,
                            label=f"{label}: >= HI")
            lo = [r["step_size"] for r in rs if r["kind"] == "below_lo"]
            if lo:
                ax.semilogx(lo, [v.lo] * len(lo), "v", color=colour, markersize=10,
                            label=f"{label}: < LO")
        for r in mine:  # what limited each margin: stability (red) or the metric
            why = str(r.get("limited_by") or "")
            y = {"below_lo": v.lo, "at_least_hi": v.hi}.get(r["kind"], r["largest_passing"])
            if y is None or not why or why.startswith("nothing"):
                continue
            where = " at LO" if r["kind"] == "below_lo" else " above"
            ax.annotate(("unstable" if why.startswith("stable") else
                         why.split(",")[0].split("=")[0] + " fails") + where,
                        (r["step_size"], y), textcoords="offset points", xytext=(0, 9),
                        ha="center", fontsize=7,
                        color="#d62728" if why.startswith("stable") else "0.3")
        ax.axhline(v.lo, color="0.6", ls=":", lw=1)
        ax.axhline(v.hi, color="0.6", ls=":", lw=1)
        ax.set(xlabel="communication step [s]", ylabel=f"margin of {v.name}",
               title=f"largest {v.name} meeting the criterion")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    _criterion_title(fig, criteria_text)
    path = out / "margins_vs_step.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_band(summary: list[dict], metric: str, criteria_text: str, follow: bool, out: Path):
    plt = _plt()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    q = [f"{metric}_q{p:02d}" for p in (5, 50, 95)]
    for i, (label, rs) in enumerate(_groups(summary, follow).items()):
        colour = f"C{i % 10}"
        h = [r["step_size"] for r in rs]
        lo, mid, hi = ([_finite(r[k]) for r in rs] for k in q)
        top.fill_between(h, lo, hi, color=colour, alpha=0.25, label=f"{label}: 5-95 %")
        top.plot(h, mid, "o-", color=colour, label=f"{label}: median")
        bottom.plot(h, [r["fraction_meeting"] for r in rs], "o-", color=colour, label=label)
    top.set_xscale("log")
    top.set_yscale("log")
    # a quantile that is infinite (runs that did not complete) leaves a gap
    top.set(ylabel=metric, title="Monte Carlo: tracking error, median and 5-95 % band")
    bottom.set(xlabel="communication step [s]", ylabel="fraction meeting", ylim=(-0.05, 1.05),
               title="fraction of runs meeting the criterion")
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    _criterion_title(fig, criteria_text)
    path = out / "monte_carlo_band.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_front(front: list[dict], metric: str, criteria_text: str, follow: bool, out: Path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    key = f"best_{metric}"
    for i, (label, rs) in enumerate(_groups(front, follow).items()):
        pts = [(r["step_size"], r[key]) for r in rs if r[key] is not None and r[key] > 0]
        none = [r["step_size"] for r in rs if r[key] is None]
        if pts:
            ax.loglog(*zip(*pts), "o-", color=f"C{i % 10}", label=label)
        if none:
            ax.plot([], [], "x", color=f"C{i % 10}",
                    label=f"{label}: none meets at {', '.join(f'{h:g}' for h in none)} s")
    ax.set(xlabel="communication step [s]", ylabel=f"best {metric}",
           title="achievable front: the best over the grid that meets the criterion")
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    _criterion_title(fig, criteria_text)
    path = out / "front.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _criterion_title(fig, criteria_text: str) -> None:
    fig.suptitle(textwrap.fill(f"criterion: {criteria_text}", 100), fontsize=8)
    fig.tight_layout()


def _finite(v):
    return v if isinstance(v, (int, float)) and math.isfinite(v) else math.nan
