"""Figures of merit of a run, computed from its recorded signals.

Which ones, the run's controller declares (its ``METRICS``, controllers/metrics.py); the
engine here knows no robot. The paper's laws declare the task error |X_d - X| from the
system outputs x, y and the controller's x_d, y_d; the joint error |q_d - q| against its
q1_d, q2_d (q_hat_d of eq. 33); the current error |i - i_d| against its desired currents;
the largest voltage and current. A metric whose signals a run does not have is None.

A controller FMU (robocosim's, fmus/controller_fmu.py) samples at the start of its step
from t_k and its outputs show that sample after the step: in row k+1 of the recording
(plain Jacobi and controller-first alike). Its signals (x_d ... i2_d, its commands) are
compared like with like: row k+1's against the plant's row k, both at t_k; the last
point, whose sample the FMU never made, is left out; metrics.json says so
(``controller_signals``). With record_every > 1 the sample at t_k is not recorded: the
rows are compared as recorded, and metrics.json says that instead.

The recording is taken block by block (:class:`MetricsAccumulator`): all of
it at once when it is in memory (the usual case), or results.csv read back in
blocks when the run was too long to keep in memory.
"""

from __future__ import annotations

import math

import numpy as np
from robocosim.controllers.metrics import CURRENT_SETTLING_S  # noqa: F401  (read by others)

CSV_BLOCK_ROWS = 100_000  # rows of results.csv read at a time


def _has(r, *names):
    return r.dtype.names is not None and all(n in r.dtype.names for n in names) and len(r) > 0


def _norm(r, a, b, a_ref, b_ref):
    return np.hypot(r[a_ref] - r[a], r[b_ref] - r[b])


class _Stat:
    """max, min, mean square and last value of a signal seen in blocks (NaN ignored)."""

    def __init__(self):
        self.max = self.min = self.last = None
        self.total, self.count = 0.0, 0

    def add(self, v):
        if not len(v):
            return
        self.last = float(v[-1])
        finite = ~np.isnan(v)
        if finite.any():
            hi, lo = float(np.nanmax(v)), float(np.nanmin(v))
            self.max = hi if self.max is None else max(self.max, hi)
            self.min = lo if self.min is None else min(self.min, lo)
        # np.nanmean's arithmetic: NaN replaced by 0, np.sum, divided by the count
        self.total += np.sum(np.where(finite, v, 0.0) ** 2)
        self.count += int(np.count_nonzero(finite))

    def seen(self) -> bool:
        return self.last is not None

    def rms(self):
        if not self.seen():
            return None
        return float(math.sqrt(self.total / self.count)) if self.count else float("nan")

    def maximum(self):
        return (self.max if self.max is not None else float("nan")) if self.seen() else None


class _MetricState:
    """The statistics one Metric needs, over the whole run and its parts in time."""

    def __init__(self, spec, t_first: float, t_last: float):
        self.spec = spec
        wanted = {s for s, _ in spec.keys}
        self.whole = _Stat()
        self.first = _Stat() if "rms_first_half" in wanted else None
        self.second = _Stat() if "rms_second_half" in wanted else None
        self.late = _Stat() if "max_after_settling" in wanted else None
        self.mid = t_first + 0.5 * (t_last - t_first)
        self.settled = t_first + spec.settling_s

    def values(self, r):
        """The metric's number at every row of block `r`."""
        spec = self.spec
        if spec.kind == "largest":
            v = abs(r[spec.signals[0]])
            for name in spec.signals[1:]:
                v = np.maximum(v, abs(r[name]))
        elif len(spec.signals) == 2:  # np.hypot: the paper's errors, as they always were
            (a, b), (a_ref, b_ref) = spec.signals, spec.references
            v = _norm(r, a, b, a_ref, b_ref)
        else:
            v = np.sqrt(sum((r[ref] - r[s]) ** 2 for s, ref in zip(spec.signals,
                                                                  spec.references)))
        return v if spec.scale == 1.0 else spec.scale * v

    def add(self, r):
        v = self.values(r)
        self.whole.add(v)
        t = r["time"] if self.first or self.second or self.late else None
        if self.first is not None:
            self.first.add(v[t <= self.mid])
        if self.second is not None:
            self.second.add(v[t > self.mid])
        if self.late is not None:
            self.late.add(v[t >= self.settled])

    def metrics(self) -> dict:
        w = self.whole
        if not w.seen():
            return dict.fromkeys(self.spec.absent)
        get = {"max": w.maximum, "min": lambda: w.min, "rms": w.rms, "last": lambda: w.last,
               "rms_first_half": lambda: self.first.rms(),
               "rms_second_half": lambda: self.second.rms(),
               "max_after_settling": lambda: self.late.maximum()}
        return {key: get[stat]() for stat, key in self.spec.keys}


class MetricsAccumulator:
    """The metrics (controllers.metrics.Metric specs) of a recording given in blocks of
    rows (structured arrays); a metric whose signals the recording lacks is null."""

    def __init__(self, names, t_first: float, t_last: float, specs=None):
        from robocosim.controllers.metrics import PAPER_METRICS

        names = set(names)
        self.specs = PAPER_METRICS if specs is None else tuple(specs)
        self.states = [_MetricState(s, t_first, t_last) if s.names <= names else None
                       for s in self.specs]

    def add(self, r) -> None:
        if not len(r):
            return
        for state in self.states:
            if state is not None:
                state.add(r)

    def metrics(self) -> dict:
        m = {}
        for spec, state in zip(self.specs, self.states):
            m.update(state.metrics() if state is not None else dict.fromkeys(spec.absent))
        return m


def metric_specs(scenario):
    """The Metric specs of a run: its Python controller's METRICS, else those of the law
    its controller FMU is checked as ([controller_fmu] checks), else the paper's."""
    from robocosim.controllers import controller_class
    from robocosim.controllers.metrics import PAPER_METRICS

    name = getattr(scenario, "controller", None) or (
        getattr(scenario, "controller_fmu", None) or {}).get("checks")
    if not name:
        return PAPER_METRICS
    try:
        return controller_class(name, getattr(scenario, "base_dir", None)).METRICS
    except ValueError:  # a law that cannot be loaded now: the run said why, if it ran
        return PAPER_METRICS


def _csv_blocks(path):
    """results.csv as structured arrays of up to CSV_BLOCK_ROWS rows."""
    from itertools import islice

    with open(path) as f:
        names = [n.strip().strip('"') for n in f.readline().strip().split(",")]
        dtype = [(n, float) for n in names]
        while True:
            lines = list(islice(f, CSV_BLOCK_ROWS))
            if not lines:
                return
            block = np.loadtxt(lines, delimiter=",", ndmin=2)
            yield np.rec.fromarrays(block.T, dtype=dtype)


def _csv_time_range(path):
    """(first, last) time of results.csv without reading it whole; None without rows."""
    with open(path, "rb") as f:
        f.readline()
        first = f.readline()
        if not first.strip():
            return None
        end = f.seek(0, 2)
        f.seek(max(0, end - 65536))
        last = f.read().splitlines()[-1]
        return float(first.split(b",")[0]), float(last.split(b",")[0])


def compute_metrics(result) -> dict:
    # a diverged run's huge values overflow the squares: inf is the honest answer (written
    # as null), numpy's RuntimeWarning on stderr is not
    with np.errstate(over="ignore", invalid="ignore"):
        return _compute_metrics(result)


def controller_fmu_columns(result) -> tuple[str, list[str]] | None:
    """(instance, the recorded system outputs it feeds) of the component the scenario
    declares a sampled controller ([controller_fmu] instance), or None."""
    from ..system.ssd import read_system

    sc = result.scenario
    name = (getattr(sc, "controller_fmu", None) or {}).get("instance")
    if name is None or name not in (getattr(result, "components", None) or {}):
        return None
    try:
        system = read_system(sc.system)
    except Exception:  # an unpacked .ssp's folder is gone: not known
        return None
    fed = [c.end.connector for c in system.connections
           if c.start.element == name and c.end.element is None]
    return name, fed


def _aligned(blocks, lagged: list[str]):
    """The blocks with each of the `lagged` columns taken from the next row: row k holds
    the plant at t_k and the FMU's sample at t_k; the last row (no next) is left out."""
    carry = None
    for block in blocks:
        if not len(block):
            continue
        joined = block if carry is None else np.concatenate([carry, block])
        out = np.array(joined[:-1], copy=True)
        for name in lagged:
            out[name] = joined[name][1:]
        carry = joined[-1:]
        yield out


def _compute_metrics(result) -> dict:
    r = result.results
    fmu = controller_fmu_columns(result)
    every = int(getattr(result.scenario, "record_every", 1) or 1)
    if r is not None:
        names = r.dtype.names or ()
        t = r["time"] if _has(r, "time") else None
        span = (float(t[0]), float(t[-1])) if t is not None else (0.0, 0.0)
        blocks = lambda: [r]  # noqa: E731
    else:  # streamed to results.csv only: read it back in blocks
        path = result.results_file
        span = _csv_time_range(path)
        with open(path) as f:
            names = [n.strip().strip('"') for n in f.readline().strip().split(",")]
        blocks = (lambda: _csv_blocks(path)) if span is not None else (lambda: [])
        span = span or (0.0, 0.0)
    acc = MetricsAccumulator(names, *span, metric_specs(result.scenario))
    note = None
    if fmu is not None:
        instance, fed = fmu
        lagged = [c for c in fed if c in names]
        if every == 1 and lagged:
            note = (f"controller FMU '{instance}': its sample at t_k (recorded in row k+1: "
                    f"{', '.join(lagged)}) against the plant at t_k; the last point, whose "
                    "sample the FMU never made, left out")
        elif lagged:
            note = (f"controller FMU '{instance}': as recorded, its sample at t_(k-1) against "
                    f"the plant at t_k (record_every = {every}: its sample at t_k is not "
                    "recorded)")
            lagged = []
    else:
        lagged = []
    for block in (_aligned(blocks(), lagged) if lagged else blocks()):
        acc.add(block)
    m = acc.metrics()
    if note is not None:
        m["controller_signals"] = note
    m.update(completed=bool(result.completed), stop_reason=result.stop_reason,
             stop_time_reached_s=float(result.stop_time_reached), steps=int(result.steps),
             wall_time_s=float(result.wall_time),
             rejected_steps=int(getattr(result, "rejected_steps", 0)),
             # the extrema and rms are over the recorded points: with record_every > 1 a
             # peak between two of them is missed, and this says so
             metrics_from_every_nth_step=int(getattr(result.scenario, "record_every", 1)))
    m.update(getattr(result, "algorithm_stats", None) or {})  # stats() of the algorithm
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in m.items()}
