"""Rigid two-link planar arm: eqs. (2) and (46) of the paper.

    D(q) qdd + C(q, qd) qd + g(q) + Td = tau           (2), tau = H i

Gravity acts along -y (NOTES.md). Names follow the Robotics Toolbox:
``inertia(q)``, ``coriolis(q, qd)``, ``gravload(q)``, ``accel(q, qd, tau)``.

Paper parameters (Section 5), the defaults of :class:`ArmParameters`:

| name     | value  | unit   | meaning                                  |
|----------|--------|--------|------------------------------------------|
| l1, l2   | 0.75   | m      | link lengths                             |
| lc1, lc2 | 0.375  | m      | joint to centre of mass                  |
| m1, m2   | 0.5    | kg     | link masses                              |
| I1, I2   | 0.0234 | kg m^2 | link inertias about the centre of mass   |
| g        | 9.81   | m/s^2  | gravity acceleration                     |

About d12: eq. (46) prints ``d12 = m2 l1 lc2 cos q2 + I2``. The kinetic energy
of the two links (computed from their centre-of-mass velocities) gives
``d12 = m2 (lc2^2 + l1 lc2 cos q2) + I2``; the printed form drops ``m2 lc2^2``.
We use the physical form by default; ``d12_as_printed=True`` selects the
printed one (both satisfy property 2, since dD/dt is the same).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class ArmParameters:
    """Link parameters of the two-link arm (SI units); see the module table."""

    l1: float = 0.75
    l2: float = 0.75
    lc1: float = 0.375
    lc2: float = 0.375
    m1: float = 0.5
    m2: float = 0.5
    I1: float = 0.0234
    I2: float = 0.0234
    g: float = 9.81
    d12_as_printed: bool = False

    def __post_init__(self):
        for name in ("l1", "l2", "m1", "m2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"arm parameter {name} = {v!r} must be finite and > 0")
        for name in ("lc1", "lc2", "I1", "I2", "g"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"arm parameter {name} = {v!r} must be finite and >= 0")

    def replace(self, **changes) -> ArmParameters:
        """A perturbed copy, e.g. for a nominal model or an uncertainty study."""
        return replace(self, **changes)

    def with_lengths_scaled(self, factor: float) -> ArmParameters:
        """Link lengths (and centre-of-mass distances) times `factor` (paper: 1.1)."""
        return replace(self, l1=factor * self.l1, l2=factor * self.l2,
                       lc1=factor * self.lc1, lc2=factor * self.lc2)

    def lumped(self) -> tuple[float, float, float, float, float, float]:
        """Constants of eq. (46): (a1, a2, a3, a12, g1, g2).

        d11 = a1 + 2 a2 cos q2, d12 = a12 + a2 cos q2, d22 = a3,
        g(q) = [g1 cos q1 + g2 cos(q1+q2), g2 cos(q1+q2)].
        """
        a1 = self.m1 * self.lc1**2 + self.m2 * (self.l1**2 + self.lc2**2) + self.I1 + self.I2
        a2 = self.m2 * self.l1 * self.lc2
        a3 = self.m2 * self.lc2**2 + self.I2
        a12 = self.I2 if self.d12_as_printed else a3
        g1 = (self.m1 * self.lc1 + self.m2 * self.l1) * self.g
        g2 = self.m2 * self.lc2 * self.g
        return a1, a2, a3, a12, g1, g2


def inertia(q, p: ArmParameters) -> np.ndarray:
    """D(q) [kg m^2], eq. (46)."""
    a1, a2, a3, a12, _, _ = p.lumped()
    c2 = math.cos(q[1])
    d12 = a12 + a2 * c2
    return np.array([[a1 + 2.0 * a2 * c2, d12], [d12, a3]])


def coriolis_matrix(q, qd, p: ArmParameters) -> np.ndarray:
    """C(q, qd) [kg m^2/s] from the Christoffel symbols of D; C qd is eq. (46)'s vector."""
    _, a2, _, _, _, _ = p.lumped()
    h = a2 * math.sin(q[1])
    return np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])


def coriolis(q, qd, p: ArmParameters) -> np.ndarray:
    """C(q, qd) qd [N m], eq. (46)."""
    _, a2, _, _, _, _ = p.lumped()
    h = a2 * math.sin(q[1])
    return np.array([-2.0 * h * (qd[0] * qd[1] + 0.5 * qd[1] ** 2), h * qd[0] ** 2])


def inertia_dot(q, qd, p: ArmParameters) -> np.ndarray:
    """dD/dt [kg m^2/s] along the motion (for property 2)."""
    _, a2, _, _, _, _ = p.lumped()
    dc2 = -math.sin(q[1]) * qd[1] * a2
    return np.array([[2.0 * dc2, dc2], [dc2, 0.0]])


def gravload(q, p: ArmParameters) -> np.ndarray:
    """g(q) [N m], eq. (46)."""
    _, _, _, _, g1, g2 = p.lumped()
    c12 = math.cos(q[0] + q[1])
    return np.array([g1 * math.cos(q[0]) + g2 * c12, g2 * c12])


def accel(q, qd, tau, p: ArmParameters, td=(0.0, 0.0)) -> np.ndarray:
    """qdd [rad/s^2] from eq. (2): D^-1 (tau - C qd - g - Td)."""
    rhs = np.asarray(tau, float) - coriolis(q, qd, p) - gravload(q, p) - np.asarray(td, float)
    return np.linalg.solve(inertia(q, p), rhs)


def kinetic_energy(q, qd, p: ArmParameters) -> float:
    """1/2 qd^T D(q) qd [J]."""
    qd = np.asarray(qd, float)
    return 0.5 * float(qd @ inertia(q, p) @ qd)


def kinetic_energy_of_links(q, qd, p: ArmParameters) -> float:
    """Kinetic energy [J] summed link by link from centre-of-mass velocities.

    Independent of D(q): used to check eq. (46) against first principles.
    """
    q1, q2 = q
    w1, w2 = qd[0], qd[0] + qd[1]
    v1 = p.lc1 * w1
    vx2 = -p.l1 * math.sin(q1) * w1 - p.lc2 * math.sin(q1 + q2) * w2
    vy2 = p.l1 * math.cos(q1) * w1 + p.lc2 * math.cos(q1 + q2) * w2
    return 0.5 * (p.m1 * v1**2 + p.I1 * w1**2 + p.m2 * (vx2**2 + vy2**2) + p.I2 * w2**2)


def potential_energy(q, p: ArmParameters) -> float:
    """Gravitational potential energy [J], zero at y = 0; g(q) is its gradient."""
    _, _, _, _, g1, g2 = p.lumped()
    return g1 * math.sin(q[0]) + g2 * math.sin(q[0] + q[1])


def make_accel_kernel(p: ArmParameters):
    """A plain-float qdd function for the arm FMU's inner loop.

    Returns f(q1, q2, qd1, qd2, r1, r2) -> (qdd1, qdd2), where r = tau - Td is
    the net applied joint torque [N m]. Eq. (2) solved with the explicit
    inverse of the 2x2 D(q) of eq. (46); no numpy, no allocation beyond the
    returned tuple.
    """
    a1, a2, a3, a12, g1, g2 = p.lumped()
    cos, sin = math.cos, math.sin

    def qdd(q1, q2, qd1, qd2, r1, r2):
        c2 = cos(q2)
        h = a2 * sin(q2)
        c12 = cos(q1 + q2)
        d11 = a1 + 2.0 * a2 * c2
        d12 = a12 + a2 * c2
        b1 = r1 + h * (2.0 * qd1 * qd2 + qd2 * qd2) - g1 * cos(q1) - g2 * c12
        b2 = r2 - h * qd1 * qd1 - g2 * c12
        inv_det = 1.0 / (d11 * a3 - d12 * d12)
        return (a3 * b1 - d12 * b2) * inv_det, (d11 * b2 - d12 * b1) * inv_det

    return qdd


def make_rk4_step(p: ArmParameters):
    """One classic Runge-Kutta (order 4) step of eq. (2) for the arm FMU, the joint-1
    torque held but for the disturbance's sine (eq. 49), inlined: the arm FMU's do_step
    with make_accel_kernel's qdd written out four times, the same operations in the same
    order (results to the bit; tests/test_arm_model.py checks it), without four calls and
    their tuples a step.

    Returns step(q1, q2, w1, w2, tau1, amp, r2, t, h) -> (q1, q2, w1, w2) at t + h, where
    joint 1's net torque is tau1 - amp sin(2 pi t') at t' = t, t + h/2, t + h and joint 2's
    is r2.
    """
    a1, a2, a3, a12, g1, g2 = p.lumped()
    cos, sin = math.cos, math.sin
    two_pi = 2.0 * math.pi

    def step(q1, q2, w1, w2, tau1, amp, r2, t, h):
        r1a = tau1 - amp * sin(two_pi * t)
        r1b = tau1 - amp * sin(two_pi * (t + 0.5 * h))
        r1c = tau1 - amp * sin(two_pi * (t + h))
        # k1: qdd(q, w, r1a)
        c2 = cos(q2)
        hs = a2 * sin(q2)
        c12 = cos(q1 + q2)
        d11 = a1 + 2.0 * a2 * c2
        d12 = a12 + a2 * c2
        b1 = r1a + hs * (2.0 * w1 * w2 + w2 * w2) - g1 * cos(q1) - g2 * c12
        b2 = r2 - hs * w1 * w1 - g2 * c12
        inv_det = 1.0 / (d11 * a3 - d12 * d12)
        ka1, kb1 = (a3 * b1 - d12 * b2) * inv_det, (d11 * b2 - d12 * b1) * inv_det
        hh = 0.5 * h
        k2q1, k2q2 = w1 + hh * ka1, w2 + hh * kb1
        # k2: qdd(q + h/2 w, k2q, r1b)
        x1, x2 = q1 + hh * w1, q2 + hh * w2
        c2 = cos(x2)
        hs = a2 * sin(x2)
        c12 = cos(x1 + x2)
        d11 = a1 + 2.0 * a2 * c2
        d12 = a12 + a2 * c2
        b1 = r1b + hs * (2.0 * k2q1 * k2q2 + k2q2 * k2q2) - g1 * cos(x1) - g2 * c12
        b2 = r2 - hs * k2q1 * k2q1 - g2 * c12
        inv_det = 1.0 / (d11 * a3 - d12 * d12)
        ka2, kb2 = (a3 * b1 - d12 * b2) * inv_det, (d11 * b2 - d12 * b1) * inv_det
        k3q1, k3q2 = w1 + hh * ka2, w2 + hh * kb2
        # k3: qdd(q + h/2 k2q, k3q, r1b)
        x1, x2 = q1 + hh * k2q1, q2 + hh * k2q2
        c2 = cos(x2)
        hs = a2 * sin(x2)
        c12 = cos(x1 + x2)
        d11 = a1 + 2.0 * a2 * c2
        d12 = a12 + a2 * c2
        b1 = r1b + hs * (2.0 * k3q1 * k3q2 + k3q2 * k3q2) - g1 * cos(x1) - g2 * c12
        b2 = r2 - hs * k3q1 * k3q1 - g2 * c12
        inv_det = 1.0 / (d11 * a3 - d12 * d12)
        ka3, kb3 = (a3 * b1 - d12 * b2) * inv_det, (d11 * b2 - d12 * b1) * inv_det
        k4q1, k4q2 = w1 + h * ka3, w2 + h * kb3
        # k4: qdd(q + h k3q, k4q, r1c)
        x1, x2 = q1 + h * k3q1, q2 + h * k3q2
        c2 = cos(x2)
        hs = a2 * sin(x2)
        c12 = cos(x1 + x2)
        d11 = a1 + 2.0 * a2 * c2
        d12 = a12 + a2 * c2
        b1 = r1c + hs * (2.0 * k4q1 * k4q2 + k4q2 * k4q2) - g1 * cos(x1) - g2 * c12
        b2 = r2 - hs * k4q1 * k4q1 - g2 * c12
        inv_det = 1.0 / (d11 * a3 - d12 * d12)
        ka4, kb4 = (a3 * b1 - d12 * b2) * inv_det, (d11 * b2 - d12 * b1) * inv_det
        h6 = h / 6.0
        return (q1 + h6 * (w1 + 2.0 * (k2q1 + k3q1) + k4q1),
                q2 + h6 * (w2 + 2.0 * (k2q2 + k3q2) + k4q2),
                w1 + h6 * (ka1 + 2.0 * (ka2 + ka3) + ka4),
                w2 + h6 * (kb1 + 2.0 * (kb2 + kb3) + kb4))

    return step
