"""Permanent-magnet DC motors, electrical subsystem: eq. (1) and tau = H i (eq. 2).

    L di/dt + R i + Kb qd = u          (1)
    tau = H i                          (2, right-hand side)

All matrices are diagonal, so every channel is an independent first-order
system; parameters are stored per channel.

Default parameters (paper, Section 5): R = 1 ohm, Kb = 1 V s/rad,
L = 0.025 H, H = 10 N m/A for each of the two motors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def _pair(value: float) -> tuple[float, float]:
    return (float(value), float(value))


@dataclass(frozen=True)
class MotorParameters:
    """Per-channel motor parameters.

    | name | unit    | paper value |
    |------|---------|-------------|
    | L    | H       | 0.025       |
    | R    | ohm     | 1           |
    | Kb   | V s/rad | 1           |
    | H    | N m/A   | 10          |
    """

    L: tuple[float, ...] = field(default_factory=lambda: _pair(0.025))
    R: tuple[float, ...] = field(default_factory=lambda: _pair(1.0))
    Kb: tuple[float, ...] = field(default_factory=lambda: _pair(1.0))
    H: tuple[float, ...] = field(default_factory=lambda: _pair(10.0))

    def __post_init__(self):
        n = len(self.L)
        for name in ("L", "R", "Kb", "H"):
            values = tuple(float(v) for v in getattr(self, name))
            if len(values) != n:
                raise ValueError(f"motor parameter {name} has {len(values)} channels, L has {n}")
            object.__setattr__(self, name, values)
        for name in ("L", "R", "H"):
            for k, v in enumerate(getattr(self, name)):
                if not (math.isfinite(v) and v > 0.0):
                    raise ValueError(f"motor parameter {name}{k + 1} (motor {k + 1}'s {name}) "
                                     f"= {v!r} must be finite and > 0")
        for k, v in enumerate(self.Kb):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"motor parameter Kb{k + 1} (motor {k + 1}'s Kb) = {v!r} "
                                 "must be finite and >= 0")

    @property
    def n(self) -> int:
        return len(self.L)

    def scaled(self, factor: float) -> MotorParameters:
        """The same motors with L, R and Kb times `factor` (a nominal model, NOTES.md)."""
        return MotorParameters(
            L=tuple(factor * v for v in self.L),
            R=tuple(factor * v for v in self.R),
            Kb=tuple(factor * v for v in self.Kb),
            H=self.H,
        )


def current_derivative(i, u, qd, p: MotorParameters) -> np.ndarray:
    """di/dt [A/s] from eq. (1): (u - R i - Kb qd) / L."""
    i, u, qd = (np.asarray(a, dtype=float) for a in (i, u, qd))
    L, R, Kb = (np.asarray(a) for a in (p.L, p.R, p.Kb))
    return (u - R * i - Kb * qd) / L


def torque(i, p: MotorParameters) -> np.ndarray:
    """Motor torque tau = H i [N m] (eq. 2)."""
    return np.asarray(p.H) * np.asarray(i, dtype=float)


def current_after_held_step(i0: float, u: float, qd: float, h: float,
                            L: float, R: float, Kb: float) -> float:
    """Current of one channel after time h [s] with u [V] and qd [rad/s] held.

    Exact solution of eq. (1) for constant inputs (a first-order lag towards
    the steady state (u - Kb qd)/R with time constant L/R). Plain floats: this
    is the motor FMU's inner loop.
    """
    i_ss = (u - Kb * qd) / R
    return i_ss + (i0 - i_ss) * math.exp(-R * h / L)


def current_after_ramp_step(i0: float, u0: float, du: float, qd0: float, dqd: float,
                            h: float, L: float, R: float, Kb: float) -> float:
    """Exact current after h [s] with inputs varying linearly over the step.

    u(s) = u0 + du s and qd(s) = qd0 + dqd s (FMI input derivatives). With
    a = R/L and forcing f(s) = f0 + f1 s, f = (u - Kb qd)/L, eq. (1) gives
    i(h) = i0 e^{-ah} + f0 (1 - e^{-ah})/a + f1 (h/a - (1 - e^{-ah})/a^2).
    """
    a = R / L
    f0 = (u0 - Kb * qd0) / L
    f1 = (du - Kb * dqd) / L
    e = math.exp(-a * h)
    one_minus = 1.0 - e
    return i0 * e + f0 * one_minus / a + f1 * (h / a - one_minus / (a * a))
