"""A user's own controller, in its own file: the scenario names it
``pendulum_law.py:PendulumLaw``. It needs the link's length and mass from the plant
(``PLANT``: robocosim reads them where the scenario's [plant] says, in these units).

At each sample: the reference q_d(t) = A sin(2 pi f t); a computed torque with gravity
compensation, tau_d = J (kp (q_d - q) + kd (dq_d - w)) + m g (l/2) sin q with J = m l^2/3;
the current it takes, i_d = tau_d / H; and the voltage that drives the current there,
u = R i_d + Kb w + kc (i_d - i), with the motor constants as the law's parameters.
"""

import math

from robocosim.controllers import DiscreteController, PlantNeed
from robocosim.controllers.params import Float


class PendulumLaw(DiscreteController):
    name = "pendulum_law"
    inputs = ("q", "w", "i")
    outputs = ("u",)
    signals = ("q_d", "i_d")
    PARAMETERS = {
        "amplitude": Float(0.5, "reference amplitude [rad]"),
        "frequency": Float(0.5, "reference frequency [Hz]", minimum=0),
        "kp": Float(400.0, "angle gain [1/s2]", minimum=0),
        "kd": Float(40.0, "speed gain [1/s]", minimum=0),
        "kc": Float(2.0, "current gain [V/A]", minimum=0),
        "R": Float(2.0, "the motor's resistance, as the law knows it [Ohm]", minimum=0),
        "Kb": Float(0.5, "the motor's back-emf constant, as the law knows it [V s/rad]"),
        "H": Float(0.5, "the motor's torque constant, as the law knows it [N m/A]",
                   minimum=0, strict=True),
        "g": Float(9.81, "gravity [m/s2]"),
    }
    PLANT = {"length": PlantNeed("the link's length", 1, "m", ("pendulum.length",)),
             "mass": PlantNeed("the link's mass", 1, "kg", ("pendulum.m",))}

    def __init__(self, dt, plant=None, **params):
        super().__init__(dt, plant)
        p = {**self.DEFAULTS, **params}
        for key, value in p.items():
            setattr(self, key, float(value))
        (self.l,), (self.mass,) = self.plant.get("length", (0.5,)), self.plant.get("mass",
                                                                                   (1.0,))

    def reference(self, t):
        a, w0 = self.amplitude, 2.0 * math.pi * self.frequency
        return a * math.sin(w0 * t), a * w0 * math.cos(w0 * t)

    def step(self, t, y):
        q, w, i = y
        q_d, dq_d = self.reference(t)
        J = self.mass * self.l ** 2 / 3.0
        tau_d = (J * (self.kp * (q_d - q) + self.kd * (dq_d - w))
                 + self.mass * self.g * 0.5 * self.l * math.sin(q))
        i_d = tau_d / self.H
        u = self.R * i_d + self.Kb * w + self.kc * (i_d - i)
        return (u,), (q_d, i_d)

    def describe(self):
        return {**super().describe(), "length_m": self.l, "mass_kg": self.mass}
