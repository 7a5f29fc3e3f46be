"""A vendor's sampled component, written apart from robocosim (its own names, no units):
at each communication point it samples `x` and holds `y = gain * x` over the step, so
it declares `y` discrete, as a sampled controller's command is. Units as the SI
symbols, written by hand into the model description."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class _Real(Real):
    def __init__(self, name, unit, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return node


class HeldGain(Fmi2Slave):
    description = "zero-order-hold gain"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.y = 0.0
        self.gain = -2.0
        self.register_variable(_Real("x", "A", causality=Fmi2Causality.input, start=0.0))
        self.register_variable(_Real("y", "V", causality=Fmi2Causality.output,
                                     variability=Fmi2Variability.discrete))
        self.register_variable(_Real("gain", "Ohm", causality=Fmi2Causality.parameter,
                                     variability=Fmi2Variability.fixed))

    def do_step(self, current_time, step_size):
        self.y = self.gain * self.x
        return True
