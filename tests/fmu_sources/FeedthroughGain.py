"""A static gain with offset, y = k u + c, written apart from robocosim: its output
depends on its input at the same instant (direct feedthrough), so two of them in a loop
make an algebraic loop, whose solution the tests know (tests/test_implicit_loops.py)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class FeedthroughGain(Fmi2Slave):
    description = "y = k u + c"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 1.0
        self.y = 0.0
        self.k = 1.0
        self.c = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, start=1.0))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        for name in ("k", "c"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u + self.c
        return True
