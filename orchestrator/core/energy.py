"""Power bonds: the energy residual of every exchange, and ECCO's adaptive step.

A power bond joins two components X and Y by two connections in opposite
directions whose product is a power: X's effort output e (the motor's
torque tau = H i, eq. 2) goes to Y's input, Y's flow output f (the arm's
shaft speed qd) comes back to X's input. A scenario names its bonds by the
two outputs, ``[simulation] power_bonds = [["motor.tau1", "arm.qd1"], ...]``
(SSD connector names; nothing here knows which signals those are).

Over an exchange [t_k, t_k + h] each side sees the other's output held. By
its own account X delivers P_X = e_X * f_held and Y receives
P_Y = e_held * f_Y; the **energy residual** of the exchange is

    dE = (P_Y - P_X) h = (tau_held qd_arm - tau_motor qd_held) h,

both products taken with the held inputs and the outputs at the end of the
step (rectangle rule), as libcosim's ``ecco_algorithm::adjust_step_size``
does (src/cosim/algorithm/ecco_algorithm.cpp; Sadjina, Kyllingstad, Skjong,
Pedersen, Engineering with Computers 2017: the energy residual of a power
bond). dE > 0 is energy the coupling created. Values are taken in SI (each
variable's own unit), so a [ports]-renamed vendor FMU in rpm or mA, or an SSP
gear, changes nothing; a bond whose units do not multiply to a power is refused.

:class:`EnergyMeter` sums the residual of every exchange; :class:`EnergyObserver`
runs it for any algorithm (Jacobi, Gauss-Seidel: after each step the bus holds
the inputs each FMU held and its outputs at the step's end); :class:`EccoAlgorithm`
runs it on its own micro steps and steers their length by it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..common.errors import ScenarioError

#: [simulation] keys of the ecco algorithm: key -> (default, lower, upper, what it is);
#: a default of None: relative to the communication step (see EccoParams.resolve).
#: Defaults are libcosimpy's README example (after Sadjina et al.), the tolerances ours.
ECCO_KEYS = {
    "ecco_safety_factor": (0.8, 0.0, 1.0, "safety factor of the step controller (0, 1]"),
    "ecco_initial_step": (None, 0.0, math.inf, "first micro step [s] (default: the step)"),
    "ecco_min_step": (None, 0.0, math.inf, "shortest micro step [s] (default: step / 100)"),
    "ecco_max_step": (None, 0.0, math.inf, "longest micro step [s] (default: the step)"),
    "ecco_min_change_rate": (0.2, 0.0, 1.0, "smallest step ratio per micro step (0, 1]"),
    "ecco_max_change_rate": (1.5, 1.0, math.inf, "largest step ratio per micro step >= 1"),
    "ecco_abs_tolerance": (1e-6, 0.0, math.inf, "absolute energy tolerance [J] >= 0"),
    "ecco_rel_tolerance": (1e-6, 0.0, math.inf, "relative energy tolerance >= 0"),
    "ecco_p_gain": (0.2, 0.0, math.inf, "proportional gain of the PI controller >= 0"),
    "ecco_i_gain": (0.15, 0.0, math.inf, "integral gain of the PI controller > 0"),
}
_OPEN_BELOW = {"ecco_safety_factor", "ecco_initial_step", "ecco_min_step", "ecco_max_step",
               "ecco_min_change_rate", "ecco_i_gain"}  # these must be > lower, not >=
POWER = (1, 2, -3, 0, 0, 0, 0)  # kg m^2 s^-3 (rad aside): units.EXPONENTS without rad


@dataclass(frozen=True)
class EccoParams:
    """libcosim's ``ecco_algorithm_params`` (include/cosim/algorithm/ecco_algorithm.hpp)."""

    safety_factor: float
    initial_step: float
    min_step: float
    max_step: float
    min_change_rate: float
    max_change_rate: float
    abs_tolerance: float
    rel_tolerance: float
    p_gain: float
    i_gain: float

    @classmethod
    def resolve(cls, given: dict, step: float) -> EccoParams:
        """The parameters from the scenario's ``ecco_*`` keys, defaults filled in."""
        values = {k: given.get(k, d) for k, (d, *_rest) in ECCO_KEYS.items()}
        values["ecco_initial_step"] = given.get("ecco_initial_step", step)
        values["ecco_max_step"] = given.get("ecco_max_step", step)
        values["ecco_min_step"] = given.get("ecco_min_step", min(step / 100.0,
                                                                 values["ecco_max_step"]))
        return cls(**{k.removeprefix("ecco_"): float(v) for k, v in values.items()})


def ecco_parameters(sc) -> dict | None:
    """The ecco parameters a run uses, defaults filled in (run.json); None for others."""
    if getattr(sc, "algorithm", None) != "ecco" or sc.step_size is None:
        return None
    return vars(EccoParams.resolve(sc.ecco, sc.step_size)).copy()


def check_settings(sc, where) -> None:
    """Refuse, by name, power bonds and ecco settings no run can have (Scenario.check)."""
    bonds = getattr(sc, "power_bonds", None) or []
    for pair in bonds:
        if (not isinstance(pair, (list, tuple)) or len(pair) != 2
                or not all(isinstance(n, str) and n.count(".") >= 1 and all(n.split(".", 1))
                           for n in pair)):
            raise ScenarioError(f"{where}: power_bonds entry {pair!r} must be two outputs "
                                "[\"X.effort\", \"Y.flow\"], e.g. [\"motor.tau1\", \"arm.qd1\"]")
        if pair[0].split(".", 1)[0] == pair[1].split(".", 1)[0]:
            raise ScenarioError(f"{where}: power_bonds entry {list(pair)}: both outputs are on "
                                f"'{pair[0].split('.', 1)[0]}'; a bond joins two components")
    names = [tuple(p) for p in bonds]
    if len(set(names)) != len(names):
        raise ScenarioError(f"{where}: power_bonds lists a bond twice")
    ecco = getattr(sc, "ecco", None) or {}
    if ecco and sc.algorithm != "ecco":  # never silently ignored
        raise ScenarioError(f"{where}: {', '.join(sorted(ecco))} set, but the algorithm is "
                            f"'{sc.algorithm}': the ecco_* keys are for algorithm 'ecco'")
    for key, value in ecco.items():
        if key not in ECCO_KEYS:
            raise ScenarioError(f"{where}: unknown key 'simulation.{key}' (ecco keys: "
                                f"{', '.join(ECCO_KEYS)})")
        _d, lo, hi, what = ECCO_KEYS[key]
        bad = (isinstance(value, bool) or not isinstance(value, (int, float))
               or not math.isfinite(value) or value > hi
               or (value <= lo if key in _OPEN_BELOW else value < lo))
        if bad:
            raise ScenarioError(f"{where}: {key} = {value!r}: {what}")
    if sc.algorithm != "ecco":
        return
    if not bonds:
        raise ScenarioError(f"{where}: algorithm 'ecco' steers its step by the energy residual "
                            "of power bonds: set [simulation] power_bonds, e.g. "
                            "[[\"motor.tau1\", \"arm.qd1\"], [\"motor.tau2\", \"arm.qd2\"]]")
    if sc.step_size is None:
        return
    p = EccoParams.resolve(ecco, sc.step_size)
    if p.min_step > p.max_step:
        raise ScenarioError(f"{where}: ecco_min_step = {p.min_step:g} s is longer than "
                            f"ecco_max_step = {p.max_step:g} s")
    if p.min_step > sc.step_size * (1 + 1e-12):
        raise ScenarioError(f"{where}: ecco_min_step = {p.min_step:g} s is longer than the "
                            f"communication step {sc.step_size:g} s: micro steps never cross "
                            "a communication point")
    if p.max_step > sc.step_size * (1 + 1e-12):
        raise ScenarioError(f"{where}: ecco_max_step = {p.max_step:g} s is longer than the "
                            f"communication step {sc.step_size:g} s: micro steps never cross "
                            "a communication point, so it would never be reached")
    if not p.min_step <= p.initial_step <= p.max_step:
        raise ScenarioError(f"{where}: ecco_initial_step = {p.initial_step:g} s must lie "
                            f"between ecco_min_step = {p.min_step:g} s and ecco_max_step = "
                            f"{p.max_step:g} s")


# -- the bonds, resolved on the bus ------------------------------------------------------
@dataclass
class _Side:
    """One value of a bond on the bus: buffer, index, and value_SI = k * value + o."""

    buf: object
    index: int
    k: float
    o: float
    name: str


@dataclass
class Bond:
    label: str  # "motor.tau1 <-> arm.qd1"
    effort_out: _Side  # X's output e
    flow_in: _Side  # X's input: Y's f held
    effort_in: _Side  # Y's input: X's e held
    flow_out: _Side  # Y's output f


def _si_of(fit, inst, var, connector, slave, where):
    """(factor, offset) from the variable's value to SI, or a ScenarioError naming it."""
    from .units import known_units, unit_of_variable, units_of

    row = fit.rows_by_port.get((inst, connector)) if fit is not None else None
    unit = (row.unit if row is not None and row.unit else None) or unit_of_variable(
        slave.variable(var))
    defined = {**known_units(), **getattr(fit.system, "units", {})} if fit else known_units()
    md = getattr(fit, "model_descriptions", {}).get(inst) if fit else None
    if md is None:
        md = getattr(slave, "model_description", None)
    if md is not None:
        defined.update(units_of(md))
    if unit is None or unit not in defined:
        what = "has no unit" if unit is None else f"has unit '{unit}' that nothing defines"
        raise ScenarioError(f"{where}: {inst}.{connector} {what}; the energy residual in J "
                            "needs both units of the bond")
    u = defined[unit]
    return u, u.factor, u.offset


def resolve_bonds(execution, pairs, where) -> list[Bond]:
    """The bonds on the bus: each named output must be connected to the other component,
    and each side's two units must multiply to a power; refused by name otherwise."""
    return [_resolve_bond(execution, first, second, where) for first, second in pairs]


def _resolve_bond(execution, first, second, where) -> Bond:
    bus, fit = execution.bus, getattr(execution, "fit", None)
    rows = fit.rows_by_port if fit is not None else {}
    label = f"{where}: power bond [\"{first}\", \"{second}\"]"
    ends = []
    for name in (first, second):
        inst, _, connector = name.partition(".")
        if inst not in bus.ports:
            raise ScenarioError(f"{label}: no component '{inst}' (components: "
                                f"{', '.join(bus.ports)})")
        row = rows.get((inst, connector))
        ends.append((inst, connector, row.variable if row is not None and row.variable
                     else connector))
    (xi, xc, xv), (yi, yc, yv) = ends
    y_in = _link(bus.system, xi, xc, xv, yi, label)  # X's effort -> Y's input
    x_in = _link(bus.system, yi, yc, yv, xi, label)  # Y's flow -> X's input
    #: FMU variable -> SSD connector ([ports] renames), for units and messages
    connector_of = {(i, r.variable): c for (i, c), r in rows.items() if r.variable}
    sides = [_side(execution, bus.ports[i], v, out, connector_of.get((i, v), v), label)
             for i, v, out in ((xi, xv, True), (xi, x_in, False), (yi, y_in, False),
                               (yi, yv, True))]
    for (a, ua), (b, ub) in ((sides[0], sides[1]), (sides[2], sides[3])):
        if _dimension(ua, ub) != POWER:
            raise ScenarioError(f"{label}: {a.name} [{ua.name}] x {b.name} [{ub.name}] is "
                                "not a power (W = kg m^2 s^-3); a bond is an effort and a flow")
    return Bond(f"{first} <-> {second}", *(side for side, _unit in sides))


def _dimension(ua, ub) -> tuple:
    from .units import EXPONENTS

    rad = EXPONENTS.index("rad")  # a pseudo-unit (units.py): N.m x rad/s is a power
    return tuple(x + y for j, (x, y) in enumerate(zip(ua.exponents, ub.exponents)) if j != rad)


def _link(system, src_i, src_c, src_v, dst_i, label) -> str:
    """The input of dst_i that output src_i.src_v feeds (exactly one), or refused."""
    found = [c for c in system.connections if c.start.element == src_i
             and c.start.connector == src_v and c.end.element == dst_i]
    if len(found) != 1:
        raise ScenarioError(f"{label}: {src_i}.{src_c} is connected to "
                            f"{'no input' if not found else f'{len(found)} inputs'} of "
                            f"'{dst_i}' in {system.path}; a bond's two outputs each feed the "
                            "other component")
    return found[0].end.connector


def _side(execution, port, var, is_output, connector, label):
    unit, k, o = _si_of(getattr(execution, "fit", None), port.name, var, connector, port.slave,
                        label)
    if is_output:
        buf, index = port.out_buf, execution.bus._out_index[(port.name, var)]
    else:
        buf, index = port.in_buf, port.in_names.index(var)
    return _Side(buf, index, k, o, f"{port.name}.{connector}"), unit


# -- the meter ---------------------------------------------------------------------------
def _compile_powers(bonds: list[Bond]):
    """A function returning (sum |P_Y - P_X|, sum (P_Y - P_X), sum |P_X|, (|P_Y - P_X|, ...))
    over the bonds, read from the bus, compiled once: a
    plain loop over the bonds costs several microseconds a step (ctypes indexing and
    unpacking), which the meter adds to every step of every run that declares bonds."""
    env = {}

    def value(side, name):
        env[name] = side.buf
        text = f"{name}[{side.index}]"
        if side.k != 1.0:
            text = f"{side.k!r} * {text}"
        if side.o != 0.0:
            text = f"({text} + {side.o!r})"
        return text

    lines = []
    for j, b in enumerate(bonds):
        p_x = f"{value(b.effort_out, f'eo{j}')} * {value(b.flow_in, f'fi{j}')}"  # e_X f_held
        p_y = f"{value(b.effort_in, f'ei{j}')} * {value(b.flow_out, f'fo{j}')}"  # e_held f_Y
        lines += [f"    x{j} = {p_x}", f"    r{j} = {p_y} - x{j}"]
    n = range(len(bonds))
    total = lambda f: " + ".join(f.format(j) for j in n) or "0.0"  # noqa: E731
    lines.append(f"    return ({total('abs(r{})')}, {total('r{}')}, {total('abs(x{})')}, "
                 f"({', '.join(f'abs(r{j})' for j in n)}{',' if len(n) == 1 else ''}))")
    source = "def powers():\n" + "\n".join(lines) + "\n"
    exec(compile(source, "<power bonds>", "exec"), env)  # noqa: S102 (our own text)
    return env["powers"]


class EnergyMeter:
    """The energy residual of each exchange of the bonds, summed over a run.

    ``exchange(h)`` reads the bus after a step of length h (held inputs, outputs at the
    step's end) and returns each bond's power residual |P_Y - P_X| [W].
    """

    def __init__(self, bonds: list[Bond]):
        self.bonds = bonds
        self._powers = _compile_powers(bonds)
        self.unmetered = None  # why the run's residual is not known (then stats say None)
        self.reset()

    def reset(self):
        self.abs_total = self.net_total = self.transferred = self.max_step = 0.0
        self.exchanges = 0

    def exchange(self, h: float):
        """Meter one exchange of length h; each bond's |P_Y - P_X| [W]."""
        step_abs, net, transferred, residuals = self._powers()
        step_abs *= h
        self.abs_total += step_abs
        self.net_total += net * h
        self.transferred += transferred * h
        if step_abs > self.max_step:
            self.max_step = step_abs
        self.exchanges += 1
        return residuals

    def state(self):
        return (self.abs_total, self.net_total, self.transferred, self.max_step,
                self.exchanges)

    def set_state(self, s):
        (self.abs_total, self.net_total, self.transferred, self.max_step,
         self.exchanges) = s

    def stats(self) -> dict:
        """metrics: energy_residual_J = sum of |dE| over exchanges and bonds; its largest
        value in one exchange; the signed sum (energy created by the coupling); the energy
        X delivered (sum of |P_X| h); their ratio."""
        if self.unmetered is not None:
            return {"energy_residual_J": None, "energy_residual_note": self.unmetered}
        return {
            "energy_residual_J": self.abs_total,
            "max_step_energy_residual_J": self.max_step,
            "energy_residual_net_J": self.net_total,
            "energy_transferred_J": self.transferred,
            "energy_residual_relative": (self.abs_total / self.transferred
                                         if self.transferred > 0 else None),
            "energy_exchanges": self.exchanges,
            "power_bonds": len(self.bonds),
        }


class EnergyObserver:
    """The meter after every step of any algorithm (Jacobi, Gauss-Seidel, refined); an
    observer (observers.py), without importing it: scenario.py imports this module."""

    #: a point seen twice is metered once: the Python loop sees the point where the compiled
    #: loop (native/rcloop.c, which meters its own steps: native_meter_spec) hands over
    step_complete_idempotent = True

    def __init__(self, meter: EnergyMeter):
        self.meter = meter
        self.last = None  # (k, t) of the last point seen

    def simulation_initialized(self, execution, n_steps):
        pass

    def simulation_ended(self, result):
        pass

    def step_complete(self, k, t):
        if self.last is not None and self.meter.unmetered is None:
            k0, t0 = self.last
            if k - k0 == 1:
                self.meter.exchange(t - t0)
            elif k != k0:  # the native stepper ran a stretch without Python
                self.meter.unmetered = (f"steps {k0} to {k} ran without the meter (native "
                                        "stepper): run with --stepper python")
        self.last = (k, t)

    # -- the compiled controller loop (native/rcloop.c) meters the steps it runs itself:
    # the same arithmetic, without a call into Python at every step
    def native_meter_spec(self) -> dict | None:
        """The bonds' bus addresses, factors and offsets for rcloop.c (meter_* entries of
        its state), or None when the meter does not meter (it is then left to Python)."""
        import ctypes

        if self.meter.unmetered is not None:
            return None
        sides = [s for b in self.meter.bonds
                 for s in (b.effort_out, b.flow_in, b.effort_in, b.flow_out)]
        double = ctypes.sizeof(ctypes.c_double)
        self._native = {
            "meter_src": (ctypes.c_void_p * len(sides))(
                *[ctypes.addressof(s.buf) + s.index * double for s in sides]),
            "meter_factor": (ctypes.c_double * len(sides))(*[s.k for s in sides]),
            "meter_offset": (ctypes.c_double * len(sides))(*[s.o for s in sides]),
            "meter_acc": (ctypes.c_double * 5)(),
        }
        spec = {name: ctypes.addressof(a) for name, a in self._native.items()}
        spec["meter_n"] = len(self.meter.bonds)
        return spec

    def to_native(self) -> None:
        """Before the compiled loop runs: the totals so far into its accumulator."""
        m = self.meter
        self._native["meter_acc"][:] = [m.abs_total, m.net_total, m.transferred, m.max_step,
                                        float(m.exchanges)]

    def from_native(self, k: int, t: float) -> None:
        """After the compiled loop returned at point k (time t): its totals back, and k as
        the last point seen (the Python loop's call at k is then a repeat)."""
        m = self.meter
        m.abs_total, m.net_total, m.transferred, m.max_step, exchanges = \
            self._native["meter_acc"][:]
        m.exchanges = int(exchanges)
        self.last = (k, t)


def attach_meter(execution):
    """The run's energy meter (None without power bonds): the algorithm's own when it meters
    its exchanges itself (ecco), else an EnergyObserver added to the run's observers."""
    own = getattr(execution.algorithm, "meter", None)
    if own is not None:
        return own
    sc = execution.scenario
    if not getattr(sc, "power_bonds", None):
        return None
    where = f"{sc.path or 'scenario'}: [simulation] power_bonds"
    meter = EnergyMeter(resolve_bonds(execution, sc.power_bonds, where))
    if sc.step_rejection or sc.coupling == "input-derivatives":
        meter.unmetered = ("not metered: step_rejection splits steps, input derivatives ramp "
                           "the inputs; the held-input residual does not apply")
    # an observer of every step (Observer.every_step): where the native stepper would run
    # stretches between controller samples in C, it comes back after each step for it
    execution.observers.append(EnergyObserver(meter))
    return meter


def run_stats(execution) -> dict:
    """RunResult.algorithm_stats: the algorithm's stats() and the energy meter's."""
    alg = getattr(execution, "algorithm", None)
    stats = dict(alg.stats()) if hasattr(alg, "stats") else {}
    meter = getattr(execution, "energy_meter", None)
    if meter is not None and meter is not getattr(alg, "meter", None):
        stats.update(meter.stats())
    return stats


# -- ECCO --------------------------------------------------------------------------------
class PowerResidualController:
    """libcosim's step controller (ecco_algorithm.cpp, ``adjust_step_size``), after Sadjina
    et al. 2017: from the bonds' power residuals r_j of a step of length h,

        energy level   L   = max_j r_j h
        error estimate eps = sqrt(mean_j ((r_j h) / (abs_tol + rel_tol L))^2)
        gain           g   = clamp(safety eps^-(p + i) eps_prev^p, min_rate, max_rate)
        next step      h'  = clamp(g h, min_step, max_step)

    (a PI controller on log eps); h is kept when eps or eps_prev is 0, and the first step
    does not adapt (libcosim adapts from its second step, eps_prev starting at 1). Note:
    libcosim's relative tolerance scales with the largest residual, not with the energy
    transferred; followed here so that both tools take the same steps.
    """

    def __init__(self, p: EccoParams):
        self.p = p
        self.steps = 0
        self.previous_error = 1.0

    def next_step(self, h: float, residuals: list[float]) -> float:
        p = self.p
        self.steps += 1
        if self.steps < 2 or not residuals:
            return h
        level = max(residuals) * h
        scale = p.abs_tolerance + p.rel_tolerance * level
        if scale <= 0.0:  # both tolerances 0 and no residual: nothing to steer by
            return h
        error = math.sqrt(sum((r * h / scale) ** 2 for r in residuals) / len(residuals))
        if self.previous_error == 0.0 or error == 0.0:
            self.previous_error = error
            return h
        gain = p.safety_factor * error ** (-p.i_gain - p.p_gain) * self.previous_error ** p.p_gain
        gain = min(max(gain, p.min_change_rate), p.max_change_rate)
        self.previous_error = error
        return min(max(gain * h, p.min_step), p.max_step)


class EccoAlgorithm:
    """ECCO between communication points: each ``step(t, H)`` (a controller period, or the
    communication step) is covered by micro steps whose length the power residual steers
    (:class:`PowerResidualController`), never crossing t + H, so the controller samples at
    its period exactly. Each micro step is a Jacobi exchange and step, as libcosim's
    ecco_algorithm does (every slave steps from the same exchange): the residual then
    compares two accounts of the same interval, and the steps can be compared with
    libcosim's. A step that would leave less than min_step before t + H takes the rest
    (or half of it, when the rest is longer than max_step).
    """

    name = "ecco"
    keep_step_log = False  # True: step_log holds every micro step's (t, h) (tests)

    def __init__(self, bus, bonds: list[Bond], params: EccoParams):
        from .algorithm import JacobiAlgorithm

        self.inner = JacobiAlgorithm(bus)
        self.meter = EnergyMeter(bonds)
        self.params = params
        self.controller = PowerResidualController(params)
        self.h = params.initial_step
        self.macro_steps = self.micro_steps = self.max_micro_steps = 0
        self.shortest, self.longest = math.inf, 0.0
        self.step_log = [] if self.keep_step_log else None

    @classmethod
    def from_execution(cls, execution) -> EccoAlgorithm:
        sc = execution.scenario
        where = f"{sc.path or 'scenario'}: [simulation] power_bonds"
        bonds = resolve_bonds(execution, sc.power_bonds, where)
        return cls(execution.bus, bonds, EccoParams.resolve(sc.ecco, sc.step_size))

    #: the stability margin (studies/margin.py) branches a run: the kicked branch must take
    #: the micro steps the unkicked one took, or the difference it measures is the two step
    #: sequences', not the kick's growth
    recording: list | None = None  # micro steps (h, last) appended here while not None
    replaying: list | None = None  # micro steps taken from here while not None

    def record_steps(self) -> None:
        self.recording, self.replaying = [], None

    def replay_steps(self, steps: list) -> None:
        self.recording, self.replaying = None, list(reversed(steps))

    def stop_steps(self) -> list:
        steps, self.recording, self.replaying = self.recording, None, None
        return steps or []

    def step(self, t: float, H: float) -> None:
        p, end = self.params, t + H
        tau, n = t, 0
        while True:
            if self.replaying is not None and self.replaying:
                h, last = self.replaying.pop()
            else:
                rest = H if n == 0 else end - tau  # H itself: one micro step is Jacobi's step
                h = min(self.h, rest)
                last = rest - h < p.min_step  # nothing, or a sliver, would be left
                if last:
                    h = rest if rest <= p.max_step else 0.5 * rest
                    last = h == rest
            if self.recording is not None:
                self.recording.append((h, last))
            self.inner.step(tau, h)
            residuals = self.meter.exchange(h)
            self.h = self.controller.next_step(h, residuals)
            n += 1
            self.shortest, self.longest = min(self.shortest, h), max(self.longest, h)
            if self.step_log is not None:
                self.step_log.append((tau, h))
            if last:
                break
            tau += h
        self.macro_steps += 1
        self.micro_steps += n
        self.max_micro_steps = max(self.max_micro_steps, n)

    def stats(self) -> dict:
        m = self.macro_steps
        out = {"micro_steps": self.micro_steps / m if m else None,
               "max_micro_steps": self.max_micro_steps, "micro_steps_total": self.micro_steps,
               "min_micro_step_s": self.shortest if self.micro_steps else None,
               "max_micro_step_s": self.longest if self.micro_steps else None}
        out.update(self.meter.stats())
        return out

    def save_state(self):
        """The step controller's memory and the counters (for branching a run)."""
        c = self.controller
        return (self.h, c.steps, c.previous_error, self.macro_steps, self.micro_steps,
                self.max_micro_steps, self.shortest, self.longest, self.meter.state())

    def restore_state(self, s) -> None:
        c = self.controller
        (self.h, c.steps, c.previous_error, self.macro_steps, self.micro_steps,
         self.max_micro_steps, self.shortest, self.longest, meter) = s
        self.meter.set_state(meter)
