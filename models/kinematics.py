"""Kinematics of the two-link planar arm: eqs. (8), (9), (47), (48).

    X = h(q) = [l1 cos q1 + l2 cos(q1+q2), l1 sin q1 + l2 sin(q1+q2)]   (47)
    dX/dt = J(q) qd                                                   (9, 48)
"""

from __future__ import annotations

import math

import numpy as np


class WorkspaceError(ValueError):
    """A task-space point that the arm cannot reach."""


def fkine(q, l1: float, l2: float) -> np.ndarray:
    """Tool-centre point X [m], eq. (47)."""
    q1, q12 = q[0], q[0] + q[1]
    return np.array([l1 * math.cos(q1) + l2 * math.cos(q12), l1 * math.sin(q1) + l2 * math.sin(q12)])


def jacob0(q, l1: float, l2: float) -> np.ndarray:
    """Analytical Jacobian J(q) [m/rad], eq. (48)."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])


def jacob_dot(q, qd, l1: float, l2: float) -> np.ndarray:
    """dJ/dt [m/(rad s)] along the motion, the time derivative of eq. (48)."""
    w1, w12 = qd[0], qd[0] + qd[1]
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([
        [-l1 * c1 * w1 - l2 * c12 * w12, -l2 * c12 * w12],
        [-l1 * s1 * w1 - l2 * s12 * w12, -l2 * s12 * w12],
    ])


def manipulability(q, l1: float, l2: float) -> float:
    """Singularity measure |det J(q)| = l1 l2 |sin q2| [m^2]; zero at a singularity."""
    return abs(l1 * l2 * math.sin(q[1]))


def ikine(X, l1: float, l2: float, elbow: str = "up") -> np.ndarray:
    """Joint angles q [rad] that put the tool at X [m]; inverse of eq. (47).

    ``elbow="up"`` is the branch q2 > 0 (the paper's, NOTES.md), ``"down"``
    the branch q2 < 0. Raises :class:`WorkspaceError` outside the annulus
    |l1 - l2| <= |X| <= l1 + l2.
    """
    if elbow not in ("up", "down"):
        raise ValueError(f"elbow must be 'up' or 'down', not {elbow!r}")
    x, y = float(X[0]), float(X[1])
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        r = math.hypot(x, y)
        raise WorkspaceError(
            f"point ({x:.6g}, {y:.6g}) m at distance {r:.6g} m is outside the workspace "
            f"[{abs(l1 - l2):.6g}, {l1 + l2:.6g}] m of links l1={l1:.6g}, l2={l2:.6g}"
        )
    q2 = math.acos(c2)
    if elbow == "down":
        q2 = -q2
    q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return np.array([q1, q2])
