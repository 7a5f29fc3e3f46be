"""Plots of a sweep: metrics against the step (log-log, unstable runs marked, thresholds
drawn), the stability map on the real step axis, the margin against the step.

Every picture reads the one verdict (orchestrator/outputs/verdict.py, through `stable.judge`) and
the headline maximum stable step of write_summary (`limits`), so a cell, a point and the
table never disagree.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: colours of the verdict (the map's cells, the points' markers)
COLOURS = {True: "#2ca02c", False: "#d62728", None: "#9e9e9e", "error": "#ffffff"}
NAMES = {True: "stable", False: "unstable", None: "not judged (too short)",
         "error": "could not start (see runs.csv: error)"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _state(r, stable):
    return "error" if r["status"] == "error" else stable.judge(r).stable


def plot_sweep(rows, out: Path, stable, label, config_of, limits: dict | None = None):
    """task_error_vs_step.png, current_error_vs_step.png, voltage_vs_step.png (a metric
    the runs have), stability_map.png."""
    plt = _plt()
    limits = limits or {}
    rows = [r for r in rows if r.get("phase") != "root"]  # the margin alone: no metrics
    configs = sorted({config_of(r) for r in rows}, key=label)
    for metric, name, ylabel, limit, unit in (
            ("max_task_error_mm", "task_error_vs_step.png", "max task error [mm]",
             stable.max_task_error_mm, "mm"),
            ("max_current_error_after_50ms_A", "current_error_vs_step.png",
             "max |i - i_d| after 50 ms [A]", stable.max_current_error_A, "A"),
            ("max_voltage_V", "voltage_vs_step.png", "max |u| [V]", stable.max_voltage_V,
             "V")):
        if not any(_num(r.get(metric)) for r in rows):
            continue  # a metric no run has (no motors, or runs shorter than 50 ms)
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        unstable_pts, missing = [], 0
        for k, cfg in enumerate(configs):
            mine = [r for r in rows if config_of(r) == cfg]
            pts = sorted((float(r["step_size"]), _num(r.get(metric)), _state(r, stable))
                         for r in mine if r["status"] == "ok")
            shown = [(h, v, s) for h, v, s in pts if v is not None and v > 0]
            missing += len(mine) - len(shown)
            if shown:
                ax.loglog([p[0] for p in shown], [p[1] for p in shown], "o-", ms=4,
                          color=f"C{k % 10}", label=label(cfg))
                unstable_pts += [(h, v) for h, v, s in shown if s is False]
        if unstable_pts:
            ax.plot(*zip(*unstable_pts), "x", color="k", ms=9, mew=2,
                    label="unstable run (the verdict)")
        ax.axhline(limit, color=COLOURS[False], ls="--", lw=1,
                   label=f"threshold of a stable run: {limit:g} {unit}")
        if missing:
            ax.set_title(f"{missing} run(s) without a value not shown (did not complete "
                         "or could not start)", fontsize=8)
        ax.set(xlabel="communication step [s]", ylabel=ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
    plot_stability_map(rows, out, stable, label, config_of, configs, limits)


def plot_stability_map(rows, out, stable, label, config_of, configs, limits):
    """Each run a square at its step (log axis) in its configuration's row, coloured by its
    verdict; the headline maximum stable step a black bar in the row."""
    from matplotlib.lines import Line2D

    plt = _plt()
    steps = sorted({float(r["step_size"]) for r in rows})
    fig, ax = plt.subplots(figsize=(8, 0.5 * len(configs) + 2.2))
    seen, beyond = set(), False
    for i, cfg in enumerate(configs):
        for r in rows:
            if config_of(r) != cfg:
                continue
            s = _state(r, stable)
            seen.add(s)
            ax.scatter([float(r["step_size"])], [i], marker="s", s=90, c=COLOURS[s],
                       edgecolors="k", linewidths=0.6, zorder=3)
        h = limits.get(cfg)
        mine = [float(r["step_size"]) for r in rows if config_of(r) == cfg]
        if h:
            ax.plot([h, h], [i - 0.38, i + 0.38], color="k", lw=2.5, zorder=4)
        elif mine and all(_state(r, stable) is True for r in rows if config_of(r) == cfg):
            beyond = True  # stable on the whole grid: the limit lies beyond its end
            ax.plot([max(mine) * 1.15], [i], ">", color="k", ms=9, zorder=4)
    ax.set_xscale("log")
    if steps:
        ax.set_xlim(steps[0] / 1.3, steps[-1] * 1.35)
    ax.set_ylim(len(configs) - 0.5, -0.5)
    ax.set_yticks(range(len(configs)), [label(c) for c in configs], fontsize=7)
    ax.set_xlabel("communication step [s] (log)")
    ax.grid(True, axis="x", which="both", alpha=0.3)
    handles = [Line2D([], [], marker="s", ls="", mfc=COLOURS[s], mec="k", ms=8,
                      label=NAMES[s]) for s in (True, False, None, "error") if s in seen]
    handles.append(Line2D([], [], color="k", lw=2.5, label="maximum stable step (the "
                          "headline of max_stable_step.csv)"))
    if beyond:
        handles.append(Line2D([], [], marker=">", ls="", color="k", ms=8,
                              label="stable on the whole grid: the limit lies beyond"))
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.25),
              ncol=2, frameon=False)
    ax.set_title("Verdict of every run (orchestrator/outputs/verdict.py)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "stability_map.png", dpi=110)
    plt.close(fig)


def plot_margins(rows, out: Path, label, config_of, limits: dict, monolithic: tuple,
                 by_period: bool = False):
    """margin_vs_step.png: each configuration's margin against its step, the monolithic
    reference's against its controller period (dashed: where the controller, not the
    co-simulation, is the limit), runs without a margin marked at the bottom;
    max_stable_step_vs_period.png (only with a controller-period axis): the maximum stable
    step against the controller period, co-simulation and monolithic."""
    from matplotlib.transforms import blended_transform_factory

    plt = _plt()
    configs = sorted({config_of(r) for r in rows}, key=label)
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    bottom = blended_transform_factory(ax.transData, ax.transAxes)
    none_unstable, none_na = [], []
    for k, cfg in enumerate(configs):
        mine = [r for r in rows if config_of(r) == cfg and r["status"] != "error"]
        pts = sorted((float(r["step_size"]), _num(r.get("stability_margin"))) for r in mine)
        for r in mine:
            if _num(r.get("stability_margin")) is None:
                why = str(r.get("margin_error") or "")
                (none_na if why.startswith(("no margin", "not applicable"))
                 else none_unstable).append(float(r["step_size"]))
        pts = [(h, m) for h, m in pts if m is not None]
        if not pts:
            continue
        mono = tuple(cfg[:2]) == monolithic
        ax.plot(*zip(*pts), "s--" if mono else "o-", color="k" if mono else f"C{k % 10}",
                label=label(cfg) + (" (against its controller period)" if mono else ""))
        h = limits.get(cfg)
        if h:
            ax.axvline(h, color="k" if mono else f"C{k % 10}", lw=0.8, ls=":")
    if none_unstable:
        ax.plot(none_unstable, [0.03] * len(none_unstable), "v", color=COLOURS[False],
                ms=8, transform=bottom, label="no margin: oscillating or failed (unstable)")
    if none_na:
        ax.plot(none_na, [0.03] * len(none_na), "v", color=COLOURS[None], ms=8,
                transform=bottom, label="no margin: not measured / not applicable")
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=10.0)
    ax.set(xlabel="communication step [s] (monolithic: controller period)",
           ylabel="stability margin = -growth rate [1/s]",
           title="> 0 stable; dotted: the maximum stable step")
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "margin_vs_step.png", dpi=110)
    plt.close(fig)
    stale = out / "max_stable_step_vs_period.png"
    if not by_period:  # no period axis: a figure against it would be one point
        if stale.exists():
            stale.unlink()
        return

    fig, ax = plt.subplots(figsize=(7, 4.5))
    drawn = False
    for cfg, h in sorted(limits.items(), key=lambda kv: label(kv[0])):
        if h is None:
            continue
        if tuple(cfg[:2]) == monolithic:
            ax.axvline(h, color="k", ls="--", label=label(cfg) + f": period < {h:.3g} s")
        else:
            period = cfg[3] if cfg[3] != "" else h  # at every step: the period is the step
            ax.plot([period], [h], "o", label=label(cfg))
        drawn = True
    lo, hi = ax.get_xlim() if drawn else (1e-5, 1e-3)
    ax.plot([lo, hi], [lo, hi], color="grey", lw=0.8, label="step = controller period")
    ax.set(xscale="log", yscale="log", xlabel="controller period [s]",
           ylabel="maximum stable step [s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(stale, dpi=110)
    plt.close(fig)


def _num(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None
