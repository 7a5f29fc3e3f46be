"""Motor FMU, FMI 3.0 build (pythonfmu3): the same eq. (1) as motor_fmu.py.

Inputs u [V], qd [rad/s]; outputs i [A], tau = H i [N m]; the exact solution
of eq. (1) for inputs held over the step. It exists to show robocosim taking
an FMI 3.0 co-simulation FMU in place of the FMI 2.0 motor, by configuration.
"""

from _robocosim_fmu.models.motor import MotorParameters, current_after_held_step
from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability, Unit

_DEFAULT = MotorParameters()
_UNITS = {"V": dict(kg=1, m=2, s=-3, A=-1), "A": dict(A=1), "N.m": dict(kg=1, m=2, s=-2),
          "rad/s": dict(rad=1, s=-1), "H": dict(kg=1, m=2, s=-2, A=-2),
          "Ohm": dict(kg=1, m=2, s=-3, A=-2), "V.s/rad": dict(kg=1, m=2, s=-2, A=-1, rad=-1),
          "N.m/A": dict(kg=1, m=2, s=-2, A=-1), "s": dict(s=1)}


class Motor3(Fmi3Slave):
    author = "robocosim"
    description = "Two PM DC motors (FMI 3.0): L di/dt + R i + Kb qd = u, tau = H i"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author, self.description = Motor3.author, Motor3.description  # base sets None
        self.register_units([Unit(name, **exp) for name, exp in _UNITS.items()])
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, unit="s"))
        for k in (1, 2):
            j = k - 1
            for name, value in ((f"u{k}", 0.0), (f"qd{k}", 0.0), (f"i{k}", 0.0),
                                (f"tau{k}", 0.0), (f"L{k}", _DEFAULT.L[j]),
                                (f"R{k}", _DEFAULT.R[j]), (f"Kb{k}", _DEFAULT.Kb[j]),
                                (f"H{k}", _DEFAULT.H[j])):
                setattr(self, name, value)
        for k in (1, 2):
            self.register_variable(Float64(f"u{k}", causality=Fmi3Causality.input, unit="V",
                                           description=f"armature voltage of motor {k}"))
            self.register_variable(Float64(f"qd{k}", causality=Fmi3Causality.input,
                                           unit="rad/s", description=f"speed of motor {k}"))
        for k in (1, 2):
            self.register_variable(Float64(f"i{k}", causality=Fmi3Causality.output, unit="A",
                                           description=f"armature current of motor {k}"))
            self.register_variable(Float64(f"tau{k}", causality=Fmi3Causality.output,
                                           unit="N.m", description=f"torque of motor {k}"))
        for k in (1, 2):
            for name, unit in (("L", "H"), ("R", "Ohm"), ("Kb", "V.s/rad"), ("H", "N.m/A")):
                self.register_variable(Float64(f"{name}{k}", causality=Fmi3Causality.parameter,
                                               variability=Fmi3Variability.fixed, unit=unit,
                                               description=f"{name} of motor {k}"))

    def exit_initialization_mode(self):
        # refuses non-physical values, naming the parameter (pythonfmu3: an error status)
        MotorParameters(L=(self.L1, self.L2), R=(self.R1, self.R2), Kb=(self.Kb1, self.Kb2),
                        H=(self.H1, self.H2))
        self.tau1, self.tau2 = self.H1 * self.i1, self.H2 * self.i2

    def do_step(self, current_time, step_size):
        self.i1 = current_after_held_step(self.i1, self.u1, self.qd1, step_size,
                                          self.L1, self.R1, self.Kb1)
        self.i2 = current_after_held_step(self.i2, self.u2, self.qd2, step_size,
                                          self.L2, self.R2, self.Kb2)
        self.tau1, self.tau2 = self.H1 * self.i1, self.H2 * self.i2  # eq. (2)
        self.time = current_time + step_size
        return True
