"""The stability margin of a run: how fast a small perturbation grows.

The run is driven a step at a time (:class:`CosimLoop`, the order of Execution._run). From
``at`` after the start (after the start-up transient) to the run's end, windows of
``window`` seconds tile the run. At each window's start the run is saved whole (every FMU's
state by FMI get/set FMU state, the signal bus, a deep copy of the controller, the
algorithm's own state), the controller's next sample reads every measurement moved by
``perturbation`` x max(|y|, 1) (alternating signs: a kick through the commands, into every
part of the loop), and the window is run; then the saved run is restored and the same window
run unperturbed (the run goes on from there). The difference of the two, d(t), measured on
what the controller measures, grows or decays as the loop's least damped mode, exp(g t);
g [1/s] is fitted log-linearly over the later half of the window (:func:`growth_rate`).
The window's margin is -g (> 0 stable, < 0 unstable, 0 on the edge) and the run's margin
is the least over its windows: Simulation 2's loop is time-varying (the robust terms'
boundary layers, the arm's configuration along the path), and its least stable stretch
(about 0.46 s and 1.5 s into the 2 s path) sets its stability; ``margin_at`` says where.

Why this and not the spectral radius of the one-step map by finite differences: an FMU's
state is opaque (FMI gives a blob, not a vector), so the map cannot be linearised along
each state direction of a black-box FMU; a kick through the signals the master moves can
be given to any FMU. The same kick, windows and fit are applied to the monolithic
reference's ODE (:func:`reference_margin`), so at a short step the two margins agree (the
co-simulation tends to the monolithic loop) and the difference at a longer step is what
the co-simulation adds. Any algorithm is branched the same way: through its public
``step``, its state saved by ``save_state()`` / ``restore_state(s)`` when it has them,
else its plain-data attributes (numbers, lists, dicts) deep-copied.

Limits, said: a window is short (10 ms by default), so far from the edge the fitted rate
mixes the slow modes (it is a lower bound on the decay there, not one eigenvalue); near
the edge the critical mode dominates and the zero crossing is sharp. The margin is a
property of the run's horizon: a stop time that leaves out a stretch leaves out its margin.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ..common.errors import ScenarioError, SimulationError

#: a difference beyond this (relative) has left the linear range: the fit stops there
CEILING = 1e-2
#: below this the difference is at the arithmetic's floor (co-simulation: the FMUs' doubles;
#: reference: the adaptive integrator's tolerance); the fit stops there too
FLOOR_COSIM, FLOOR_REFERENCE = 1e-13, 1e-9
BLOCKS = 10  # the window's blocks; the fit takes the maxima of the later half's
#: commands that swing from one sample to the next by more than this fraction of their size
#: (second difference) are a loop oscillating, not one near the trajectory it should follow
SWING = 0.2


def check_not_oscillating(commands, t_b: float) -> None:
    """Refuse to measure around an oscillation: a loop already unstable has left its
    trajectory for a limit cycle (bounded by the robust terms' saturation), around which a
    kick decays again: its margin would read "stable". Such a loop is counted unstable."""
    u = np.asarray(commands, float)
    if len(u) < 3:
        return
    swing = np.max(np.abs(u[2:] - 2 * u[1:-1] + u[:-2]))
    size = np.max(np.abs(u))
    if size > 0 and swing > SWING * size:
        raise MarginUnavailable(
            f"the commands swing from sample to sample by {swing / size:.0%} of their size "
            f"in the window at t = {t_b:.6g} s: the loop oscillates (already unstable), it is "
            "not near the trajectory whose margin this would be")


@dataclass(frozen=True)
class MarginSettings:
    at: float = 0.05  # s after the start: the first window (after the start-up)
    window: float = 0.01  # s
    perturbation: float = 1e-8  # relative (the loop amplifies a kick ~1e4-fold at first)

    def check(self, stop_time: float, start_time: float, longest_step: float) -> None:
        for option, value in (("--margin-at", self.at), ("--margin-window", self.window),
                              ("--margin-perturbation", self.perturbation)):
            if not (math.isfinite(value) and value > 0):
                raise ScenarioError(f"{option} {value}: must be a finite number > 0")
        if self.perturbation > 1e-3:
            raise ScenarioError(f"--margin-perturbation {self.perturbation}: at most 1e-3 (a "
                                "larger kick leaves the linear range the margin measures)")
        end = start_time + self.at + self.window
        if end > stop_time * (1 + 1e-12):
            raise ScenarioError(
                f"--margin-at {self.at:g} + --margin-window {self.window:g} s end at "
                f"{end:g} s, after the run's stop time {stop_time:g} s: the margin is "
                "measured inside the run; an earlier --margin-at, a shorter --margin-window "
                "or a later --stop-time")
        if self.window < 2 * BLOCKS * longest_step * (1 - 1e-9):
            raise ScenarioError(
                f"--margin-window {self.window:g} s: fewer than {2 * BLOCKS} steps of "
                f"{longest_step:g} s (the longest step or controller period); the fit needs "
                f"at least {2 * BLOCKS}: a window of at least {2 * BLOCKS * longest_step:g} s")

    def as_dict(self) -> dict:
        return {"at": self.at, "window": self.window, "perturbation": self.perturbation}


class MarginUnavailable(Exception):
    """The margin cannot be measured (the run stopped before the window, ...)."""


@dataclass
class Margin:
    margin: float  # -growth rate [1/s]
    growth_rate: float  # [1/s]
    fitted_from: float  # s after the branch
    fitted_to: float
    growth: float  # d(end of fit) / d(start of window)
    at: float = float("nan")  # the window's start [s]: where the loop is least stable


def growth_rate(times: np.ndarray, d: np.ndarray, floor: float) -> Margin:
    """The exponential growth rate of the difference ``d`` (relative, one value per time
    after the branch): a least-squares line through log d of the block maxima of the
    window's later half (maxima: an oscillating difference has zeros, its envelope not).
    The fit stops where d leaves the linear range (CEILING) or reaches the floor."""
    d = np.asarray(d, float)
    ok = np.isfinite(d) & (d < CEILING)
    end = int(np.argmin(ok)) if not ok.all() else len(d)  # the first point out of range
    low = np.nonzero(d[:end] < floor)[0]
    if len(low):
        end = min(end, int(low[0]))
    if end < 2:
        raise MarginUnavailable("the difference left the linear range (or reached the "
                                "floor) in the first step: a smaller --margin-perturbation")
    if end < BLOCKS:  # left the range within a few steps: grows fast; every point fitted
        t, y = times[:end], np.log(d[:end])
        g = float(np.polyfit(t, y, 1)[0])
        return Margin(-g, g, float(t[0]), float(t[-1]), float(d[end - 1] / d[0]))
    edges = np.linspace(0, end, BLOCKS + 1).astype(int)
    tb, yb = [], []
    for a, b in zip(edges[BLOCKS // 2:-1], edges[BLOCKS // 2 + 1:]):
        if b > a:
            j = a + int(np.argmax(d[a:b]))
            tb.append(times[j])
            yb.append(math.log(d[j]))
    g = float(np.polyfit(tb, yb, 1)[0])
    return Margin(-g, g, float(tb[0]), float(tb[-1]), float(d[end - 1] / d[0]))


# -- the co-simulation, step by step -----------------------------------------------

def _plain(value) -> bool:
    """Data a deep copy saves faithfully (not ports, buffers or functions)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return True
    if isinstance(value, (list, tuple)):
        return all(_plain(v) for v in value)
    if isinstance(value, dict):
        return all(_plain(k) and _plain(v) for k, v in value.items())
    return False


class MarginInterrupted(Exception):
    """A stop request (Ctrl-C, SIGTERM) came while the margin was measured: no margin,
    rather than one from the windows done so far."""


class CosimLoop:
    """One co-simulation run driven a step at a time, in the order of Execution._run
    (controller sample at its points, then the algorithm's step), with the Python
    stepper; saved and restored whole for branching. `stop`: a StopRequests whose signal
    ends the loop at its next step (MarginInterrupted)."""

    def __init__(self, scenario, stop=None):
        from ..common import call_marker
        from ..run.execution import Execution

        self.stop = stop
        call_marker.phase("stability margin (the run again, window by window)")

        self.ex = ex = Execution(scenario, (), logging_on=False, stepper="python")
        n_steps = ex._count_steps()
        try:
            ex._set_up(n_steps)
        except BaseException:
            ex._free()
            raise
        self.h, self.t0 = scenario.step_size, scenario.start_time
        self.decimation = scenario.controller_decimation() if ex.controller else 0
        self.k = 0
        self.ports = [p for p in ex.bus.ports.values()]
        self.kick = None  # a perturbation of the next controller sample's measurements
        self.command_log = []  # the commands of every sample (the scan reads and clears it)
        if ex.controller is None:
            self.close()
            raise MarginUnavailable("the scenario has no controller: the margin perturbs "
                                    "what the controller measures")

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.h

    def step(self) -> None:
        if self.stop is not None and self.stop.signum is not None:
            raise MarginInterrupted(f"interrupted by {self.stop.describe()}")
        ex, t = self.ex, self.t
        c = ex.controller
        if c is not None and self.k % self.decimation == 0:
            y = ex.read_measurements()
            if self.kick is not None:  # the margin's perturbation: this sample reads y + dy
                y, self.kick = tuple(v + dv for v, dv in zip(y, self.kick)), None
            try:
                u, sig = c.step(t, y)
            except (Exception, SystemExit) as err:
                raise SimulationError(f"controller '{c.name}' raised {type(err).__name__}: "
                                      f"{err} at t = {t:.10g} s") from err
            if not all(map(math.isfinite, u)):
                raise SimulationError(f"controller '{c.name}' returned non-finite commands "
                                      f"at t = {t:.10g} s")
            ex.commands[:] = u
            ex.signals[:] = sig
            ex.write_commands(u)
            self.command_log.append(tuple(u))
        ex.algorithm.step(t, self.h)
        self.k += 1

    def outputs(self) -> np.ndarray:
        """What the controller measures (its inputs, from the bus), one vector."""
        return np.array(self.ex.read_measurements(), dtype=float)

    def save(self) -> dict:
        ex, alg = self.ex, self.ex.algorithm
        if hasattr(alg, "save_state"):
            alg_state = alg.save_state()
        else:
            alg_state = {k: copy.deepcopy(v) for k, v in vars(alg).items() if _plain(v)}
        return {"k": self.k, "fmus": [p.slave.get_state() for p in self.ports],
                "out": [np.array(p.out_np) for p in self.ports],
                "in": [np.array(p.in_np) for p in self.ports],
                "controller": copy.deepcopy(ex.controller),
                "commands": np.array(getattr(ex, "commands", [])),
                "signals": np.array(getattr(ex, "signals", [])), "algorithm": alg_state}

    def restore(self, s: dict) -> None:
        ex, alg = self.ex, self.ex.algorithm
        self.k, self.kick = s["k"], None
        for p, state, out, inp in zip(self.ports, s["fmus"], s["out"], s["in"]):
            p.slave.set_state(state)
            if p.n_out:
                p.out_np[:] = out
            if p.n_in:
                p.in_np[:] = inp
        if ex.controller is not None:
            ex.controller = copy.deepcopy(s["controller"])
            ex.commands[:] = s["commands"]
            ex.signals[:] = s["signals"]
        if hasattr(alg, "restore_state"):
            alg.restore_state(s["algorithm"])
        else:
            for k, v in s["algorithm"].items():
                setattr(alg, k, copy.deepcopy(v))

    def release(self, s: dict) -> None:
        for p, state in zip(self.ports, s["fmus"]):
            p.slave.free_state(state)

    def perturb(self, relative: float, scale: np.ndarray) -> None:
        """The next controller sample reads every measurement y_j + (-1)^j relative
        scale_j (a kick through the commands, the same kick as the reference's)."""
        self.kick = [(relative if j % 2 == 0 else -relative) * s for j, s in enumerate(scale)]

    def close(self) -> None:
        self.ex._terminate()
        self.ex._free()


def _window(loop, n: int) -> np.ndarray:
    """The outputs after each of n steps; a run that fails in the window ends the array
    (NaN rows from there)."""
    rows = np.full((n, len(loop.outputs())), np.nan)
    for j in range(n):
        try:
            loop.step()
        except SimulationError:
            break
        rows[j] = loop.outputs()
    return rows


def _difference(nominal: np.ndarray, perturbed: np.ndarray, scale: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", over="ignore"):
        return np.max(np.abs(perturbed - nominal) / scale, axis=1)


def scan_margin(loop, settings: MarginSettings, stop_time: float, floor: float) -> Margin:
    """The least margin over windows tiling [start + at, stop_time]: at each window's
    start the run is saved, kicked and run over the window, then restored and run on
    unperturbed over the same window (which is where the next window starts)."""
    h = loop.h
    per = loop.decimation or 1
    n = int(round(settings.window / h))
    first = -(-int(round(settings.at / h)) // per) * per  # a controller sample
    last = int(math.floor((stop_time - loop.t0) / h + 1e-9))
    times = h * np.arange(1, n + 1)
    worst = None
    while loop.k < first:
        try:
            loop.step()
        except SimulationError as err:
            raise MarginUnavailable(f"the run stopped at t = {loop.t:.6g} s, before the "
                                    f"margin's first window: {err}") from None
    while loop.k + n <= last:
        t_b = loop.t
        scale = np.maximum(np.abs(loop.outputs()), 1.0)
        saved = loop.save()
        alg = getattr(getattr(loop, "ex", None), "algorithm", None)  # none: the reference's
        if hasattr(alg, "record_steps"):  # an adaptive step (ecco): the kicked branch takes
            try:  # the unkicked branch's micro steps, so the two differ by the kick alone
                loop.command_log.clear()
                alg.record_steps()
                nominal = _window(loop, n)
                steps = alg.stop_steps()
                nominal_log = list(loop.command_log)
                after = loop.save()
                loop.restore(saved)
                alg.replay_steps(steps)
                loop.perturb(settings.perturbation, scale)
                perturbed = _window(loop, n)
                alg.stop_steps()
                loop.restore(after)
                loop.release(after)
                loop.command_log[:] = nominal_log
            finally:
                alg.stop_steps()
                loop.release(saved)
        else:
            try:
                loop.perturb(settings.perturbation, scale)
                perturbed = _window(loop, n)
                loop.restore(saved)
            finally:
                loop.release(saved)
            loop.command_log.clear()
            nominal = _window(loop, n)
        check_not_oscillating(loop.command_log, t_b)
        try:
            m = growth_rate(times, _difference(nominal, perturbed, scale), floor)
        except MarginUnavailable as err:
            raise MarginUnavailable(f"at t = {t_b:.6g} s: {err}") from None
        m.at = t_b
        if worst is None or m.margin < worst.margin:
            worst = m
        if np.isnan(nominal[-1]).any():  # the run itself stopped in the window
            break
        n_next = (-(-(loop.k) // per) * per) - loop.k  # next window at a controller sample
        for _ in range(n_next):
            loop.step()
    if worst is None:
        raise MarginUnavailable("no whole window between the margin's start and the run's "
                                "end")
    return worst


def cosim_margin(scenario, settings: MarginSettings, stop=None) -> Margin:
    """The stability margin of one co-simulation run (see the module's docstring)."""
    loop = CosimLoop(scenario, stop)
    try:
        return scan_margin(loop, settings, scenario.stop_time, FLOOR_COSIM)
    finally:
        loop.close()


def reference_margin(scenario, settings: MarginSettings) -> Margin:
    """The same margin on the monolithic reference (studies/reference.py): the closed loop
    as one ODE, its controller sampled at the scenario's controller period."""
    from .reference import ReferenceLoop

    loop = ReferenceLoop(scenario)
    if loop.controller is None:
        raise MarginUnavailable("the scenario has no controller: the margin perturbs what "
                                "the controller measures")
    return scan_margin(loop, settings, scenario.stop_time, FLOOR_REFERENCE)


# -- the root of the margin ----------------------------------------------------------

def next_point(bracket: dict) -> float | None:
    """The next step to try in a bracket {lo, m_lo (> 0), hi, m_hi (<= 0, or None: no
    margin, the run failed first), kept}: in log h, the secant's zero (Illinois: the end
    kept twice has its margin halved, so both ends close in), or the geometric midpoint
    while the unstable end has no margin."""
    lo, hi = math.log(bracket["lo"]), math.log(bracket["hi"])
    m_lo, m_hi = bracket["m_lo"], bracket["m_hi"]
    if m_hi is None:
        x = 0.5 * (lo + hi)
    else:
        w_lo = m_lo * (0.5 if bracket.get("kept") == "lo" else 1.0)
        w_hi = m_hi * (0.5 if bracket.get("kept") == "hi" else 1.0)
        x = lo + (hi - lo) * w_lo / (w_lo - w_hi)
        x = min(max(x, lo + 0.02 * (hi - lo)), hi - 0.02 * (hi - lo))  # strictly inside
    return float(f"{math.exp(x):.6g}")


def narrow(bracket: dict, h: float, m: float | None) -> None:
    """The bracket after the margin m at step h (None: unstable, not measurable)."""
    if m is not None and m > 0:
        bracket.update(lo=h, m_lo=m, kept="hi")
    else:
        bracket.update(hi=h, m_hi=m, kept="lo")


def root_of(bracket: dict) -> float:
    """The margin's zero in the bracket (secant in log h; the geometric mean without a
    margin at the unstable end)."""
    lo, hi = math.log(bracket["lo"]), math.log(bracket["hi"])
    if bracket["m_hi"] is None:
        return math.sqrt(bracket["lo"] * bracket["hi"])
    m_lo, m_hi = bracket["m_lo"], bracket["m_hi"]
    return math.exp(lo + (hi - lo) * m_lo / (m_lo - m_hi))
