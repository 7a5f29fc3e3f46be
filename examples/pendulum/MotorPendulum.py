"""A DC motor driving one pendulum link: another plant than the paper's arm, as a user
would write it with pythonfmu (build: ``pythonfmu build -f MotorPendulum.py``).

    L di/dt = u - R i - Kb w                      (the motor's circuit, as eq. 1)
    J dw/dt = H i - m g (l/2) sin q - b w,  J = m l^2 / 3   (a rod about its end)
    dq/dt = w                                      (q = 0: hanging down)

Classic Runge-Kutta (order 4), `substeps` steps per communication step, u held.
The link's length is declared in millimetres: the controller reads it in metres
through the scenario's [plant] table (robocosim converts it).
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class _Real(Real):
    """A Real with its unit written into the model description."""

    def __init__(self, name, unit, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return node


PARAMETERS = (("R", "Ohm", 2.0), ("L", "H", 0.05), ("Kb", "V.s/rad", 0.5),
              ("H", "N.m/A", 0.5), ("m", "kg", 1.0), ("length", "mm", 500.0),
              ("g", "m/s2", 9.81), ("b", "N.m.s/rad", 0.02),
              ("q_start", "rad", 0.0), ("w_start", "rad/s", 0.0), ("i_start", "A", 0.0))


class MotorPendulum(Fmi2Slave):
    description = "a DC motor driving a pendulum link"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, unit, value in PARAMETERS:
            setattr(self, name, value)
            self.register_variable(_Real(name, unit, causality=Fmi2Causality.parameter,
                                         variability=Fmi2Variability.fixed))
        self.substeps = 10
        self.register_variable(Integer("substeps", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.u = 0.0
        self.register_variable(_Real("u", "V", causality=Fmi2Causality.input, start=0.0))
        self.q = self.w = self.i = self.tau = 0.0
        for name, unit in (("q", "rad"), ("w", "rad/s"), ("i", "A"), ("tau", "N.m")):
            self.register_variable(_Real(name, unit, causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.q, self.w, self.i = self.q_start, self.w_start, self.i_start
        self.tau = self.H * self.i

    def rhs(self, q, w, i, u):
        l = self.length / 1000.0  # the parameter is in mm
        J = self.m * l * l / 3.0
        dw = (self.H * i - self.m * self.g * 0.5 * l * math.sin(q) - self.b * w) / J
        di = (u - self.R * i - self.Kb * w) / self.L
        return w, dw, di

    def do_step(self, current_time, step_size):
        n = int(self.substeps)
        h = step_size / n
        q, w, i, u = self.q, self.w, self.i, self.u
        for _ in range(n):
            k1 = self.rhs(q, w, i, u)
            k2 = self.rhs(q + h / 2 * k1[0], w + h / 2 * k1[1], i + h / 2 * k1[2], u)
            k3 = self.rhs(q + h / 2 * k2[0], w + h / 2 * k2[1], i + h / 2 * k2[2], u)
            k4 = self.rhs(q + h * k3[0], w + h * k3[1], i + h * k3[2], u)
            q += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            i += h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        self.q, self.w, self.i = q, w, i
        self.tau = self.H * i
        return math.isfinite(q) and math.isfinite(w) and math.isfinite(i)
