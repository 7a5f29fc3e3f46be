"""PNG plots of a run: the counterparts of the paper's figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _has(r, *names):
    return all(n in r.dtype.names for n in names)


def plot_run(r: np.ndarray, out: Path, title: str = "") -> list[Path]:
    plt = _figure()
    t = r["time"]
    files = []

    def save(fig, name):
        fig.suptitle(title)
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)

    if _has(r, "x", "y"):  # Figs. 1, 2, 3, 8, 9
        fig, ax = plt.subplots(figsize=(5.5, 5))
        if _has(r, "x_d", "y_d"):
            ax.plot(r["x_d"], r["y_d"], "k--", label="desired X_d")
        ax.plot(r["x"], r["y"], "C0", label="end effector X")
        ax.set(xlabel="x [m]", ylabel="y [m]", title="End-effector position in task space")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend()
        ax.grid(True, alpha=0.3)
        save(fig, "task_space_path.png")
    if _has(r, "x", "y", "x_d", "y_d"):  # Figs. 4, 5, 10
        fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
        axes[0].plot(t, 1e3 * np.hypot(r["x_d"] - r["x"], r["y_d"] - r["y"]))
        axes[0].set(ylabel="|X_d - X| [mm]", title="Tracking error in task space")
        if _has(r, "q1", "q2", "q1_d", "q2_d"):
            axes[1].plot(t, 1e3 * np.hypot(r["q1_d"] - r["q1"], r["q2_d"] - r["q2"]), "C1")
            axes[1].set(ylabel="|q_d - q| [mrad]", title="Tracking error in joint space")
        axes[1].set(xlabel="time [s]")
        for ax in axes:
            ax.grid(True, alpha=0.3)
        save(fig, "tracking_errors.png")
    if _has(r, "u1", "u2"):  # Figs. 6, 11
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(t, r["u1"], label="u1")
        ax.plot(t, r["u2"], label="u2")
        ax.set(xlabel="time [s]", ylabel="voltage [V]", title="Control efforts")
        ax.legend()
        ax.grid(True, alpha=0.3)
        save(fig, "voltages.png")
    if _has(r, "i1", "i2"):  # Figs. 7, 12
        fig, ax = plt.subplots(figsize=(7, 4))
        for k, c in ((1, "C0"), (2, "C1")):
            ax.plot(t, r[f"i{k}"], c, label=f"i{k}")
            if _has(r, f"i{k}_d"):
                ax.plot(t, r[f"i{k}_d"], c + "--", label=f"i{k}_d")
        ax.set(xlabel="time [s]", ylabel="current [A]", title="Tracking in the current loop")
        ax.legend()
        ax.grid(True, alpha=0.3)
        save(fig, "currents.png")
    if _has(r, "tau1", "tau2") and not _has(r, "u1"):
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(t, r["tau1"], label="tau1")
        ax.plot(t, r["tau2"], label="tau2")
        ax.set(xlabel="time [s]", ylabel="torque [N m]", title="Joint torques")
        ax.legend()
        ax.grid(True, alpha=0.3)
        save(fig, "torques.png")
    return files
