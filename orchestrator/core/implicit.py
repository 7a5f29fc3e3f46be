"""Implicit coupling: each communication step repeated from saved FMU states until the
exchanged signals converge (a fixed-point iteration on the coupling, as INTO-CPS
Maestro's "stabilisation" and CoFmuPy's iterative Jacobi do).

One step from t_k to t_k+1 = t_k + h. Every FMU's state is saved; u_k are the coupled
signals at t_k (each connection's value, after its SSP transformation). The first guess g
of their values at t_k+1 is 2 u_k - u_k-1 (``first_guess = "extrapolate"``, the default:
the iteration starts closer, half the iterations at 0.1 ms) or u_k (``"start"``). An
iteration restores the states, steps every FMU with its coupled inputs held at

- ``hold = "end"``:  g                  (the end-of-step value: backward-Euler-like,
                                         first order, strongly damped),
- ``hold = "mean"``: (u_k + g) / 2      (trapezoidal, second order),

reads the outputs, and takes their values at t_k+1 as the new guess g'. Inside an
iteration the FMUs step all from g (``inner = "jacobi"``) or one after another, each
from the fresh outputs of those before it (``inner = "gauss-seidel"``, in the scenario's
``order``, staged as Gauss-Seidel stages it). The step is accepted when

    max_j |g'_j - g_j| / s_j  <=  tolerance,

s_j being the largest magnitude signal j has had so far in the run (at the steps' starts
and in the iterations' results: the criterion is free of units and does not tighten
where a signal crosses zero). Maestro compares the outputs of two iterations with an
absolute and a relative tolerance; CoFmuPy the inputs it set with the outputs it got,
absolutely (1e-3, 10 iterations); both take the last iteration when the limit is
reached, without a word.
Here a step still apart after ``max_iterations`` iterations stops the run
(``nonconvergence = "fail"``, the default: the tolerance asked for is then met at
every accepted step, or the run says where it was not), or is accepted as it stands and
counted (``"accept"``: a fixed iteration budget). With one iteration from the first guess
"start" the scheme is plain Jacobi (or Gauss-Seidel).

An FMU must restore its whole state: the first step is done twice from the saved states
and must give the same outputs, or the run stops saying which FMU did not.

Between steps the algorithm keeps only the signal scales s_j, u_k-1 and its counters:
:meth:`save_state` / :meth:`restore_state` give and take them (with the FMUs' own states,
a run can be branched and resumed exactly).
"""

from __future__ import annotations

import math

from ..common.errors import ScenarioError
from .algorithm import GaussSeidelAlgorithm, StepFailure, _fail, read_outputs

DEFAULT_TOLERANCE = 1e-6
DEFAULT_MAX_ITERATIONS = 20
DEFAULT_INNER, DEFAULT_HOLD = "gauss-seidel", "mean"  # fewer iterations; second order
MAX_ITERATIONS = 1000  # beyond: a step that never ends rather than an iteration limit
MIN_TOLERANCE = 1e-14  # a double's relative resolution: a finer change cannot be seen
INNER = ("jacobi", "gauss-seidel")
HOLDS = ("end", "mean")
NONCONVERGENCE = ("fail", "accept")
FIRST_GUESSES = ("extrapolate", "start")
#: the [simulation] keys, their types and what each sets
KEYS = {"implicit_tolerance": ((int, float), "tolerance"),
        "implicit_max_iterations": (int, "max_iterations"),
        "implicit_inner": (str, "inner"),
        "implicit_hold": (str, "hold"),
        "implicit_nonconvergence": (str, "nonconvergence"),
        "implicit_first_guess": (str, "first_guess")}


def check_options(options: dict, where) -> dict:
    """The scenario's implicit_* keys as constructor arguments; a wrong one refused by name."""
    from .slave import close_matches

    args = {}
    for key, value in options.items():
        if key not in KEYS:
            raise ScenarioError(f"{where}: unknown key '{key}'" + close_matches(key, KEYS))
        kind, arg = KEYS[key]
        if not isinstance(value, kind) or isinstance(value, bool):
            raise ScenarioError(f"{where}: {key} = {value!r} must be "
                                + {int: "a whole number", str: "a string"}.get(kind, "a number"))
        args[arg] = value
    tol = args.get("tolerance", DEFAULT_TOLERANCE)
    if not (math.isfinite(tol) and MIN_TOLERANCE <= tol < 1):
        raise ScenarioError(f"{where}: implicit_tolerance = {tol!r} must be at least "
                            f"{MIN_TOLERANCE:g} and below 1 (a relative change of the "
                            "coupled signals)")
    n = args.get("max_iterations", DEFAULT_MAX_ITERATIONS)
    if not 1 <= n <= MAX_ITERATIONS:
        raise ScenarioError(f"{where}: implicit_max_iterations = {n} must be 1 to "
                            f"{MAX_ITERATIONS}")
    for key, allowed in (("implicit_inner", INNER), ("implicit_hold", HOLDS),
                         ("implicit_nonconvergence", NONCONVERGENCE),
                         ("implicit_first_guess", FIRST_GUESSES)):
        value = options.get(key)
        if value is not None and value not in allowed:
            raise ScenarioError(f"{where}: {key} = '{value}' is not one of "
                                f"{', '.join(allowed)}" + close_matches(value, allowed))
    return args


def sampled_outputs(md) -> list[str]:
    """The Real outputs an FMU declares discrete (FMI: they change at sample instants only,
    held between): the mark of a sampled component, a controller say."""
    return [v.name for v in md.modelVariables if v.causality == "output"
            and v.variability == "discrete" and v.type in ("Real", "Float64", "Float32")]


class ImplicitAlgorithm:
    """Fixed-point iteration of each communication step (module docstring)."""

    name = "implicit"

    def __init__(self, bus, order=None, tolerance: float = DEFAULT_TOLERANCE,
                 max_iterations: int = DEFAULT_MAX_ITERATIONS, inner: str = DEFAULT_INNER,
                 hold: str = DEFAULT_HOLD, nonconvergence: str = "fail",
                 first_guess: str = "extrapolate"):
        check_options({"implicit_tolerance": tolerance, "implicit_max_iterations": max_iterations,
                       "implicit_inner": inner, "implicit_hold": hold,
                       "implicit_nonconvergence": nonconvergence,
                       "implicit_first_guess": first_guess}, "implicit coupling")
        stateless = [f"'{p.name}' ({p.slave.path.name})" for p in bus.ports.values()
                     if not p.slave.capabilities.canGetAndSetFMUstate]
        if stateless:
            raise ScenarioError(f"algorithm 'implicit' repeats each step from saved FMU states, "
                                f"but {', '.join(stateless)} cannot get and set its state "
                                "(canGetAndSetFMUstate is false); use jacobi or gauss-seidel")
        if inner == "gauss-seidel":  # the order checked and staged as Gauss-Seidel does it
            gs = GaussSeidelAlgorithm(bus, order)
            stages = [[p for p, _ in stage]
                      for stage in getattr(gs, "stages", [[s] for s in gs.sequence])]
        else:  # one stage: every FMU from the guess
            stages = [list(bus.ports.values())]
        self.ports = ports = [p for stage in stages for p in stage]
        self.tolerance, self.max_iterations = float(tolerance), int(max_iterations)
        self.inner, self.hold, self.nonconvergence = inner, hold, nonconvergence
        self.first_guess = first_guess
        # one coupled signal j per connection: (dst, di, src, si, factor, offset)
        self.transfers = [tr for p in ports for tr in bus.transfers[p.name]]
        self.names = [f"{p.name}.{p.in_names[tr[1]]}" for p in ports
                      for tr in bus.transfers[p.name]]
        n = len(self.transfers)
        # per stage, per port: the indices j of its coupled inputs
        self.stages, j = [], 0
        for stage in stages:
            members = []
            for p in stage:
                members.append((p, list(range(j, j + len(bus.transfers[p.name])))))
                j += len(bus.transfers[p.name])
            self.stages.append(members)
        stage_of = {id(p.out_buf): k for k, stage in enumerate(stages) for p in stage}
        #: signal j -> the stage of the port it comes from
        self.source_stage = [stage_of[id(tr[2])] for tr in self.transfers]
        self.scale = [0.0] * n
        self.previous = None  # u_k-1, for the extrapolated first guess
        self.steps = self.iterations = self.most_iterations = self.nonconverged = 0

    @classmethod
    def from_execution(cls, execution):
        """Built by execution.py from the run's bus and its scenario's implicit_* keys."""
        sc, bus = execution.scenario, execution.bus
        by_buffer = {id(p.out_buf): p for p in bus.ports.values()}
        feeding = {(by_buffer[id(src)].name, by_buffer[id(src)].out_names[si])
                   for transfers in bus.transfers.values() for _d, _i, src, si, _f, _o in transfers}
        for name, slave in execution.slaves.items():  # a sampled output is no iterate
            # only a discrete output that feeds an input would be iterated wrongly; one
            # that is recorded, or feeds nothing, is read once per step like any other
            sampled = [v for v in sampled_outputs(slave.model_description)
                       if (name, v) in feeding]
            if sampled:
                raise ScenarioError(
                    f"{sc.path or 'scenario'}: algorithm 'implicit' would iterate the inputs "
                    f"of '{name}' ({slave.path.name}), a sampled component: its output(s) "
                    f"{', '.join(sampled[:4])}{' ...' if len(sampled) > 4 else ''} feeding "
                    "other components are discrete (it samples its inputs at t_k, not an "
                    "iterate of t_k+1); use "
                    "gauss-seidel with it first, or the Python controller "
                    "([controller] replaces)")
        return cls(execution.bus, sc.order, **check_options(sc.implicit, sc.path or "scenario"))

    def options(self) -> dict:
        """The options in force, defaults included (run.json records them)."""
        return {"implicit_tolerance": self.tolerance,
                "implicit_max_iterations": self.max_iterations, "implicit_inner": self.inner,
                "implicit_hold": self.hold, "implicit_nonconvergence": self.nonconvergence,
                "implicit_first_guess": self.first_guess}

    # -- what it keeps between steps ------------------------------------------------
    def stats(self) -> dict:
        """Iterations per step (mean, max) and the steps accepted without converging."""
        return {"iterations": self.iterations / self.steps if self.steps else None,
                "max_iterations": self.most_iterations,
                "nonconverged_steps": self.nonconverged}

    def save_state(self):
        return (list(self.scale), self.previous, self.steps, self.iterations,
                self.most_iterations, self.nonconverged)

    def restore_state(self, state) -> None:
        (scale, self.previous, self.steps, self.iterations, self.most_iterations,
         self.nonconverged) = state
        self.scale = list(scale)

    # -- one step -------------------------------------------------------------------
    def _sources(self):
        return [src[si] * f + o for _dst, _di, src, si, f, o in self.transfers]

    def _iterate(self, t, h, start, guess):
        """Step every FMU from `guess` (the coupled signals at t + h); their new values."""
        mean = self.hold == "mean"
        transfers, source_stage = self.transfers, self.source_stage
        t_next = t + h
        for k, stage in enumerate(self.stages):
            for p, idx in stage:
                for j in idx:
                    dst, di, src, si, f, o = transfers[j]
                    # from a stage stepped before this one in this iteration: its new output
                    end = src[si] * f + o if source_stage[j] < k else guess[j]
                    dst[di] = 0.5 * (start[j] + end) if mean else end
                if p.n_in:
                    status = p.set(p.component, p.in_vrs, p.n_in, p.in_buf)
                    if status > 1:
                        _fail(p, "fmi2SetReal", status, t)
            for p, _idx in stage:
                status = p.do_step(p.component, t, h, 1)
                if status > 1:
                    _fail(p, "fmi2DoStep", status, t)
            for p, _idx in stage:
                read_outputs(p, t_next)
        return self._sources()

    def _residual(self, old, new):
        """(max relative change, the signal it is on), updating the signal scales."""
        worst, where = 0.0, 0
        scale = self.scale
        for j, (a, b) in enumerate(zip(old, new)):
            s = scale[j]
            if abs(b) > s:
                s = scale[j] = abs(b)
            if s > 0.0:
                r = abs(b - a) / s
                if r > worst or r != r:  # NaN: never converged
                    worst, where = r, j
        return worst, where

    def step(self, t: float, h: float) -> None:
        start = self._sources()
        scale = self.scale
        for j, v in enumerate(start):
            if abs(v) > scale[j]:
                scale[j] = abs(v)
        repeat = self.max_iterations > 1
        states = [self._get_state(p, t) for p in self.ports] if repeat else None
        if not self.steps and states is not None and self.hold == "mean":
            self._refuse_mean_hold_on_feedthrough(t, h, start, states)
        previous, self.previous = self.previous, start
        guess = start if previous is None or self.first_guess == "start" else \
            [2.0 * a - b for a, b in zip(start, previous)]  # linear, through u_k-1 and u_k
        try:
            n = 0
            while True:
                if n:
                    for p, s in zip(self.ports, states):
                        self._set_state(p, s, t)
                new = self._iterate(t, h, start, guess)
                if not self.steps and not n and states is not None:
                    self._check_restore(t, h, start, guess, states)
                n += 1
                residual, j = self._residual(guess, new)
                if residual <= self.tolerance:
                    break
                if n >= self.max_iterations:
                    if self.nonconvergence == "fail":
                        raise StepFailure(
                            f"implicit coupling did not converge at t = {t:.10g} s: after {n} "
                            f"iteration{'s' if n > 1 else ''} the coupled signal "
                            f"{self.names[j]} still changes by {residual:.3g} (relative), "
                            f"tolerance {self.tolerance:g}; raise implicit_max_iterations, "
                            "take a shorter step, or set implicit_nonconvergence = "
                            "\"accept\"", self.names[j].split(".")[0])
                    self.nonconverged += 1
                    break
                guess = new
        finally:
            if states is not None:
                for p, s in zip(self.ports, states):
                    if not p.slave.fatal:  # after fmi2Fatal FMI 2.0 allows no call
                        p.slave.free_state(s)
        self.steps += 1
        self.iterations += n
        self.most_iterations = max(self.most_iterations, n)

    def _check_restore(self, t, h, start, guess, states):
        """The first step done again from the saved states with the same inputs must give
        the same outputs: an FMU that keeps part of its state outside what it saves (a
        pythonfmu FMU saves its registered variables only, not its other attributes)
        would otherwise be iterated from a state it does not return to, without a word."""
        first = [list(p.out_buf) for p in self.ports]
        for p, s in zip(self.ports, states):
            self._set_state(p, s, t)
        self._iterate(t, h, start, guess)
        for p, before in zip(self.ports, first):
            changed = [n for n, a, b in zip(p.out_names, before, p.out_buf) if a != b]
            if changed:
                raise StepFailure(
                    f"{p.name}: the first step done again from its saved state (fmi2SetFMUstate) "
                    f"gave other outputs ({', '.join(changed)}): the FMU does not restore its "
                    "whole state, which algorithm 'implicit' needs; use jacobi or gauss-seidel",
                    p.name)

    def _refuse_mean_hold_on_feedthrough(self, t, h, start, states):
        """The mean hold's fixed point g = F((u_k + g) / 2) is the loop's solution only where
        the loop passes through a state: a direct feedthrough (y = D u) at t_k+1 gives
        D (u_k + g) / 2, not D g, and a loop of feedthroughs only (an algebraic loop) would
        "converge" to a wrong point whatever the step (two gains 0.5 and 1: to 0.07 instead
        of 0). Found at the first step: each port's coupled inputs kicked by d, its outputs
        after steps of h and h / 2 from the saved state. A state's response grows with the
        step (about halves at h / 2), a feedthrough's does not (the same at h / 2): a ratio
        above 3/4 is a feedthrough. A cycle of connections whose every source output is a
        feedthrough is an algebraic loop, and the mean hold is refused naming it; a
        feedthrough in a chain, or in a loop through a state, is held as any signal.
        FMI 2.0 leaves the dependencies optional (absent: on every input), so the FMU is
        asked, not its model description; an FMU that cannot take the half step is judged
        by its ModelStructure instead (an output that lists a coupled input, or lists no
        dependencies at all, counts as a feedthrough)."""
        direct = set()  # (port name, output index) that respond at once to the inputs
        for (p, idx), state in zip(((p, idx) for stage in self.stages for p, idx in stage),
                                   states):
            if not idx:
                continue
            if not p.slave.capabilities.canHandleVariableCommunicationStepSize:
                direct.update(self._declared_feedthrough(p, idx))
                continue
            change = {}
            for dt in (h, 0.5 * h):
                outputs = []
                for kick in (0.0, 1.0):
                    self._set_state(p, state, t)
                    for j in idx:
                        dst, di = self.transfers[j][:2]
                        dst[di] = start[j] + kick * 1e-6 * max(1.0, abs(start[j]))
                    if p.set(p.component, p.in_vrs, p.n_in, p.in_buf) > 1 \
                            or p.do_step(p.component, t, dt, 1) > 1:
                        return  # said by the iteration itself, with the FMU's words
                    read_outputs(p, t + dt)
                    outputs.append(list(p.out_buf))
                change[dt] = [b - a for a, b in zip(*outputs)]
            self._set_state(p, state, t)
            direct.update((p.name, i) for i, (full, half)
                          in enumerate(zip(change[h], change[0.5 * h]))
                          if full != 0.0 and abs(half) > 0.75 * abs(full))
        loop = self._algebraic_loop(direct)
        if loop:
            names = " -> ".join(loop)
            raise StepFailure(
                f"implicit_hold = \"mean\": the connections {names} form an algebraic loop "
                "(each of these outputs depends on its component's coupled inputs at the same "
                "instant: its response to them does not shrink with the step), and the mean "
                "hold's fixed point is not the loop's solution; set implicit_hold = \"end\"",
                loop[0].split(".")[0])

    def _declared_feedthrough(self, p, idx):
        """(port name, output index) of the outputs whose ModelStructure dependencies
        name one of the port's coupled inputs, or are absent (FMI 2.0: every input)."""
        coupled = {p.in_names[self.transfers[j][1]] for j in idx}
        deps = {u.variable.name: u.dependencies
                for u in getattr(p.slave.model_description, "outputs", None) or ()}
        for i, name in enumerate(p.out_names):
            listed = deps.get(name)  # not listed, or no dependencies attribute: every input
            if listed is None or coupled & {v.name for v in listed}:
                yield p.name, i

    def _algebraic_loop(self, direct) -> list[str]:
        """A cycle of connections through feedthrough outputs only, as the outputs'
        names in order (its first repeated at the end), or [] when there is none."""
        by_out = {id(p.out_buf): p for p in self.ports}
        by_in = {id(p.in_buf): p for p in self.ports}
        edges = {}  # port -> [(next port, "port.output")]
        for dst, _di, src, si, _f, _o in self.transfers:
            a, b = by_out.get(id(src)), by_in.get(id(dst))
            if a is not None and b is not None and (a.name, si) in direct:
                edges.setdefault(a.name, []).append((b.name, f"{a.name}.{a.out_names[si]}"))
        done, path, on_path = set(), [], {}

        def visit(name):  # depth first; a port met again on the path closes a cycle
            on_path[name] = len(path)
            for nxt, label in edges.get(name, ()):
                if nxt in on_path:
                    cycle = path[on_path[nxt]:] + [label]
                    return cycle + [cycle[0]]
                if nxt not in done:
                    path.append(label)
                    found = visit(nxt)
                    if found:
                        return found
                    path.pop()
            del on_path[name]
            done.add(name)
            return []

        for name in list(edges):
            if name not in done:
                found = visit(name)
                if found:
                    return found
        return []

    @staticmethod
    def _get_state(p, t):
        try:
            return p.slave.get_state()
        except Exception as err:  # fmpy raises on an error status
            raise StepFailure(f"{p.name}: fmi2GetFMUstate failed at t = {t:.10g} s: {err}",
                              p.name) from None

    @staticmethod
    def _set_state(p, s, t):
        try:
            p.slave.set_state(s)
        except Exception as err:
            raise StepFailure(f"{p.name}: fmi2SetFMUstate failed at t = {t:.10g} s: {err}",
                              p.name) from None


