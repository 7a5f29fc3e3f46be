"""PNG plots of a run: the counterparts of the paper's figures.

One function per kind of figure, each taking a results array and a path;
:func:`plot_run` draws every kind the run has signals for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _has(r, *names):
    return all(n in r.dtype.names for n in names)


def _save(fig, path: Path, title: str) -> Path:
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    try:  # whole or not at all (a full disk leaves no empty .png)
        import io

        from ..common.jsonio import write_atomically

        png = io.BytesIO()
        fig.savefig(png, dpi=110, format="png")
        write_atomically(path, png.getvalue())
    finally:
        _plt().close(fig)
    return path


def plot_path(r, path, title="", extra=()):
    """End-effector path against the desired path (Figs. 1-3, 8, 9)."""
    fig, ax = _plt().subplots(figsize=(5.5, 5))
    if _has(r, "x_d", "y_d"):
        ax.plot(r["x_d"], r["y_d"], "k--", label="desired X_d")
    ax.plot(r["x"], r["y"], "C0", label="end effector X")
    for label, other in extra:
        ax.plot(other["x"], other["y"], ":", label=label)
    ax.set(xlabel="x [m]", ylabel="y [m]", title="End-effector position in task space")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    ax.grid(True, alpha=0.3)
    return _save(fig, path, title)


def plot_task_error(r, path, title=""):
    """|X_d - X| [mm] against time (Figs. 4, 10)."""
    fig, ax = _plt().subplots(figsize=(7, 3.5))
    ax.plot(r["time"], 1e3 * np.hypot(r["x_d"] - r["x"], r["y_d"] - r["y"]))
    ax.set(xlabel="time [s]", ylabel="|X_d - X| [mm]", title="Tracking error in task space")
    ax.grid(True, alpha=0.3)
    return _save(fig, path, title)


def plot_joint_error(r, path, title=""):
    """|q_hat_d - q| [mrad] against time (Fig. 5): against the controller's joint
    reference q_hat_d (eq. 33, the inverse kinematics of the controller's model of the arm),
    which is the true arm's q_d only when the model is exact (Simulation 2's model arm is
    1.1 times longer: its q_hat_d is not where the true arm should be)."""
    fig, ax = _plt().subplots(figsize=(7, 3.6))
    ax.plot(r["time"], 1e3 * np.hypot(r["q1_d"] - r["q1"], r["q2_d"] - r["q2"]), "C1")
    ax.set(xlabel="time [s]", ylabel="|q\u0302_d - q| [mrad]",
           title="Joint error against the controller's reference q\u0302_d (eq. 33)")
    ax.text(0.01, 0.97, "q\u0302_d: inverse kinematics of the controller's model arm; with "
            "imperfect kinematics\nit is not the true arm's q_d (the task error is the "
            "true tracking error)", transform=ax.transAxes, va="top", fontsize=7,
            color="#555")
    ax.grid(True, alpha=0.3)
    return _save(fig, path, title)


#: the start-up transient the zoomed panels leave out (the verdict's 50 ms)
STARTUP_S = 0.05


def _after_startup(r):
    t = r["time"]
    late = t >= t[0] + STARTUP_S
    return late if late.sum() > 2 else np.ones(len(t), bool)


def plot_voltages(r, path, title="", limit_V: float = 200.0):
    """The commands u1, u2 (Figs. 6, 11): the whole run with the verdict's voltage
    threshold, and below it the run after the start-up spike, scaled to what follows."""
    fig, (top, low) = _plt().subplots(2, 1, figsize=(7, 5.6), sharex=True,
                                      gridspec_kw={"height_ratios": [1, 1.4]})
    late = _after_startup(r)
    for n in ("u1", "u2"):
        top.plot(r["time"], r[n], label=n)
        low.plot(r["time"][late], r[n][late], label=n)
    peak = max(float(np.nanmax(np.abs(r[n]))) for n in ("u1", "u2"))
    for sign in (1, -1):
        top.axhline(sign * limit_V, color="#d62728", ls="--", lw=1,
                    label=f"\u00b1{limit_V:g} V: the verdict's threshold" if sign > 0
                    else None)
    top.set_ylim(-1.15 * max(peak, limit_V), 1.15 * max(peak, limit_V))
    top.set(ylabel="voltage [V]", title="Control efforts: the whole run")
    low.set(xlabel="time [s]", ylabel="voltage [V]",
            title=f"after the first {STARTUP_S * 1e3:g} ms (the start-up spike left out)")
    top.legend(fontsize=7, loc="upper right")
    for ax in (top, low):
        ax.grid(True, alpha=0.3)
    return _save(fig, path, title)


def plot_signals(r, path, names, ylabel, heading, title=""):
    """Signals against time: voltages (Figs. 6, 11), torques."""
    fig, ax = _plt().subplots(figsize=(7, 4))
    for n in names:
        ax.plot(r["time"], r[n], label=n)
    ax.set(xlabel="time [s]", ylabel=ylabel, title=heading)
    ax.legend()
    ax.grid(True, alpha=0.3)
    return _save(fig, path, title)


def plot_currents(r, path, title="", limit_A: float = 1.0):
    """Motor currents against the desired currents (Figs. 7, 12); with the desired
    currents, a second panel: |i - i_d| and the verdict's threshold after the first 50 ms."""
    both = _has(r, "i1_d", "i2_d")
    plt = _plt()
    if both:
        fig, (ax, err) = plt.subplots(2, 1, figsize=(7, 5.6), sharex=True)
    else:
        fig, ax = plt.subplots(figsize=(7, 4))
    for k, c in ((1, "C0"), (2, "C1")):
        ax.plot(r["time"], r[f"i{k}"], c, label=f"i{k}")
        if _has(r, f"i{k}_d"):
            ax.plot(r["time"], r[f"i{k}_d"], c + "--", label=f"i{k}_d")
    ax.set(ylabel="current [A]", title="Tracking in the current loop")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    if not both:
        ax.set_xlabel("time [s]")
        return _save(fig, path, title)
    t = r["time"]
    e = np.hypot(r["i1"] - r["i1_d"], r["i2"] - r["i2_d"])
    err.plot(t, e, "C2", label="|i - i_d|")
    err.axvspan(t[0], t[0] + STARTUP_S, color="#eeeeee",
                label=f"first {STARTUP_S * 1e3:g} ms: not judged")
    err.plot([t[0] + STARTUP_S, t[-1]], [limit_A, limit_A], color="#d62728", ls="--", lw=1,
             label=f"{limit_A:g} A: the verdict's threshold")
    late = _after_startup(r)
    top = max(float(np.nanmax(e[late])) if late.any() else 0.0, limit_A)
    err.set_ylim(0, 1.3 * top)
    err.set(xlabel="time [s]", ylabel="|i - i_d| [A]")
    err.legend(fontsize=7, loc="upper right")
    err.grid(True, alpha=0.3)
    return _save(fig, path, title)


def plot_run(r: np.ndarray, out: Path, title: str = "") -> list[Path]:
    out = Path(out)
    files = []
    if _has(r, "x", "y"):
        files.append(plot_path(r, out / "task_space_path.png", title))
    if _has(r, "x", "y", "x_d", "y_d"):
        files.append(plot_task_error(r, out / "task_error.png", title))
    if _has(r, "q1", "q2", "q1_d", "q2_d"):
        files.append(plot_joint_error(r, out / "joint_error.png", title))
    if _has(r, "u1", "u2"):
        files.append(plot_voltages(r, out / "voltages.png", title))
    if _has(r, "i1", "i2"):
        files.append(plot_currents(r, out / "currents.png", title))
    if _has(r, "tau1", "tau2") and not _has(r, "u1"):
        files.append(plot_signals(r, out / "torques.png", ("tau1", "tau2"), "torque [N m]",
                                  "Joint torques", title))
    return files


def plot_columns(r: np.ndarray, names=None, path=None, ax=None, title: str = ""):
    """Named columns of a results array against time: into ``path`` (a PNG), or onto
    ``ax`` (a matplotlib Axes) or a new figure, which is returned. ``names`` default to
    every column but time; a name not in the results is refused naming the columns.
    (fmpy.util.plot_result needs plotly, which robocosim does not install.)"""
    from ..common.errors import RobocosimError

    columns = [n for n in r.dtype.names if n != "time"]
    names = list(columns if names is None else [names] if isinstance(names, str) else names)
    if path is not None and Path(path).suffix.lower() != ".png":  # never PNG bytes in a .pdf
        raise RobocosimError(f"{path}: the plot is written as a PNG; name it .png")
    missing = [n for n in names if n not in r.dtype.names]
    if missing or not names:
        raise RobocosimError(f"no column {', '.join(repr(n) for n in missing)} in the "
                             f"results (columns: {', '.join(columns)})" if missing else
                             "no signal to plot: the results hold time alone")
    if ax is None:
        fig, ax = _plt().subplots(figsize=(7, 4))
    else:
        fig = ax.figure
    for n in names:
        ax.plot(r["time"], r[n], label=n)
    ax.set(xlabel="time [s]")
    ax.legend()
    ax.grid(True, alpha=0.3)
    if path is not None:
        return _save(fig, Path(path), title)
    return fig
