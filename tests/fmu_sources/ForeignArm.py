"""A two-link arm written apart from robocosim's TwoLinkArm: its link lengths are the
parameters `upper_arm` and `forearm`, in millimetres; the rest (ports, start parameters)
as the motor-arm system expects. The dynamics are robocosim's own (models.arm), so that a
run with it equals a run with TwoLinkArm of the same lengths."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from robocosim.models.arm import ArmParameters, make_rk4_step


class _Real(Real):
    def __init__(self, name, unit, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return node


class ForeignArm(Fmi2Slave):
    description = "two-link arm, lengths in mm"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.upper_arm = 750.0
        self.forearm = 750.0
        self.tau1 = self.tau2 = 0.0
        self.q1 = self.q2 = self.qd1 = self.qd2 = 0.0
        self.x = self.y = self.vx = self.vy = 0.0
        self.q1_start = self.q2_start = self.qd1_start = self.qd2_start = 0.0
        self.disturbance_scale = 1.0
        self._rk4 = None
        for name in ("upper_arm", "forearm"):
            self.register_variable(_Real(name, "mm", causality=Fmi2Causality.parameter,
                                         variability=Fmi2Variability.fixed))
        for name, unit in (("q1_start", "rad"), ("q2_start", "rad"), ("qd1_start", "rad/s"),
                           ("qd2_start", "rad/s"), ("disturbance_scale", "1")):
            self.register_variable(_Real(name, unit, causality=Fmi2Causality.parameter,
                                         variability=Fmi2Variability.fixed))
        for name in ("tau1", "tau2"):
            self.register_variable(_Real(name, "N.m", causality=Fmi2Causality.input,
                                         start=0.0))
        for name, unit in (("q1", "rad"), ("q2", "rad"), ("qd1", "rad/s"), ("qd2", "rad/s"),
                           ("x", "m"), ("y", "m"), ("vx", "m/s"), ("vy", "m/s")):
            self.register_variable(_Real(name, unit, causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self._l1, self._l2 = self.upper_arm / 1000.0, self.forearm / 1000.0
        self._rk4 = make_rk4_step(ArmParameters(l1=self._l1, l2=self._l2))
        self.q1, self.q2, self.qd1, self.qd2 = (self.q1_start, self.q2_start, self.qd1_start,
                                                self.qd2_start)
        self._outputs()

    def _outputs(self):
        l1, l2, q1, q12 = self._l1, self._l2, self.q1, self.q1 + self.q2
        self.x = l1 * math.cos(q1) + l2 * math.cos(q12)
        self.y = l1 * math.sin(q1) + l2 * math.sin(q12)
        j11, j12 = -l1 * math.sin(q1) - l2 * math.sin(q12), -l2 * math.sin(q12)
        j21, j22 = l1 * math.cos(q1) + l2 * math.cos(q12), l2 * math.cos(q12)
        self.vx = j11 * self.qd1 + j12 * self.qd2
        self.vy = j21 * self.qd1 + j22 * self.qd2

    def do_step(self, current_time, step_size):
        s = self.disturbance_scale  # eq. (49), as TwoLinkArm
        self.q1, self.q2, self.qd1, self.qd2 = self._rk4(
            self.q1, self.q2, self.qd1, self.qd2, self.tau1, 40.0 * s, self.tau2 - 10.0 * s,
            current_time, step_size)
        self._outputs()
        return True
