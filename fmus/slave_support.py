"""What both robocosim slaves share: variables with units, fast get/set, checks.

Bundled into each FMU (as ``_robocosim_fmu.slave_support``) by ``fmus/build.py``,
so an FMU needs neither robocosim nor this source tree at run time.
"""

from __future__ import annotations

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer


class UnitReal(Real):
    """A pythonfmu Real that also writes its ``unit`` into the model description."""

    def __init__(self, name: str, unit: str | None = None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        if self.unit:
            node.find("Real").set("unit", self.unit)
        return node


class PhysicalSlave(Fmi2Slave):
    """Base of the robocosim slaves.

    Subclasses declare variables with :meth:`input`, :meth:`output`,
    :meth:`parameter`, implement ``check_parameters()`` (raise ValueError
    naming the parameter) and ``apply_start_values()``. Values are plain
    Python floats (pythonfmu saves state as JSON).
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._real_get = {}
        self._real_set = {}
        self._parameter_vrs = set()
        self._initialized = False

    # -- declaration helpers ---------------------------------------------------
    def _register_real(self, name, unit, description, **kw):
        var = UnitReal(name, unit=unit, description=description, **kw)
        self.register_variable(var)
        vr = var.value_reference
        self._real_get[vr] = var.getter
        if var.setter is not None:
            self._real_set[vr] = var.setter
        return vr

    def input(self, name, unit, description):
        return self._register_real(name, unit, description, causality=Fmi2Causality.input,
                                   variability=Fmi2Variability.continuous)

    def output(self, name, unit, description, getter=None):
        return self._register_real(name, unit, description, causality=Fmi2Causality.output,
                                   variability=Fmi2Variability.continuous,
                                   initial=Fmi2Initial.calculated, getter=getter)

    def parameter(self, name, unit, description, tunable=False):
        vr = self._register_real(
            name, unit, description, causality=Fmi2Causality.parameter,
            variability=Fmi2Variability.tunable if tunable else Fmi2Variability.fixed)
        self._parameter_vrs.add(vr)
        return vr

    def boolean_parameter(self, name, description, tunable=False):
        self.register_variable(Boolean(
            name, description=description, causality=Fmi2Causality.parameter,
            variability=Fmi2Variability.tunable if tunable else Fmi2Variability.fixed))

    def integer_parameter(self, name, description):
        self.register_variable(Integer(
            name, description=description, causality=Fmi2Causality.parameter,
            variability=Fmi2Variability.fixed))

    # -- FMI calls -------------------------------------------------------------
    def get_real(self, vrs):
        if not self._initialized:
            self.apply_start_values()  # outputs follow start values until initialized
        get = self._real_get
        return [float(get[vr]()) for vr in vrs]

    def set_real(self, vrs, values):
        setters = self._real_set
        touched_parameter = False
        for vr, value in zip(vrs, values):
            if not math.isfinite(value):
                name = self.vars[vr].name
                self._fail(f"{self.instance_name}: non-finite value {value!r} for '{name}'")
            setters[vr](float(value))
            touched_parameter = touched_parameter or vr in self._parameter_vrs
        if touched_parameter and self._initialized:
            self._check()

    def exit_initialization_mode(self):
        self._check()
        self.apply_start_values()
        self._initialized = True

    def _check(self):
        try:
            self.check_parameters()
        except ValueError as err:
            self._fail(f"{self.instance_name}: {err}")

    def _fail(self, message):
        """Log `message` as an error and raise: the wrapper returns fmi2Error."""
        self.log(message, Fmi2Status.error)
        raise ValueError(message)

    # -- to be provided by subclasses ----------------------------------------
    def check_parameters(self):
        raise NotImplementedError

    def apply_start_values(self):
        raise NotImplementedError
