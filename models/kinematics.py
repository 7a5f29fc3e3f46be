"""Kinematics of the two-link planar arm: eqs. (8), (9), (47), (48).

    X = h(q) = [l1 cos q1 + l2 cos(q1+q2), l1 sin q1 + l2 sin(q1+q2)]   (47)
    dX/dt = J(q) qd                                                   (9, 48)

Each quantity has a plain-float kernel (``*_xy``, ``*_entries``: tuples of
floats, for the controllers' and FMUs' inner loops) and a NumPy form with
Robotics-Toolbox names (``fkine``, ``jacob0``, ``jacob_dot``, ``ikine``).
"""

from __future__ import annotations

import math

import numpy as np

cos, sin = math.cos, math.sin


class WorkspaceError(ValueError):
    """A task-space point that the arm cannot reach."""


def fkine_xy(q1: float, q2: float, l1: float, l2: float) -> tuple[float, float]:
    """Tool-centre point (x, y) [m], eq. (47)."""
    q12 = q1 + q2
    return l1 * cos(q1) + l2 * cos(q12), l1 * sin(q1) + l2 * sin(q12)


def jacobian_entries(q1: float, q2: float, l1: float, l2: float):
    """(J11, J12, J21, J22) [m/rad] of eq. (48)."""
    s12, c12 = sin(q1 + q2), cos(q1 + q2)
    return (-l1 * sin(q1) - l2 * s12, -l2 * s12, l1 * cos(q1) + l2 * c12, l2 * c12)


def jacobian_dot_entries(q1, q2, qd1, qd2, l1, l2):
    """Entries of dJ/dt [m/(rad s)] along the motion, time derivative of eq. (48)."""
    w12 = qd1 + qd2
    s12, c12 = sin(q1 + q2), cos(q1 + q2)
    return (-l1 * cos(q1) * qd1 - l2 * c12 * w12, -l2 * c12 * w12,
            -l1 * sin(q1) * qd1 - l2 * s12 * w12, -l2 * s12 * w12)


def ikine_angles(x: float, y: float, l1: float, l2: float, elbow: str = "up"):
    """(q1, q2) [rad] that put the tool at (x, y) [m]; inverse of eq. (47).

    ``elbow="up"`` is the branch q2 > 0 (the paper's, NOTES.md), ``"down"``
    the branch q2 < 0. Raises :class:`WorkspaceError` outside the annulus
    |l1 - l2| <= |X| <= l1 + l2.
    """
    if elbow not in ("up", "down"):
        raise ValueError(f"elbow must be 'up' or 'down', not {elbow!r}")
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        raise WorkspaceError(
            f"point ({x:.6g}, {y:.6g}) m at distance {math.hypot(x, y):.6g} m is outside "
            f"the workspace [{abs(l1 - l2):.6g}, {l1 + l2:.6g}] m of links "
            f"l1={l1:.6g}, l2={l2:.6g}")
    q2 = math.acos(c2) if elbow == "up" else -math.acos(c2)
    return math.atan2(y, x) - math.atan2(l2 * sin(q2), l1 + l2 * cos(q2)), q2


def fkine(q, l1: float, l2: float) -> np.ndarray:
    """Tool-centre point X [m], eq. (47)."""
    return np.array(fkine_xy(q[0], q[1], l1, l2))


def jacob0(q, l1: float, l2: float) -> np.ndarray:
    """Analytical Jacobian J(q) [m/rad], eq. (48)."""
    return np.array(jacobian_entries(q[0], q[1], l1, l2)).reshape(2, 2)


def jacob_dot(q, qd, l1: float, l2: float) -> np.ndarray:
    """dJ/dt [m/(rad s)] along the motion."""
    return np.array(jacobian_dot_entries(q[0], q[1], qd[0], qd[1], l1, l2)).reshape(2, 2)


def manipulability(q, l1: float, l2: float) -> float:
    """Singularity measure |det J(q)| = l1 l2 |sin q2| [m^2]; zero at a singularity."""
    return abs(l1 * l2 * sin(q[1]))


def ikine(X, l1: float, l2: float, elbow: str = "up") -> np.ndarray:
    """Joint angles q [rad] for the tool at X [m]; see :func:`ikine_angles`."""
    return np.array(ikine_angles(float(X[0]), float(X[1]), l1, l2, elbow))
