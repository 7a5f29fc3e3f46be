"""Motor FMU: two permanent-magnet DC motors, eq. (1), with tau = H i (eq. 2).

Inputs u [V] and the shaft speeds qd [rad/s]; outputs the armature currents
i [A] and the torques tau = H i [N m]. Integration: the exact solution of
eq. (1) over each communication step with the inputs held (zero-order hold),
so the result does not depend on the step beyond the hold itself.
"""

import math

from _robocosim_fmu.models.motor import MotorParameters, current_after_held_step
from _robocosim_fmu.slave_support import PhysicalSlave
from pythonfmu import DefaultExperiment

_DEFAULT = MotorParameters()


class Motor(PhysicalSlave):
    author = "robocosim"
    description = "Two PM DC motors, electrical subsystem: L di/dt + R i + Kb qd = u, tau = H i"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=2.0, step_size=1e-4)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for k in (1, 2):
            j = k - 1
            setattr(self, f"u{k}", 0.0)
            setattr(self, f"qd{k}", 0.0)
            setattr(self, f"i{k}", 0.0)
            setattr(self, f"tau{k}", 0.0)
            setattr(self, f"L{k}", _DEFAULT.L[j])
            setattr(self, f"R{k}", _DEFAULT.R[j])
            setattr(self, f"Kb{k}", _DEFAULT.Kb[j])
            setattr(self, f"H{k}", _DEFAULT.H[j])
            setattr(self, f"i{k}_start", 0.0)
        for k in (1, 2):
            self.input(f"u{k}", "V", f"armature voltage of motor {k}")
        for k in (1, 2):
            self.input(f"qd{k}", "rad/s", f"shaft (joint) speed of motor {k}")
        for k in (1, 2):
            self.output(f"i{k}", "A", f"armature current of motor {k}")
        for k in (1, 2):
            self.output(f"tau{k}", "N.m", f"torque of motor {k}, tau = H i")
        for k in (1, 2):
            self.parameter(f"L{k}", "H", f"armature inductance of motor {k}", tunable=True)
            self.parameter(f"R{k}", "Ohm", f"armature resistance of motor {k}", tunable=True)
            self.parameter(f"Kb{k}", "V.s/rad", f"back-emf constant of motor {k}", tunable=True)
            self.parameter(f"H{k}", "N.m/A", f"current-to-torque constant of motor {k}",
                           tunable=True)
            self.parameter(f"i{k}_start", "A", f"initial armature current of motor {k}")

    def check_parameters(self):
        MotorParameters(L=(self.L1, self.L2), R=(self.R1, self.R2),
                        Kb=(self.Kb1, self.Kb2), H=(self.H1, self.H2))

    def apply_start_values(self):
        self.i1, self.i2 = self.i1_start, self.i2_start
        self.tau1, self.tau2 = self.H1 * self.i1, self.H2 * self.i2

    def do_step(self, current_time, step_size):
        # eq. (1), exact for inputs held over the step
        self.i1 = i1 = current_after_held_step(self.i1, self.u1, self.qd1, step_size,
                                               self.L1, self.R1, self.Kb1)
        self.i2 = i2 = current_after_held_step(self.i2, self.u2, self.qd2, step_size,
                                               self.L2, self.R2, self.Kb2)
        self.tau1 = self.H1 * i1  # eq. (2): tau = H i
        self.tau2 = self.H2 * i2
        if not (math.isfinite(i1) and math.isfinite(i2)):
            self._fail(f"{self.instance_name}: current became non-finite at t={current_time}")
        return True
