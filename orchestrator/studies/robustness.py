"""Robustness against the communication step: margins, Monte Carlo and the front, on Dask.

For every configuration (step, algorithm, coupling, controller, controller period):

- **margins**: for each ``--vary NAME=LO:HI``, the largest value in [LO, HI] that still
  meets the criterion, the other uncertainties at the scenario's values, by bisection
  between LO and HI to ``margin_tol`` (HI - LO). The bisection assumes one crossing: the
  criterion holds from LO up to the margin and fails beyond. LO failing gives "< LO" (no
  number: the margin lies below the range), HI passing ">= HI". A value that passes
  above a failing one found on the way breaks that assumption: the margin is then
  "n/a: not monotone ..." (kind not_monotone), with the values that showed it.
- **Monte Carlo** (``samples``, ``seed``): every --vary drawn uniformly from its range
  with numpy's Generator(PCG64(seed)), the same draws at every configuration; the
  quantiles (5/50/95 %) of the tracking error and the fraction of runs meeting the
  criterion. A run that did not complete counts as an infinite error.
- **the achievable front** (``front``: a grid of design parameters, e.g.
  controller.eps_n): the best tracking error over the grid among the runs that meet the
  criterion, uncertainties at the scenario's values.

Each run is a task (studies/runner.execute) whose row goes to runs.csv keyed by a run
key holding every axis, every value set, the stop time and the inputs' digest (scenario,
system, FMUs, robocosim's version; studies/sweep.input_digest): the same command again
runs nothing new, an edited input runs again. The criterion is not in the key: a new
criterion judges the same rows.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..common.errors import ScenarioError
from ..outputs.study_table import AXES, METRICS, StudyTable
from ..outputs.verdict import Thresholds
from .robustness_options import Criterion, Vary, limited_by, meets
from .runner import Progress, execute

#: bisection rounds at most (a tolerance of 1e-4 of the range takes 14)
MAX_BISECT_ROUNDS = 40
MAX_RUNS = 100_000
QUANTILES = (0.05, 0.5, 0.95)
CONFIG_KEYS = ("step_size", "algorithm", "coupling", "controller", "controller_period")


@dataclass
class RobustnessPlan:
    scenario: Path
    step_sizes: list[float]
    varies: list[Vary]
    criteria: list[Criterion]
    algorithms: list[str] = field(default_factory=lambda: ["jacobi"])
    couplings: list[str] = field(default_factory=lambda: ["zoh"])
    controllers: list[str | None] = field(default_factory=lambda: [None])
    #: None: the controller samples at every step
    controller_periods: list[float | None] = field(default_factory=lambda: [None])
    samples: int | None = None
    seed: int | None = None
    front: dict[str, list] = field(default_factory=dict)
    margin_tol: float = 0.05
    stop_time: float | None = None
    error_metric: str = "max_task_error_mm"
    #: False: no margins (a Monte Carlo or a front alone)
    margins: bool = True
    inputs: str | None = None

    def configs(self) -> list[tuple]:
        """(step, algorithm, coupling, controller, controller period) of every run
        configuration; a period that is no whole multiple of a step is left out there."""
        from .checks import runnable

        out = []
        for h, alg, cpl, ctl, period in itertools.product(
                self.step_sizes, self.algorithms, self.couplings, self.controllers,
                self.controller_periods):
            if not runnable(alg, cpl):
                continue
            p = h if period is None else float(period)
            if period is not None and not whole_multiple(p, h):
                continue
            out.append((float(h), alg, cpl, ctl or "", p))
        return list(dict.fromkeys(out))

    def spec(self, cfg: tuple, values: dict, phase: str) -> dict:
        from .sweep import input_digest

        if self.inputs is None:
            self.inputs = input_digest(self.scenario)
        s = {"scenario": str(Path(self.scenario).resolve()), "inputs": self.inputs,
             "stop_time": self.stop_time, **dict(zip(CONFIG_KEYS, cfg)),
             "params": json.dumps(values, sort_keys=True), "repeat": 0, "phase": phase}
        s["run_key"] = run_key(s)
        return s

    def draws(self):
        """The Monte Carlo draws: samples x len(varies), uniform in each range."""
        import numpy as np

        rng = np.random.Generator(np.random.PCG64(self.seed))
        lo = np.array([v.lo for v in self.varies])
        hi = np.array([v.hi for v in self.varies])
        return rng.uniform(lo, hi, size=(self.samples, len(self.varies)))

    def front_grid(self) -> list[dict]:
        names = sorted(self.front)
        return [dict(zip(names, values))
                for values in itertools.product(*(self.front[n] for n in names))]


def whole_multiple(period: float, step: float) -> bool:
    ratio = period / step
    n = round(ratio)
    return n >= 1 and abs(ratio - n) <= 1e-9 * max(1.0, ratio)


def run_key(spec: dict) -> str:
    """Every axis, every value set, the stop time and the inputs' digest."""
    body = {k: spec[k] for k in ("scenario", "inputs", "stop_time", *CONFIG_KEYS, "params",
                                 "repeat")}
    body["study"] = "robustness"
    return hashlib.sha1(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]


def run_one(spec: dict) -> dict:
    """One run in whichever process the engine gives it; never raises."""
    import logging

    from ..outputs.metrics import compute_metrics
    from ..run.execution import run_scenario
    from . import worker_cache
    from .specs import scenario_of
    from .sweep import input_digest

    row = {k: spec.get(k) for k in AXES}
    row.update(run_key=spec["run_key"], inputs=spec["inputs"],
               worker=f"{os.uname().nodename}:{os.getpid()}")
    quiet = logging.getLogger("robocosim")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # what a run would log is in its row
    try:
        if input_digest(spec["scenario"]) != spec["inputs"]:
            raise ScenarioError("the scenario, its system or an FMU changed during the "
                                "study; run it again")
        sc = scenario_of(spec)  # the sweep's: every axis and value of the row applied
        m = compute_metrics(run_scenario(sc, fit=worker_cache.fitted(sc, spec["inputs"])))
        row.update({k: m.get(k) for k in METRICS})
        row["status"] = "ok" if m["completed"] else "failed"
        row["error"] = "" if m["completed"] else m["stop_reason"]
        if m["completed"] and spec.get("margin", True):  # the verdict's margin, as run's
            from .sweep import margin_of_run

            row.update(margin_of_run(sc))
    except Exception as err:  # a run that cannot even start is a row too
        row.update(status="error", error=f"{type(err).__name__}: {err}")
    finally:
        quiet.setLevel(level)
    return row


def _warm_cache(spec: dict) -> None:
    """The scenario and its fit into this worker's cache before the run's child forks
    (runner.supervised): every child of the worker inherits them."""
    from . import worker_cache
    from .sweep import scenario_of

    sc = scenario_of(spec)
    worker_cache.fitted(sc, spec["inputs"])


run_one.prepare = _warm_cache


def count_runs(plan: RobustnessPlan) -> int:
    """Runs the plan makes at most (the bisection's rounds at their most)."""
    n_cfg = len(plan.configs())
    rounds = 2 + max(0, math.ceil(math.log2(1.0 / plan.margin_tol)))
    margins = len(plan.varies) * rounds if plan.margins else 0
    samples = plan.samples or 0
    front = len(plan.front_grid()) if plan.front else 0
    return n_cfg * (margins + samples + front)


class LazyClient:
    """A Dask client made when the first run is due: a study whose runs are all in its
    table (the same command again) starts no cluster."""

    def __init__(self, make):
        self._make, self.client, self.cluster = make, None, None

    def get(self):
        if self.client is None:
            self.client, self.cluster = self._make()
        return self.client

    def close(self):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


class Study:
    """One robustness study: its plan, its table and the engine."""

    def __init__(self, plan: RobustnessPlan, table: StudyTable, client, progress=True,
                 log=print):
        self.plan, self.table, self.client, self.log = plan, table, client, log
        self.progress, self.ran, self.used = progress, 0, set()

    def run(self, specs: list[dict], what: str) -> None:
        self.used |= {s["run_key"] for s in specs}
        new = {s["run_key"] for s in specs} - set(self.table.rows)
        if not new:
            return
        self.log(f"{what}: {len(new)} run(s)")
        bar = Progress(len(new)) if self.progress else None
        self.table.expect(specs)
        client = self.client.get() if isinstance(self.client, LazyClient) else self.client
        try:
            self.ran += len(execute(client, run_one, specs, self.table, bar, Thresholds()))
        finally:  # stopped by a signal too: the bar's line closed before robocosim's
            if bar:
                bar.close()

    def row(self, spec: dict) -> dict:
        return self.table.rows[spec["run_key"]]

    # -- margins ----------------------------------------------------------------------
    def margins(self) -> list[dict]:
        plan = self.plan
        searches = [(cfg, v) for cfg in plan.configs() for v in plan.varies]

        def spec(cfg, v, value):  # the ends as typed; the midpoints have 6 digits
            return plan.spec(cfg, {v.name: float(value)}, "margin")

        tried = {(cfg, v): {v.lo: spec(cfg, v, v.lo), v.hi: spec(cfg, v, v.hi)}
                 for cfg, v in searches}
        self.run([s for t in tried.values() for s in t.values()], "margins: the range ends")
        for round_ in range(1, MAX_BISECT_ROUNDS + 1):
            pending = []
            for key, runs in tried.items():
                lo, hi = self._bracket(runs)
                v = key[1]
                if lo is None or hi is None or hi - lo <= plan.margin_tol * (v.hi - v.lo):
                    continue
                mid = float(f"{0.5 * (lo + hi):.6g}")
                if not lo < mid < hi:  # as narrow as 6 digits can say
                    continue
                runs[mid] = spec(*key, mid)
                pending.append(runs[mid])
            if not pending:
                break
            self.run(pending, f"margins: bisection round {round_}")
        return [self._margin_row(cfg, v, tried[(cfg, v)]) for cfg, v in searches]

    def _bracket(self, runs: dict):
        """(largest value meeting the criterion below the smallest failing one, that
        failing value); None where the range's ends leave nothing to bisect."""
        ok = {value: meets(self.row(s), self.plan.criteria) for value, s in runs.items()}
        failing = sorted(v for v, m in ok.items() if not m)
        if not failing:
            return None, None
        passing = [v for v, m in ok.items() if m and v < failing[0]]
        return (max(passing) if passing else None), failing[0]

    def _margin_row(self, cfg, v: Vary, runs: dict) -> dict:
        lo, hi = self._bracket(runs)
        rows = [self.row(s) for s in runs.values()]
        errors = [r["error"] for r in rows if r["status"] == "error"]
        out = {**dict(zip(CONFIG_KEYS, cfg)), "parameter": v.name, "lo": v.lo, "hi": v.hi}
        lo_row = self.row(runs[v.lo])
        note = ""
        if lo_row["status"] == "error":
            kind, margin = "error", "n/a: " + lo_row["error"][:120]
        elif hi is None:
            kind, margin, lo = "at_least_hi", f">= {v.hi:g}", v.hi
        elif lo is None:
            kind, margin = "below_lo", f"< {v.lo:g}"
        else:
            kind, margin = "bisected", f"{lo:.6g}"
        if hi is not None:
            above = sorted(x for x, s in runs.items()
                           if x > hi and meets(self.row(s), self.plan.criteria))
            if above:  # one crossing was assumed and is not there: no number
                note = (f"not monotone: fails at {hi:.6g} but meets the criterion at "
                        f"{above[0]:.6g}")
                kind, margin = "not_monotone", f"n/a: {note}"
        if errors and not note:
            note = f"{len(errors)} run(s) did not start: {errors[0][:120]}"
        # what limited the margin: the first condition failing at the smallest failing
        # value (the criterion's metric, or stability), and the value there
        limit = (limited_by(self.row(runs[hi]), self.plan.criteria) if hi is not None
                 else f"nothing up to {v.hi:g}: the range's end")
        out.update(margin=margin, kind=kind, largest_passing=lo, smallest_failing=hi,
                   limited_by=limit, runs=len(runs), note=note)
        return out

    # -- Monte Carlo ------------------------------------------------------------------
    def monte_carlo(self) -> tuple[list[dict], list[dict]]:
        plan = self.plan
        draws = plan.draws()
        names = [v.name for v in plan.varies]
        specs = {(cfg, i): plan.spec(cfg, {n: float(x) for n, x in zip(names, draw)},
                                     "sample")
                 for cfg in plan.configs() for i, draw in enumerate(draws)}
        self.run(list(specs.values()), f"Monte Carlo: {plan.samples} sample(s) a "
                                       "configuration")
        samples, summary = [], []
        for cfg in plan.configs():
            errors, met, unfinished = [], 0, 0
            for i, draw in enumerate(draws):
                r = self.row(specs[(cfg, i)])
                ok = meets(r, plan.criteria)
                met += ok
                unfinished += r["status"] != "ok"
                e = _number(r.get(plan.error_metric)) if r["status"] == "ok" else None
                errors.append(math.inf if e is None else e)
                samples.append({**dict(zip(CONFIG_KEYS, cfg)), "sample": i,
                                **{n: float(x) for n, x in zip(names, draw)},
                                "status": r["status"], "meets_criterion": ok,
                                **{c.metric: r.get(c.metric) for c in plan.criteria},
                                plan.error_metric: r.get(plan.error_metric),
                                "run_key": r["run_key"]})
            q = quantiles(errors)
            summary.append({**dict(zip(CONFIG_KEYS, cfg)), "runs": len(errors),
                            **{f"{plan.error_metric}_q{round(100 * p):02d}": v
                               for p, v in zip(QUANTILES, q)},
                            "fraction_meeting": met / len(errors),
                            "runs_not_completed": unfinished})
        return samples, summary

    # -- the achievable front ---------------------------------------------------------
    def front(self) -> list[dict]:
        plan = self.plan
        grid = plan.front_grid()
        specs = {(cfg, i): plan.spec(cfg, point, "front")
                 for cfg in plan.configs() for i, point in enumerate(grid)}
        self.run(list(specs.values()), f"front: {len(grid)} grid point(s) a configuration")
        out = []
        for cfg in plan.configs():
            best, best_point, met = None, None, 0
            for i, point in enumerate(grid):
                r = self.row(specs[(cfg, i)])
                if not meets(r, plan.criteria):
                    continue
                met += 1
                e = _number(r.get(plan.error_metric))
                if e is not None and (best is None or e < best):
                    best, best_point = e, point
            out.append({**dict(zip(CONFIG_KEYS, cfg)), "grid_points": len(grid),
                        "meeting": met, f"best_{plan.error_metric}": best,
                        "best_parameters": json.dumps(best_point, sort_keys=True)
                        if best_point is not None else "none meets the criterion"})
        return out


def quantiles(values) -> list[float]:
    """The 5/50/95 % quantiles as sample values (numpy's inverted_cdf: no interpolation,
    so an infinite error, a run that did not complete, stays infinite, never NaN)."""
    import numpy as np

    return [float(np.quantile(values, p, method="inverted_cdf")) for p in QUANTILES]


def _number(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def run_study(plan: RobustnessPlan, output_dir: Path, client, progress=True,
              log=print) -> dict:
    """Margins (when there are --vary ranges), Monte Carlo (with samples) and the front
    (with a grid); writes margins.csv, samples.csv and monte_carlo.csv, front.csv,
    study.json, the plots. Returns what was written and how many runs ran now."""
    from .robustness_output import write_outputs

    plan.inputs = None  # the inputs as they are now, not as an earlier study saw them
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = StudyTable(out / "runs.csv")
    t0 = time.perf_counter()
    try:
        study = Study(plan, table, client, progress, log)
        result = {"margins": study.margins() if plan.varies and plan.margins else None}
        if plan.samples:
            result["samples"], result["monte_carlo"] = study.monte_carlo()
        if plan.front:
            result["front"] = study.front()
    finally:
        table.close()
    result["ran"] = study.ran
    result["rows"] = [table.rows[k] for k in sorted(study.used)]
    result["wall_s"] = time.perf_counter() - t0
    result["files"] = write_outputs(plan, out, result)
    return result
