"""Desired task-space path of Section 5 (NOTES.md).

A circle of radius 0.2 m centred at (0.8, 1.0) m, once in 2 s, starting at
(1.0, 1.0) m: X_d(t) = c + r [cos(w t), sin(w t)], w = 2 pi / T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Circle:
    """Circular path: centre [m], radius [m], period [s]."""

    cx: float = 0.8
    cy: float = 1.0
    radius: float = 0.2
    period: float = 2.0

    def __post_init__(self):
        if not (self.radius >= 0.0 and self.period > 0.0):
            raise ValueError(f"circle needs radius >= 0 and period > 0, got {self}")

    def __call__(self, t: float):
        """(X_d, dX_d/dt, d2X_d/dt2) at time t [s], each an (x, y) tuple."""
        w = 2.0 * math.pi / self.period
        c, s = math.cos(w * t), math.sin(w * t)
        r = self.radius
        return ((self.cx + r * c, self.cy + r * s),
                (-r * w * s, r * w * c),
                (-r * w * w * c, -r * w * w * s))
