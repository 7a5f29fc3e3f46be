"""A test FMU that fails on purpose at `fail_time`: y' = u, then per `fail_mode`
0 never, 1 doStep returns False (fmi2Discard), 2 y becomes NaN, 3 doStep raises
(pythonfmu: fmi2Fatal). Independently, a step longer than `max_step` is refused
(fmi2Discard) without changing the state, as a stiff FMU might."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class Faulty(Fmi2Slave):
    description = "integrator that fails on purpose"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.fail_time = 1e9
        self.fail_mode = 0
        self.max_step = 1e9
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("fail_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Integer("fail_mode", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.tunable))
        self.register_variable(Real("max_step", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        if step_size > self.max_step * (1 + 1e-12):
            self.log(f"step {step_size:g} s is longer than {self.max_step:g} s", Fmi2Status.error)
            return False
        self.y += self.u * step_size
        if current_time + step_size > self.fail_time:
            if self.fail_mode == 1:
                self.log("refusing the step on purpose", Fmi2Status.error)
                return False
            if self.fail_mode == 2:
                self.y = float("nan")
            if self.fail_mode == 3:
                raise RuntimeError("crash on purpose")
        return True
