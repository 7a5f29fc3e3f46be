"""Figures of merit of a run, computed from its recorded signals.

Task error |X_d - X| uses the system outputs x, y and the controller's x_d,
y_d; joint error |q_d - q| the controller's joint reference q1_d, q2_d
(q_hat_d of eq. 33); current error |i - i_d| its desired currents. A metric
whose signals a run does not have is None.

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

CURRENT_SETTLING_S = 0.05  # "after the first 50 ms" (issue 4)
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


class MetricsAccumulator:
    """The metrics of a recording given in blocks of rows (structured arrays)."""

    def __init__(self, names, t_first: float, t_last: float):
        names = set(names)
        self.task = {"x", "y", "x_d", "y_d"} <= names
        self.joint = {"q1", "q2", "q1_d", "q2_d"} <= names
        self.voltage = {"u1", "u2"} <= names
        self.current = {"i1", "i2"} <= names
        self.current_error = {"i1", "i2", "i1_d", "i2_d"} <= names
        self.mid = t_first + 0.5 * (t_last - t_first)
        self.settled = t_first + CURRENT_SETTLING_S
        keys = ("task", "task_first", "task_second", "joint", "voltage", "current",
                "current_error", "current_error_late")
        self.stats = {k: _Stat() for k in keys}

    def add(self, r) -> None:
        if not len(r):
            return
        s = self.stats
        if self.task:
            e = 1e3 * _norm(r, "x", "y", "x_d", "y_d")
            t = r["time"]
            s["task"].add(e)
            s["task_first"].add(e[t <= self.mid])
            s["task_second"].add(e[t > self.mid])
        if self.joint:
            s["joint"].add(1e3 * _norm(r, "q1", "q2", "q1_d", "q2_d"))
        if self.voltage:
            s["voltage"].add(np.maximum(abs(r["u1"]), abs(r["u2"])))
        if self.current:
            s["current"].add(np.maximum(abs(r["i1"]), abs(r["i2"])))
        if self.current_error:
            e = _norm(r, "i1", "i2", "i1_d", "i2_d")
            s["current_error"].add(e)
            s["current_error_late"].add(e[r["time"] >= self.settled])

    def metrics(self) -> dict:
        s, m = self.stats, {}
        if s["task"].seen():
            m.update(max_task_error_mm=s["task"].maximum(), min_task_error_mm=s["task"].min,
                     rms_task_error_mm=s["task"].rms(), final_task_error_mm=s["task"].last,
                     rms_task_error_first_half_mm=s["task_first"].rms(),
                     rms_task_error_second_half_mm=s["task_second"].rms())
        else:
            m.update(max_task_error_mm=None, rms_task_error_mm=None, final_task_error_mm=None)
        m["max_joint_error_mrad"] = s["joint"].maximum()
        m["max_voltage_V"] = s["voltage"].maximum()
        m["max_current_A"] = s["current"].maximum()
        m["max_current_error_A"] = s["current_error"].maximum()
        m["max_current_error_after_50ms_A"] = s["current_error_late"].maximum()
        return m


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
    acc = MetricsAccumulator(names, *span)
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
