"""Controller FMU: the paper's discrete-time control laws (controllers/), sampled at `period`.

One FMU for every law of ``controllers.registry``: the String parameter ``name``
selects it (default ``task_space``, Simulation 2), ``period`` [s] is its sample
period, and each of its declared parameters (controllers/params.py) is an FMU
parameter of the matching type (float: Real, int: Integer, bool: Boolean,
choice: String, pair: two Reals ``NAME_1``, ``NAME_2``). A parameter the host does
not set takes the chosen law's own default, as ``[controller] parameters`` does
(the start values written are the task_space law's; the description of a
parameter whose default differs between laws says so). Every value is checked
by the law's declaration in ``fmi2ExitInitializationMode``; a mistake (an unknown
name, a value of the wrong kind, a parameter the law does not take) fails
there with one logged line naming it.

Inputs: every measurement a law reads (the union of their ``inputs``: q1 q2 qd1
qd2 x y vx vy i1 i2); outputs: every command (u1 u2 [V], tau1 tau2 [N m]) and
recorded signal (x_d y_d q1_d q2_d i1_d i2_d). An output the chosen law does not
compute stays 0.

Semantics (sampled, zero-order hold). The sample instants are t0 + n period
(t0 from fmi2SetupExperiment). ``doStep(t, h)`` samples when t is one (to within
1e-6 of the step): the law reads the inputs as set before the step (the
measurements at t) at the instant t0 + n period as the FMU computes it, so that
every host's rounding of t (libcosim's is k * 100000 ns / 1e9) gives the law the
same time, robocosim's t0 + k h when the period is one step; its
commands become the outputs, held until the next sample; between samples a
step changes nothing. A sample instant strictly inside (t, t + h) cannot be
taken (there is no measurement there): the step fails saying so. Hence in a
Jacobi master the command computed at t_k reaches the plant on the step from
t_k+1 (one step late); with the controller stepped first (robocosim's
``order = ["controller", ["motor", "arm"]]``) the plant gets it on the step
from t_k, as robocosim's Python controller does.

Before the first sample (after fmi2ExitInitializationMode) the commands and
desired currents are 0 (nothing has been measured; a drive is off until its
first command, in every host: FMI 2.0 guarantees no measurement before the
first doStep), and x_d, y_d, q1_d, q2_d are the reference at t0 (a function of
time alone).
"""

import math
from operator import itemgetter

from _robocosim_ctl.controllers.registry import CONTROLLERS, make_controller
from _robocosim_ctl.slave_support import UnitReal
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, String

DEFAULT_LAW = "task_space"
DEFAULT_PERIOD = 1e-4
#: a sample instant within this fraction of the step of t is t (float round-off of t0 + k h)
TIME_TOLERANCE = 1e-6
#: units of the measurements, commands and signals the laws name
UNITS = {"q1": "rad", "q2": "rad", "qd1": "rad/s", "qd2": "rad/s", "x": "m", "y": "m",
         "vx": "m/s", "vy": "m/s", "i1": "A", "i2": "A", "u1": "V", "u2": "V",
         "tau1": "N.m", "tau2": "N.m", "x_d": "m", "y_d": "m", "q1_d": "rad", "q2_d": "rad",
         "i1_d": "A", "i2_d": "A"}
REFERENCE_SIGNALS = ("x_d", "y_d", "q1_d", "q2_d")


def _union(attribute: str) -> tuple[str, ...]:
    names = []
    for cls in CONTROLLERS.values():
        names += [n for n in getattr(cls, attribute) if n not in names]
    return tuple(names)


MEASUREMENTS = _union("inputs")
COMMANDS = _union("outputs")
SIGNALS = tuple(n for n in _union("signals") if n not in COMMANDS)


#: the FMU's own parameters, which no law's may shadow
OWN_PARAMETERS = ("name", "period")


def _parameter_table():
    """name -> (spec of the default law or the first law having it, {law: default})."""
    table = {}
    signals = set(MEASUREMENTS) | set(COMMANDS) | set(SIGNALS)
    for law, cls in sorted(CONTROLLERS.items(), key=lambda kv: kv[0] != DEFAULT_LAW):
        for name, spec in cls.PARAMETERS.items():
            if name in OWN_PARAMETERS or name in signals:
                raise TypeError(f"controller '{law}' parameter {name} has the name of one of "
                                "Controller.fmu's own variables: rename it")
            if name not in table:
                table[name] = (spec, {})
            elif table[name][0].kind != spec.kind:
                raise TypeError(f"controller parameter {name} is a {spec.kind} in {law} but a "
                                f"{table[name][0].kind} elsewhere: one FMU variable cannot be both")
            table[name][1][law] = spec.default
    return table


PARAMETERS = _parameter_table()


def _defaults_text(defaults: dict) -> str:
    """' (default: 4 for task_space, joint_space; 10 for torque_task_space, ...)' when the
    laws' defaults differ, else ''."""
    by_value = {}
    for law, value in defaults.items():
        by_value.setdefault(repr(value), []).append(law)
    if len(by_value) < 2:
        return ""
    return " (default: " + "; ".join(f"{v} for {', '.join(laws)}"
                                     for v, laws in by_value.items()) + ")"


class Controller(Fmi2Slave):
    author = "robocosim"
    description = ("The paper's discrete-time control laws (robocosim controllers/), "
                   "sampled every `period` s, commands held between samples")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=2.0, step_size=1e-4)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._values = {"name": DEFAULT_LAW, "period": DEFAULT_PERIOD}
        self._given = set()  # parameters the host set: the others take the law's default
        self._initialized = False
        self._law = None
        self._t0 = 0.0
        self._next = 0  # index n of the next sample instant t0 + n period
        self._in = [0.0] * len(MEASUREMENTS)
        self._out = [0.0] * (len(COMMANDS) + len(SIGNALS))
        self._in_slot, self._out_slot = {}, {}
        for j, name in enumerate(MEASUREMENTS):
            vr = self._real(name, Fmi2Causality.input, f"measurement {name}", start=0.0)
            self._in_slot[vr] = j
        for j, name in enumerate(COMMANDS + SIGNALS):
            what = "command" if name in COMMANDS else "signal"
            # discrete: held between samples (a host can tell a sampled component by it)
            vr = self._real(name, Fmi2Causality.output, f"{what} {name}, held between samples",
                            initial=Fmi2Initial.calculated,
                            variability=Fmi2Variability.discrete)
            self._out_slot[vr] = j
        self._parameter(String, "name", f"control law: one of {', '.join(CONTROLLERS)}")
        self._parameter_real("period", "s", "sample period (a whole number of steps)")
        for name, (spec, defaults) in PARAMETERS.items():
            doc = spec.doc + _defaults_text(defaults)
            if spec.kind == "pair":
                for k in (1, 2):
                    self._values[f"{name}_{k}"] = float(spec.default[k - 1])
                    self._parameter_real(f"{name}_{k}", None, f"{doc} [{k}]")
                continue
            self._values[name] = spec.default
            kind = {"float": None, "int": Integer, "bool": Boolean, "choice": String}[spec.kind]
            if kind is None:
                self._parameter_real(name, None, doc)
            else:
                self._parameter(kind, name, doc)

    # -- declarations ------------------------------------------------------------------
    def _real(self, name, causality, description, **kw):
        kw.setdefault("variability", Fmi2Variability.continuous)
        var = UnitReal(name, unit=UNITS.get(name), description=description,
                       causality=causality, getter=self._reader(name),
                       setter=self._writer(name), **kw)
        self.register_variable(var)
        return var.value_reference

    def _reader(self, name):
        if name in MEASUREMENTS:
            j = MEASUREMENTS.index(name)
            return lambda: self._in[j]
        j = (COMMANDS + SIGNALS).index(name)
        return lambda: self._out[j]

    def _writer(self, name):
        if name not in MEASUREMENTS:
            return None
        j = MEASUREMENTS.index(name)

        def write(value):
            self._in[j] = value
        return write

    def _parameter(self, kind, name, description):
        self.register_variable(kind(name, description=description,
                                    causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    getter=lambda: self._values[name],
                                    setter=lambda value: self._set_parameter(name, value)))

    def _parameter_real(self, name, unit, description):
        self.register_variable(_InfReal(name, unit=unit, description=description,
                                        causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed,
                                        getter=lambda: self._values[name],
                                        setter=lambda value: self._set_parameter(name, value)))

    def _set_parameter(self, name, value):
        if self._initialized:
            self._fail(f"{self.instance_name}: parameter '{name}' is fixed: it can be set "
                       "only before fmi2ExitInitializationMode")
        self._values[name] = value
        self._given.add(name)

    # -- FMI calls -----------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t0 = float(start_time)

    def get_real(self, vrs):
        get = self.vars
        return [float(get[vr].getter()) for vr in vrs]

    def set_real(self, vrs, values):
        slots, inputs = self._in_slot, self._in
        for vr, value in zip(vrs, values):
            j = slots.get(vr)
            if j is None:
                self.vars[vr].setter(float(value))
                continue
            if not math.isfinite(value):
                self._fail(f"{self.instance_name}: non-finite value {value!r} for "
                           f"'{MEASUREMENTS[j]}'")
            inputs[j] = float(value)

    def exit_initialization_mode(self):
        name, period = self._values["name"], self._values["period"]
        params = {}
        for pname, (spec, _) in PARAMETERS.items():
            if spec.kind == "pair":
                keys = (f"{pname}_1", f"{pname}_2")
                if any(k in self._given for k in keys):
                    params[pname] = [self._values[k] for k in keys]
            elif pname in self._given:
                params[pname] = self._values[pname]
        if not (isinstance(period, float) and math.isfinite(period) and period > 0):
            self._fail(f"{self.instance_name}: period = {period!r} s must be a finite "
                       "number > 0")
        try:
            law = make_controller(name, period, params)
        except (ValueError, TypeError, ArithmeticError) as err:
            self._fail(f"{self.instance_name}: {err}")
        self._law = law
        self._law_inputs = itemgetter(*[MEASUREMENTS.index(n) for n in law.inputs])
        if len(law.inputs) == 1:
            one = self._law_inputs
            self._law_inputs = lambda v: (one(v),)
        outputs = COMMANDS + SIGNALS
        self._law_outputs = [outputs.index(n) for n in (*law.outputs, *law.signals)]
        self._out = [0.0] * len(outputs)
        self._next = 0
        nominal = getattr(law, "nominal", None)
        if nominal is not None:  # the reference at t0 is known before any measurement
            X, _, _, q = nominal.reference(self._t0)[:4]
            for n, v in zip(REFERENCE_SIGNALS, (X[0], X[1], q[0], q[1])):
                if n in law.signals:
                    self._out[outputs.index(n)] = float(v)
        self._initialized = True

    def do_step(self, current_time, step_size):
        law = self._law
        period = law.dt
        tol = TIME_TOLERANCE * min(step_size, period)
        instant = self._t0 + self._next * period
        if current_time >= instant - tol:
            if current_time > instant + tol:
                self._fail(f"{self.instance_name}: sample instant t = {instant:.10g} s was "
                           f"stepped over (this step starts at t = {current_time:.10g} s): "
                           f"the period {period:g} s must be a whole number of steps")
            try:
                u, sig = law.step(instant, self._law_inputs(self._in))
            except Exception as err:  # a singular Jacobian, a path out of reach, ...
                self._fail(f"{self.instance_name}: controller '{law.name}' raised "
                           f"{type(err).__name__}: {err} at t = {current_time:.10g} s")
            values = (*u, *sig)
            if not all(map(math.isfinite, values)):
                self._fail(f"{self.instance_name}: controller '{law.name}' returned non-finite "
                           f"commands {tuple(u)} at t = {current_time:.10g} s")
            out = self._out
            for j, v in zip(self._law_outputs, values):
                out[j] = v
            self._next += 1
            instant = self._t0 + self._next * period
        if instant < current_time + step_size - tol:
            self._fail(f"{self.instance_name}: the step from t = {current_time:.10g} s of "
                       f"{step_size:g} s passes the sample instant t = {instant:.10g} s: "
                       f"the period {period:g} s must be a whole number of steps")
        return True

    # -- state (for step rejection): the parameters, inputs, held outputs, law memory ----
    def _get_fmu_state(self):
        law = self._law
        return {"values": dict(self._values), "given": sorted(self._given),
                "in": list(self._in), "out": list(self._out), "next": self._next,
                "prev_id": None if law is None or getattr(law, "_prev_id", None) is None
                else list(law._prev_id)}

    def _set_fmu_state(self, state):
        self._values.update(state["values"])
        self._given = set(state["given"])
        self._in[:] = state["in"]
        self._out[:] = state["out"]
        self._next = state["next"]
        if self._law is not None and hasattr(self._law, "_prev_id"):
            prev = state["prev_id"]
            self._law._prev_id = None if prev is None else tuple(prev)

    def _fail(self, message):
        """Log `message` as an error and raise (pythonfmu's wrapper reports the failure)."""
        self.log(message, Fmi2Status.error)
        raise ValueError(message)


class _InfReal(UnitReal):
    """A Real whose infinite start value is written as XML Schema spells it (INF)."""

    def to_xml(self):
        node = super().to_xml()
        real = node.find("Real")
        start = real.get("start")
        if start in ("inf", "-inf"):
            real.set("start", start.upper())
        return node
