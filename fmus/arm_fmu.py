"""Arm FMU: the rigid two-link planar arm of eqs. (2), (46)-(49).

Inputs the joint torques tau [N m]; outputs q [rad], qd [rad/s], the tool
centre point x, y [m] (eq. 47), its velocity vx, vy [m/s] and the mechanical
energy [J]. The disturbance
Td(t) of eq. (49) acts inside, switchable and scalable. Integration: classic
Runge-Kutta (order 4) with `substeps` equal steps per communication step,
inputs held over the step.
"""

import math
from math import cos, sin

from _robocosim_fmu.models.arm import (
    ArmParameters,
    kinetic_energy,
    make_rk4_step,
    potential_energy,
)
from _robocosim_fmu.slave_support import PhysicalSlave
from pythonfmu import DefaultExperiment

_DEFAULT = ArmParameters()
_LINK_PARAMETERS = (
    ("l1", "m", "length of link 1"),
    ("l2", "m", "length of link 2"),
    ("lc1", "m", "joint 1 to centre of mass of link 1"),
    ("lc2", "m", "joint 2 to centre of mass of link 2"),
    ("m1", "kg", "mass of link 1"),
    ("m2", "kg", "mass of link 2"),
    ("I1", "kg.m2", "inertia of link 1 about its centre of mass"),
    ("I2", "kg.m2", "inertia of link 2 about its centre of mass"),
    ("g", "m/s2", "gravity acceleration, acting along -y"),
)
#: more Runge-Kutta steps per communication step than this is a mistake, not accuracy
MAX_SUBSTEPS = 100_000


class TwoLinkArm(PhysicalSlave):
    author = "robocosim"
    description = "Rigid two-link planar arm: D(q) qdd + C(q,qd) qd + g(q) + Td = tau"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=2.0, step_size=1e-4)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, _, _ in _LINK_PARAMETERS:
            setattr(self, name, float(getattr(_DEFAULT, name)))
        self.tau1 = self.tau2 = 0.0
        self.q1 = self.q2 = self.qd1 = self.qd2 = 0.0
        self.x = self.y = self.vx = self.vy = 0.0
        self.q1_start = self.q2_start = self.qd1_start = self.qd2_start = 0.0
        self.disturbance_enabled = True
        self.disturbance_scale = 1.0
        self.substeps = 1
        self.d12_as_printed = False
        self._rk4 = None

        for k in (1, 2):
            self.input(f"tau{k}", "N.m", f"applied torque at joint {k}")
        for k in (1, 2):
            self.output(f"q{k}", "rad", f"angle of joint {k}")
        for k in (1, 2):
            self.output(f"qd{k}", "rad/s", f"speed of joint {k}")
        self.output("x", "m", "tool-centre point x (eq. 47)")
        self.output("y", "m", "tool-centre point y (eq. 47)")
        self.output("vx", "m/s", "tool-centre point velocity dx/dt = J(q) qd (eq. 9)")
        self.output("vy", "m/s", "tool-centre point velocity dy/dt = J(q) qd (eq. 9)")
        self.output("energy", "J", "kinetic + potential energy of the links",
                    getter=self._energy)
        for name, unit, text in _LINK_PARAMETERS:
            self.parameter(name, unit, text)
        for k in (1, 2):
            self.parameter(f"q{k}_start", "rad", f"initial angle of joint {k}")
        for k in (1, 2):
            self.parameter(f"qd{k}_start", "rad/s", f"initial speed of joint {k}")
        self.boolean_parameter("disturbance_enabled", "apply Td(t) of eq. (49)", tunable=True)
        self.parameter("disturbance_scale", "1", "factor on Td(t) of eq. (49)", tunable=True)
        self.integer_parameter("substeps", "Runge-Kutta steps per communication step "
                               f"(1 to {MAX_SUBSTEPS})")
        self.boolean_parameter("d12_as_printed",
                               "use d12 as printed in eq. (46) (drops m2 lc2^2)")

    def _parameters(self):
        return ArmParameters(**{name: getattr(self, name) for name, _, _ in _LINK_PARAMETERS},
                             d12_as_printed=bool(self.d12_as_printed))

    def check_parameters(self):
        p = self._parameters()
        if not 1 <= int(self.substeps) <= MAX_SUBSTEPS:  # beyond: a step would never end
            raise ValueError(f"parameter substeps = {self.substeps} must be 1 to {MAX_SUBSTEPS}")
        if not math.isfinite(self.disturbance_scale):
            raise ValueError(f"parameter disturbance_scale = {self.disturbance_scale} "
                             "is not finite")
        self._rk4 = make_rk4_step(p)

    def apply_start_values(self):
        self.q1, self.q2 = self.q1_start, self.q2_start
        self.qd1, self.qd2 = self.qd1_start, self.qd2_start
        self._update_outputs()

    def _update_outputs(self):
        """x, y of eq. (47) and (vx, vy) = J(q) qd of eqs. (9), (48): kinematics.fkine_xy and
        jacobian_entries written out, their sines and cosines computed once (the same
        values, so the same bits; tests/test_fmus.py compares them)."""
        q1, q2, l1, l2 = self.q1, self.q2, self.l1, self.l2
        c1, s1 = cos(q1), sin(q1)
        q12 = q1 + q2
        c12, s12 = cos(q12), sin(q12)
        self.x, self.y = l1 * c1 + l2 * c12, l1 * s1 + l2 * s12
        j11, j12, j21, j22 = -l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12
        self.vx = j11 * self.qd1 + j12 * self.qd2
        self.vy = j21 * self.qd1 + j22 * self.qd2

    def _energy(self):
        """Kinetic + potential energy [J], computed only when asked for."""
        p, q, qd = self._parameters(), (self.q1, self.q2), (self.qd1, self.qd2)
        return kinetic_energy(q, qd, p) + potential_energy(q, p)

    def do_step(self, current_time, step_size):
        rk4 = self._rk4  # classic RK4 on (q, qd), eq. (2) (models/arm.py make_rk4_step)
        n = int(self.substeps)
        h = step_size / n
        # eq. (49): Td = scale [40 sin(2 pi t), 10]; joint 2's part is constant
        amp = 40.0 * self.disturbance_scale if self.disturbance_enabled else 0.0
        r2 = self.tau2 - (10.0 * self.disturbance_scale if self.disturbance_enabled else 0.0)
        tau1 = self.tau1
        q1, q2, w1, w2 = self.q1, self.q2, self.qd1, self.qd2
        for k in range(n):
            q1, q2, w1, w2 = rk4(q1, q2, w1, w2, tau1, amp, r2, current_time + k * h, h)
        if not all(map(math.isfinite, (q1, q2, w1, w2))):
            self._fail(f"{self.instance_name}: state became non-finite at t={current_time}")
        self.q1, self.q2, self.qd1, self.qd2 = q1, q2, w1, w2
        self._update_outputs()
        return True
