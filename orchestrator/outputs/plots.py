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
    """|q_d - q| [mrad] against time (Fig. 5)."""
    fig, ax = _plt().subplots(figsize=(7, 3.5))
    ax.plot(r["time"], 1e3 * np.hypot(r["q1_d"] - r["q1"], r["q2_d"] - r["q2"]), "C1")
    ax.set(xlabel="time [s]", ylabel="|q_d - q| [mrad]", title="Tracking error in joint space")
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


def plot_currents(r, path, title=""):
    """Motor currents against the desired currents (Figs. 7, 12)."""
    fig, ax = _plt().subplots(figsize=(7, 4))
    for k, c in ((1, "C0"), (2, "C1")):
        ax.plot(r["time"], r[f"i{k}"], c, label=f"i{k}")
        if _has(r, f"i{k}_d"):
            ax.plot(r["time"], r[f"i{k}_d"], c + "--", label=f"i{k}_d")
    ax.set(xlabel="time [s]", ylabel="current [A]", title="Tracking in the current loop")
    ax.legend()
    ax.grid(True, alpha=0.3)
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
        files.append(plot_signals(r, out / "voltages.png", ("u1", "u2"), "voltage [V]",
                                  "Control efforts", title))
    if _has(r, "i1", "i2"):
        files.append(plot_currents(r, out / "currents.png", title))
    if _has(r, "tau1", "tau2") and not _has(r, "u1"):
        files.append(plot_signals(r, out / "torques.png", ("tau1", "tau2"), "torque [N m]",
                                  "Joint torques", title))
    return files
