"""The communication-step study at scale: a grid of runs on Dask.

Each run is a task that loads the scenario and its FMUs in the worker (FMU
instances do not pickle: the task carries the scenario's path and settings).
Rows go to ``runs.csv`` as results arrive, keyed by a stable run key, so a
rerun of the same command skips what is done and a failing run is a row with
its error. The key holds every axis, the stop time and a digest of the
scenario file, the system, every FMU a run uses (after ``[replace]``) and
robocosim's version: after an edit, the same command runs again, and the rows
of the earlier inputs stay in ``runs.csv`` but no longer count. After the
grid, the maximum stable communication step of every configuration is found
by bisection between its largest stable and smallest unstable step, to a
relative tolerance.

A run is *stable* when it completed, every metric is finite, its maximum
task error is at most ``max_task_error_mm`` (200 mm), its largest voltage at
most ``max_voltage_V`` (200 V) and, where it has motor currents, its current
error after the first 50 ms at most ``max_current_error_A`` (1 A). The paper's
runs at 0.1 ms stay far inside (5.8 mm, 71 V, 0.03 A for Simulation 2); a
current loop that starts to oscillate at a longer step breaks the voltage and
current bounds well before the task error grows.

Every run also gets its *stability margin* (studies/margin.py: minus the growth rate of a
small perturbation, > 0 stable), and the maximum stable step of a configuration is the
margin's root (secant rounds in log h, :func:`margin_roots`); the threshold bisection above
is kept beside it as a second opinion (``threshold_max_stable_step``). A configuration is
(algorithm, coupling, controller, controller period, parameters); the controller period is
an axis beside the step (``controller_periods``; without it the controller samples at every
step), and ``reference`` adds, per controller period, the monolithic loop
(studies/reference.py) as the configuration ``monolithic/controller-period``: its limit is
the controller's own, the largest period at which the sampled loop is stable.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..common.errors import ScenarioError
from ..common.typed_text import decimal_value, is_decimal
from ..outputs.run_table import AXES, COLUMNS, MARGIN, METRICS, RunTable
from ..outputs.verdict import NOT_APPLICABLE, Thresholds
from .checks import check_bisect_tol, check_plan, period_fits, runnable
from .margin import MarginSettings
from .runner import Progress, execute, make_client
from .specs import MONOLITHIC, config_label, config_of, scenario_of

#: bisection rounds at most (from a bracket of 10x to 1e-5 takes 22)
MAX_BISECT_ROUNDS = 40
#: rounds of the margin's root at most (secant rounds: a few suffice)
MAX_ROOT_ROUNDS = 20


#: the thresholds of a stable run; the verdict itself (thresholds, then the margin) is
#: orchestrator/outputs/verdict.py's, the one every run, study, report and picture reads
Stability = Thresholds
DEFAULT_STABILITY = Thresholds()


def input_digest(scenario_path) -> str:
    """One digest of what a run reads: the scenario file, the system, every FMU it uses
    (after the scenario's [replace]; by content, not by path) and robocosim's version."""
    from ..common.provenance import digest_of, digests, file_digest
    from ..system.scenario import load_scenario
    from ..system.ssd import read_system

    sc = load_scenario(scenario_path)
    system = read_system(sc.system)  # an .ssp's FMUs live while `system` does
    d = digests(sc.path, sc.system, {**system.components, **sc.replace})
    d["fmus"] = {inst: f["sha256"] for inst, f in d["fmus"].items()}
    d["ssp_files"] = _ssp_files(Path(sc.system))
    # every file the SSD's bindings read, wherever it lies (../shared.ssv too)
    d["read_files"] = {name: file_digest(p) for name, p in system.files.items()}
    d["code"] = code_digest()  # an edited controller or model is a new run too
    sources = controller_source_digest(sc.controller, sc.base_dir)
    if sources:  # a law of one's own (a built-in's code is in code_digest)
        d["controller_sources"] = sources
    return digest_of(d)


def controller_source_digest(name, base_dir) -> dict:
    """{file: sha256} of a user law's sources (controllers.registry.source_files): an
    edited law file is a new run, as an edited built-in law is (code_digest)."""
    from robocosim.controllers.registry import source_files

    from ..common.provenance import file_digest

    return {str(f): file_digest(f) for f in source_files(name, base_dir)}


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """robocosim's own source (controllers, models, the master, the FMU sources) as this
    process first read it: a worker that imported older code than the files now hold
    disagrees with the sweep's digest, and its runs are refused, not labelled new."""
    import hashlib
    import importlib

    h = hashlib.sha256()
    for name in ("robocosim.controllers", "robocosim.models", "robocosim.orchestrator",
                 "robocosim.fmus"):
        root = Path(importlib.import_module(name).__file__).parent
        for f in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".c", ".h")
                        and "build" not in p.relative_to(root).parts[:1]
                        and "_build" not in p.parts):
            h.update(f"{name}/{f.relative_to(root)}".encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def _ssp_files(system: Path) -> dict:
    """Digests of the SSP files beside an unpacked SSD (parameter values .ssv, mappings
    .ssm, ...), which its bindings may read; an .ssp archive's digest already holds them."""
    from ..common.provenance import file_digest

    folder = system if system.is_dir() else system.parent
    if system.suffix.lower() == ".ssp" or not folder.is_dir():
        return {}
    return {str(p.relative_to(folder)): file_digest(p)
            for p in sorted(folder.rglob("*")) if p.suffix.lower() in (".ssv", ".ssm", ".ssb")}


def run_key(spec: dict) -> str:
    """Every axis, the stop time and the inputs' digest: an edited scenario, system or FMU
    is a new run, never an old row."""
    body = {k: spec[k] for k in ("scenario", "inputs", "stop_time", "step_size", "algorithm",
                                 "coupling", "controller", "params", "repeat",
                                 "controller_period", "margin")}
    body["margin_only"] = spec["phase"] == "root"
    sources = controller_source_digest(spec["controller"], Path(spec["scenario"]).parent)
    if sources:  # a law of one's own on the --controllers axis: its files' content too
        body["controller_sources"] = sources
    return hashlib.sha1(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]


def _reference_metrics(sc, compute_metrics) -> dict:
    """The monolithic reference of `sc` (the plant a co-simulation of it runs) as a run's
    metrics."""
    from types import SimpleNamespace

    from .reference import cosim_plant, run_reference

    t0 = time.perf_counter()
    plant = cosim_plant(sc)
    results = run_reference(plant)
    n = int(math.floor((sc.stop_time - sc.start_time) / sc.controller_period + 1e-9))
    done = len(results) == n + 1
    t_end = float(results["time"][-1]) if len(results) else sc.start_time
    result = SimpleNamespace(
        results=results, completed=done, scenario=sc, steps=len(results) - 1,
        stop_reason="completed" if done else f"the closed loop diverged at t = {t_end:.10g} s",
        stop_time_reached=t_end, wall_time=time.perf_counter() - t0, rejected_steps=0)
    return compute_metrics(result)


def run_one(spec: dict) -> dict:
    """One run, in whichever process the engine gives it; never raises. A grid or bisection
    run is the run (its metrics) and its stability margin; a root run (phase "root") is the
    margin alone."""
    import logging

    from ..outputs.metrics import compute_metrics
    from ..run.execution import run_scenario
    from . import worker_cache

    row = {k: spec.get(k) for k in AXES}
    row.update(run_key=spec["run_key"], inputs=spec["inputs"],
               worker=f"{os.uname().nodename}:{os.getpid()}")
    quiet = logging.getLogger("robocosim")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # what a run would log is in its row
    monolithic = (spec["algorithm"], spec["coupling"]) == MONOLITHIC
    try:
        if input_digest(spec["scenario"]) != spec["inputs"]:  # the row must say what ran
            raise ScenarioError("the scenario, its system or an FMU changed during the sweep; "
                                "run the sweep again")
        sc = scenario_of(spec)
        if spec["phase"] != "root":
            m = (_reference_metrics(sc, compute_metrics) if monolithic
                 else compute_metrics(run_scenario(
                     sc, fit=worker_cache.fitted(sc, spec["inputs"]))))
            row.update({k: m.get(k) for k in METRICS})
            row["status"] = "ok" if m["completed"] else "failed"
            row["error"] = "" if m["completed"] else m["stop_reason"]
        else:
            row.update(status="ok", error="")
        row.update(_margin_of(sc, spec.get("margin"), monolithic))
    except Exception as err:  # a run that cannot even start is a row too
        row.update(status="error", error=f"{type(err).__name__}: {err}")
    finally:
        quiet.setLevel(level)
    return row


def _warm_cache(spec: dict) -> None:
    """The scenario and its fit into this worker's cache before the run's child forks
    (runner.supervised): every child of the worker inherits them."""
    from . import worker_cache

    sc = scenario_of(spec)
    worker_cache.fitted(sc, spec["inputs"])


run_one.prepare = _warm_cache


def _margin_of(sc, settings: dict | None, monolithic: bool, stop=None) -> dict:
    """The MARGIN columns of a run: the margin and where, or why there is none."""
    from ..common.errors import FmuError, SimulationError
    from .margin import MarginUnavailable, cosim_margin, reference_margin

    if settings is None:
        return {"stability_margin": None, "margin_at": None,
                "margin_error": "no margin asked for (or the runs are too short for it)"}
    ms = MarginSettings(**settings)
    try:
        if monolithic:
            from .reference import cosim_plant

            m = reference_margin(cosim_plant(sc), ms)
        else:
            m = cosim_margin(sc, ms, stop)
    except FmuError as err:  # an FMU that cannot save its state: the margin cannot branch
        return {"stability_margin": None, "margin_at": None,
                "margin_error": f"{NOT_APPLICABLE}{err}"}
    except (MarginUnavailable, SimulationError, ArithmeticError, ValueError) as err:
        why = str(err)
        if "has no controller" in why:  # nothing to kick: no margin, not an unstable run
            why = NOT_APPLICABLE + why
        return {"stability_margin": None, "margin_at": None, "margin_error": why}
    return {"stability_margin": m.margin, "margin_at": float(f"{m.at:.10g}"),
            "margin_error": ""}


def auto_margin_settings(sc) -> MarginSettings | str:
    """The margin's default settings for a run of `sc` (the sweep's "auto": the default
    window, at least 2 BLOCKS of the longest step or controller period), or why they do not
    fit the run (a text starting "no margin")."""
    from .margin import BLOCKS

    longest = max(sc.step_size, sc.controller_period or sc.step_size)
    auto = MarginSettings(window=max(MarginSettings.window, 2 * BLOCKS * longest))
    try:
        auto.check(sc.stop_time, sc.start_time, longest)
    except ScenarioError as err:
        return f"no margin: the run is too short for the default window ({err})"
    return auto


def margin_of_run(sc, stop=None) -> dict:
    """The MARGIN columns of one run of `sc` at the default settings (`robocosim run`, a
    robustness study's run), or why there is none. `stop`: a StopRequests; its signal
    raises margin.MarginInterrupted at the margin run's next step."""
    settings = auto_margin_settings(sc)
    if isinstance(settings, str):
        return {"stability_margin": None, "margin_at": None, "margin_error": settings}
    return _margin_of(sc, settings.as_dict(), monolithic=False, stop=stop)


@dataclass
class SweepPlan:
    scenario: Path
    step_sizes: list[float]
    algorithms: list[str] = field(default_factory=lambda: ["jacobi"])
    couplings: list[str] = field(default_factory=lambda: ["zoh"])
    controllers: list[str | None] = field(default_factory=lambda: [None])
    params: dict[str, list] = field(default_factory=dict)
    repeat: int = 1
    stop_time: float | None = None
    #: controller periods [s]; empty: the controller samples at every step
    controller_periods: list[float] = field(default_factory=list)
    #: add the monolithic reference per controller period
    reference: bool = False
    #: the margin's settings; "auto": the defaults where the runs are long enough for them
    #: (prepare resolves it), None: no margin
    margin: MarginSettings | None | str = "auto"
    #: digest of the inputs (see input_digest); taken when the sweep starts
    inputs: str | None = None
    #: why there is no margin when the defaults did not fit (said with the table)
    margin_note: str = ""

    @property
    def by_period(self) -> bool:
        return bool(self.controller_periods)

    def config_of(self, row: dict) -> tuple:
        return config_of(row, self.by_period)

    def configurations(self) -> set[tuple]:
        return {self.config_of(s) for s in self.specs()}

    def _combos(self) -> list[str]:
        names = sorted(self.params)
        return [json.dumps(dict(zip(names, values)), sort_keys=True)
                for values in itertools.product(*(self.params[n] for n in names))] \
            or [json.dumps({})]

    def skipped_pairs(self) -> list[tuple[float, float]]:
        """(step, controller period) pairs the grid leaves out: the period no whole
        multiple of the step, or shorter than it."""
        return [(h, p) for h in self.step_sizes for p in self.controller_periods
                if not period_fits(h, p)]

    def specs(self) -> list[dict]:
        out = []
        for h, period, alg, cpl, ctl, par, rep in itertools.product(
                self.step_sizes, self.controller_periods or [None], self.algorithms,
                self.couplings, self.controllers, self._combos(), range(self.repeat)):
            if not runnable(alg, cpl):  # left out, with a note (sweep_checks)
                continue
            if period is not None and not period_fits(h, period):  # left out, with a note
                continue
            out.append(self.spec(h, alg, cpl, ctl, par, rep, "grid", period))
        if self.reference:  # one row per controller period: it has no communication step
            for period, ctl, par, rep in itertools.product(
                    self.controller_periods or self.step_sizes, self.controllers,
                    self._combos(), range(self.repeat)):
                out.append(self.spec(period, *MONOLITHIC, ctl, par, rep, "grid", period))
        return out

    def spec(self, h, alg, cpl, ctl, params, rep, phase, period=None) -> dict:
        """A run's spec; `period` None: the controller samples at every step."""
        if self.inputs is None:
            self.inputs = input_digest(self.scenario)
        if self.margin == "auto":  # resolved once, the same way before and after prepare
            from ..system.scenario import load_scenario

            _resolve_margin(self, load_scenario(self.scenario))
        margin = self.margin.as_dict() if isinstance(self.margin, MarginSettings) else None
        s = {"scenario": str(Path(self.scenario).resolve()), "inputs": self.inputs,
             "stop_time": self.stop_time, "step_size": float(h),
             "controller_period": float(h if period is None else period),
             "algorithm": alg, "coupling": cpl, "controller": ctl or "",
             "params": params, "repeat": rep, "phase": phase, "margin": margin}
        s["run_key"] = run_key(s)
        return s

    def spec_for(self, cfg: tuple, h: float, phase: str) -> dict:
        """The run of configuration `cfg` at step h (for the monolithic reference: at
        controller period h)."""
        alg, cpl, ctl, period, par = cfg
        if (alg, cpl) == MONOLITHIC or period == "":
            period = h
        return self.spec(h, alg, cpl, ctl or None, par, 0, phase, period)

    def candidates(self, cfg: tuple, lo: float, hi: float) -> list[float] | None:
        """The steps a configuration can take strictly between lo and hi: None when any
        (the step is continuous), else the steps period/m (a fixed controller period)."""
        alg, cpl, _ctl, period, _par = cfg
        if (alg, cpl) == MONOLITHIC or period == "":
            return None
        m_lo, m_hi = math.ceil(period / hi * (1 + 1e-9)), math.floor(period / lo * (1 - 1e-9))
        return sorted(period / m for m in range(max(m_lo, 1), m_hi + 1)
                      if lo * (1 + 1e-9) < period / m < hi * (1 - 1e-9))


def bracket(rows: list[dict], stable: Stability):
    """(largest stable step, smallest unstable step above it) of one configuration."""
    by_step = {}
    for r in rows:
        if r.get("phase") == "root":  # the margin alone: no verdict of the thresholds
            continue
        # True, False, or None: not judged (neither stable nor unstable: it brackets nothing)
        by_step.setdefault(float(r["step_size"]), []).append(stable.judge(r).stable)
    steps = sorted(by_step)
    unstable = [h for h in steps if False in by_step[h]]
    h_u = unstable[0] if unstable else None
    below = [h for h in steps if all(v is True for v in by_step[h])
             and (h_u is None or h < h_u)]
    return (below[-1] if below else None), h_u


def prepare(plan: SweepPlan, output_dir: Path, bisect_tol: float | None = 0.1,
            margin_tol: float = 0.02, lock=None) -> list[str]:
    """Everything a sweep checks before it starts: the plan against its scenario, the
    tolerances, the margin's settings (resolved when "auto"), and the output folder (busy,
    or holding another kind of result: refused; unless this process holds its `lock`) with
    its runs.csv (torn rows dropped, a foreign header refused). Returns notes for the user."""
    from ..system.scenario import load_scenario
    from .checks import check_margin_tol

    check_bisect_tol(bisect_tol)
    check_margin_tol(margin_tol)
    scenario = load_scenario(plan.scenario)
    notes = check_plan(plan, scenario)
    stop = plan.stop_time if plan.stop_time is not None else scenario.stop_time
    if stop is not None and stop - scenario.start_time < 0.05:  # as the metric: t >= 50 ms
        notes.append(f"runs of {stop - scenario.start_time:g} s: the thresholds judge a run "
                     "with currents by its current error after the first 50 ms, so none is "
                     "judged stable by them (the column `stable`)")
    _resolve_margin(plan, scenario)
    out = Path(output_dir)
    if lock is None:
        from ..outputs.run_folder import check_study_folder

        check_study_folder(out, "sweep")
    out.mkdir(parents=True, exist_ok=True)
    RunTable(out / "runs.csv").close()
    return notes


def _resolve_margin(plan: SweepPlan, scenario) -> None:
    """Settings given are checked strictly (refused by name); the defaults ("auto") are
    used where the runs are long enough for them, else the sweep runs without a margin and
    says so with its table (plan.margin_note)."""
    if plan.margin is None:
        return
    stop = plan.stop_time if plan.stop_time is not None else scenario.stop_time
    longest = max([*plan.step_sizes, *plan.controller_periods])
    if plan.margin == "auto":  # the default window, at least 2 BLOCKS of the longest step
        from .margin import BLOCKS

        auto = MarginSettings(window=max(MarginSettings.window, 2 * BLOCKS * longest))
        try:
            auto.check(stop, scenario.start_time, longest)
        except ScenarioError as err:
            plan.margin = None
            plan.margin_note = (
                f"no stability margin (the default window does not fit: {err}); "
                "max_stable_step is then the verdicts' bracket (the thresholds' alone): "
                "give a longer --stop-time or --margin-at/--margin-window")
            return
        plan.margin = auto
        return
    plan.margin.check(stop, scenario.start_time, longest)


def plan_rows(plan: SweepPlan, rows) -> list[dict]:
    """The rows that belong to this plan: its grid's, and bisection and root runs of its
    configurations with its inputs, stop time and margin (the key says all). Rows of earlier
    sweeps (another scenario text, FMU, stop time ...) stay in runs.csv, unused."""
    grid_keys = {s["run_key"] for s in plan.specs()}
    configs = plan.configurations()
    mine = []
    for row in rows:
        if row["run_key"] in grid_keys:
            mine.append(row)
        elif row.get("phase") in ("bisect", "root") and plan.config_of(row) in configs:
            again = plan.spec_for(plan.config_of(row), float(row["step_size"]), row["phase"])
            if again["run_key"] == row["run_key"]:
                mine.append(row)
    return mine


def run_sweep(plan: SweepPlan, output_dir: Path, client, stable: Stability = DEFAULT_STABILITY,
              bisect_tol: float | None = 0.1, progress: bool = True, log=print,
              margin_tol: float = 0.02, lock=None) -> dict:
    """The grid, then the margin's roots and the threshold bisection; returns per
    configuration the maximum stable step from the margin (``max_stable_step``: the
    bracket dicts of margin_roots) and the thresholds' bracket
    (``threshold_max_stable_step``), and how many of this plan's runs there are and how
    many failed (``runs``, ``failed``). `lock`: the folder's lock, when the caller holds it
    (run_folder.claim_study_folder)."""
    plan.inputs = None  # digest the inputs as they are now, not as a previous sweep saw them
    prepare(plan, output_dir, bisect_tol, margin_tol, lock)
    out = Path(output_dir)
    table = RunTable(out / "runs.csv")
    specs = plan.specs()
    try:
        bar = Progress(len({s["run_key"] for s in specs} - set(table.rows))) if progress \
            else None
        t0 = time.perf_counter()
        try:
            execute(client, run_one, specs, table, bar, stable)
        finally:  # ended (or stopped by a signal): the bar's line closed before any other
            if bar:
                bar.close()
        grid_wall = time.perf_counter() - t0  # the engine's time for the grid alone
        result = {"threshold_max_stable_step": max_stable_steps(plan, table, client, stable,
                                                                bisect_tol, log),
                  "max_stable_step": margin_roots(plan, table, client, margin_tol, log),
                  "grid_wall_s": grid_wall}
    finally:
        table.close()
    mine = plan_rows(plan, table.rows.values())
    result["runs"] = len(mine)
    result["failed"] = sum(r["status"] != "ok" for r in mine)
    write_summary(out, plan, mine, result, stable, bisect_tol)
    return result


def _by_config(plan, table) -> dict:
    configs = {}
    for row in plan_rows(plan, table.rows.values()):
        configs.setdefault(plan.config_of(row), []).append(row)
    return configs


def max_stable_steps(plan, table, client, stable, tol, log):
    """Per configuration: the thresholds' bracket, narrowed by bisection (geometric) to
    `tol`, over the steps the configuration can take.

    A round runs the geometric midpoint of every bracket still wider than `tol` (with a
    fixed controller period: the step period/m nearest to it). A midpoint that rounds onto
    an end of its bracket (6 digits), or no step left between, ends that configuration, and
    MAX_BISECT_ROUNDS ends them all: the loop always terminates.
    """
    configs = _by_config(plan, table)
    if tol is None:
        return {c: bracket(rows, stable) for c, rows in configs.items()}
    done = set()
    for _ in range(MAX_BISECT_ROUNDS):
        pending = []
        for cfg, rows in configs.items():
            h_s, h_u = bracket(rows, stable)
            if cfg in done or h_s is None or h_u is None or h_u / h_s - 1.0 <= tol:
                continue
            h_m = _midpoint(plan, cfg, h_s, h_u)
            if h_m is None:  # the bracket is as narrow as 6 digits (or the period) can say
                done.add(cfg)
                continue
            pending.append((cfg, plan.spec_for(cfg, h_m, "bisect")))
        if not pending:
            break
        log(f"bisection: {len(pending)} configuration(s), next steps "
            + ", ".join(f"{s['step_size']:.4g}" for _, s in pending))
        execute(client, run_one, [s for _, s in pending], table, None, stable)
        for cfg, s in pending:
            configs[cfg].append(table.rows[s["run_key"]])
    else:
        log(f"bisection: stopped after {MAX_BISECT_ROUNDS} rounds")
    return {c: bracket(rows, stable) for c, rows in configs.items()}


def _midpoint(plan, cfg, lo, hi):
    """The geometric midpoint of (lo, hi), or the configuration's step nearest to it; None
    when there is none strictly inside."""
    mid = math.sqrt(lo * hi)
    steps = plan.candidates(cfg, lo, hi)
    if steps is None:
        mid = float(f"{mid:.6g}")
        return mid if lo < mid < hi else None
    return min(steps, key=lambda h: abs(math.log(h / mid))) if steps else None


def _margin(row):
    """A row's margin: a number, None (no margin: the run failed before or in its windows,
    so unstable), or "skip" (the run could not start, or no margin was asked for)."""
    if row["status"] == "error":
        return "skip"
    value = row.get("stability_margin")
    if value in (None, ""):
        why = str(row.get("margin_error") or "")
        return "skip" if not why or why.startswith(("no margin", NOT_APPLICABLE)) \
            else None
    value = float(value)
    return value if math.isfinite(value) else None


def margin_bracket(rows) -> dict:
    """{lo, m_lo, hi, m_hi} around the margin's first sign change in the step (lo: the
    largest step with margin > 0 below the smallest step with margin <= 0 or none); lo or
    hi None when the grid has no such step."""
    by_step = {}
    for r in rows:
        m = _margin(r)
        if m != "skip":
            by_step.setdefault(float(r["step_size"]), []).append(m)
    worst = {h: (None if any(v is None for v in vs) else min(vs)) for h, vs in by_step.items()}
    steps = sorted(worst)
    hi = next((h for h in steps if worst[h] is None or worst[h] <= 0), None)
    below = [h for h in steps if hi is None or h < hi]
    lo = below[-1] if below else None
    return {"lo": lo, "m_lo": worst.get(lo), "hi": hi, "m_hi": worst.get(hi),
            "evaluations": 0}


def margin_roots(plan, table, client, tol, log) -> dict:
    """Per configuration: the maximum stable step as the margin's root, refined in rounds
    (studies/margin.py next_point: secant in log h, Illinois) by runs of the margin alone,
    every configuration of a round in parallel, to a bracket of relative width `tol`. With
    a fixed controller period the steps are period/m: the largest with a positive margin.
    Returns per configuration the bracket with ``root`` (None: no sign change on the grid)."""
    from .margin import narrow, next_point, root_of

    configs = _by_config(plan, table)
    brackets = {c: margin_bracket(rows) for c, rows in configs.items()}
    if plan.margin is None:
        return {c: {**b, "root": None} for c, b in brackets.items()}
    done = set()
    for _ in range(MAX_ROOT_ROUNDS):
        pending = []
        for cfg, b in brackets.items():
            if cfg in done or b["lo"] is None or b["hi"] is None:
                continue
            steps = plan.candidates(cfg, b["lo"], b["hi"])
            if steps is None:
                if b["hi"] / b["lo"] - 1.0 <= tol:
                    continue
                h = next_point(b)
                if not b["lo"] < h < b["hi"]:
                    done.add(cfg)
                    continue
            elif not steps:
                continue
            else:
                h = steps[len(steps) // 2]
            pending.append((cfg, plan.spec_for(cfg, h, "root")))
        if not pending:
            break
        log(f"margin root: {len(pending)} configuration(s), next steps "
            + ", ".join(f"{s['step_size']:.4g}" for _, s in pending))
        execute(client, run_one, [s for _, s in pending], table, None, None)
        for cfg, s in pending:
            m = _margin(table.rows[s["run_key"]])
            brackets[cfg]["evaluations"] += 1
            narrow(brackets[cfg], s["step_size"], None if m == "skip" else m)
    else:
        log(f"margin root: stopped after {MAX_ROOT_ROUNDS} rounds")
    for cfg, b in brackets.items():
        if b["lo"] is None or b["hi"] is None:
            b["root"] = None
        elif plan.candidates(cfg, b["lo"], b["hi"]) is None:
            b["root"] = float(f"{root_of(b):.6g}")
        else:
            b["root"] = b["lo"]  # the largest step the period allows with a positive margin
    return brackets


def _error_at(rows, cfg, h, config_of_row):
    vals = []
    for r in rows:
        if config_of_row(r) == cfg and float(r["step_size"]) == h and r["status"] == "ok":
            try:
                v = float(r["max_task_error_mm"])
            except (TypeError, ValueError):  # empty: not finite, or not measured
                continue
            if math.isfinite(v):
                vals.append(v)
    return min(vals) if vals else None


def against(cfg, base, limits, rows, step, config_of_row):
    """(max stable step / base's, task error / base's at `step`)."""
    if base == cfg or base not in limits:
        return None, None
    hs, hb = limits[cfg], limits[base]
    e = _error_at(rows, cfg, step, config_of_row)
    eb = _error_at(rows, base, step, config_of_row)
    return ((hs / hb) if hs and hb else None), ((e / eb) if e is not None and eb else None)


def strict_json(data) -> str:
    """JSON without NaN/Infinity: a non-finite number is written as null."""
    def finite(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: finite(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [finite(x) for x in v]
        return v

    return json.dumps(finite(data), indent=2, allow_nan=False) + "\n"


def _margin_text(b, steps) -> str:
    if b["root"] is not None:
        return f"{b['root']:.4g}"
    if b["lo"] is None and b["hi"] is not None:
        return f"< {min(steps):g}"
    if b["lo"] is not None and b["hi"] is None:
        return f">= {b['lo']:g}"
    return "n/a"


def _headline(b: dict, hs, hu, rows, stable, steps):
    """(maximum stable step, its text, what limited it) of one configuration: the margin's
    root, unless a run at or below it is judged unstable (a threshold broken where the
    margin is still > 0): then the largest stable run below that one, so the headline and
    every run's verdict agree."""
    root = b["root"]
    if root is not None and (hu is None or hu > root):
        return root, f"{root:.4g}", "margin's root"
    if hu is not None:  # an unstable run at or below the root, or without a root
        at = [r for r in rows if r.get("phase") != "root"
              and float(r["step_size"]) == hu and not stable(r)]
        why = stable.judge(at[0]).reason if at else "unstable"
        text = f"{hs:.4g}" if hs is not None else f"< {min(steps):g}"
        return hs, text, f"the run at {hu:.4g} s: {why}"
    if b["lo"] is not None and b["hi"] is None:
        why = "no unstable run on the grid: a longer step would find the limit"
    elif b["lo"] is None and b["hi"] is not None:
        why = "no stable run on the grid: a shorter step would find the limit"
    else:
        why = "no margin measured"
    return None, _margin_text(b, steps), why


def _as_run(plan) -> dict:
    """The scenario as the sweep ran it: its file's text, and what the sweep set over it
    (so that `robocosim report DIR` needs nothing else)."""
    from ..system.scenario import load_scenario
    from ..system.ssd import read_system

    path = Path(plan.scenario)
    sc = load_scenario(path)
    try:
        fmus = {k: str(v) for k, v in {**read_system(sc.system).components,
                                        **sc.replace}.items()}
    except Exception as err:  # said, not fatal: the table is written all the same
        fmus = {"?": f"not read: {err}"}
    return {"study": "sweep", "scenario": str(path.resolve()),
            "scenario_text": path.read_text(encoding="utf-8"),
            "as_run": {"name": sc.name, "system": str(sc.system), "fmus": fmus,
                       "stop_time": plan.stop_time if plan.stop_time is not None
                       else sc.stop_time,
                       "step_sizes": plan.step_sizes, "algorithms": plan.algorithms,
                       "couplings": plan.couplings,
                       "controllers": [c or sc.controller or "" for c in plan.controllers],
                       "controller_periods": plan.controller_periods or "every step",
                       "params": plan.params, "reference": plan.reference}}


def write_summary(out: Path, plan, all_rows: list[dict], result: dict, stable, tol):
    """max_stable_step.json/.csv, the table on stdout and the plots, from this plan's rows."""
    step = min(plan.step_sizes)
    thresholds, roots = result["threshold_max_stable_step"], result["max_stable_step"]
    empty = {"lo": None, "hi": None, "root": None, "m_lo": None, "m_hi": None,
             "evaluations": 0}
    heads = {c: _headline(roots.get(c, empty), *thresholds[c],
                          [r for r in all_rows if plan.config_of(r) == c], stable,
                          plan.step_sizes) for c in thresholds}
    margin_limit = {c: h[0] for c, h in heads.items()}  # what every ratio and plot reads
    rows = []
    for c in sorted(thresholds, key=config_label):
        hs, hu = thresholds[c]
        b = roots.get(c, {"lo": None, "hi": None, "root": None, "m_lo": None, "m_hi": None,
                          "evaluations": 0})
        base = ("jacobi", "zoh", c[2], c[3], c[4])
        mono = (*MONOLITHIC, c[2], "", c[4])
        gain, error_ratio = against(c, base, margin_limit, all_rows, step, plan.config_of)
        vs_mono = (margin_limit[c] / margin_limit[mono]
                   if margin_limit.get(c) and margin_limit.get(mono) and c != mono else None)
        mine = [r for r in all_rows if plan.config_of(r) == c]
        errors = [r["error"] for r in mine if r["status"] == "error"]
        if len(errors) == len(mine):  # every run refused: say why, not "< h_min"
            verdict, hs, hu = "n/a: " + errors[0][:70], None, None
        elif hs is None and hu is None:  # no run judged stable or unstable: no bracket
            verdict = "not judged"
        else:
            verdict = (f"< {min(plan.step_sizes):g}" if hs is None else
                       (f">= {hs:g}" if hu is None else f"{hs:.4g}"))
        headline, text, limited_by = heads[c]
        if verdict == "not judged" and headline is None:
            limited_by = f"not judged: {stable.judge(mine[0]).reason}"
        rows.append({"configuration": config_label(c), "max_stable_step": headline,
                     "max_stable_step_text": text, "limited_by": limited_by,
                     "margin_root_s": b["root"],
                     "margin_bracket_low_s": b["lo"], "margin_at_low_per_s": b["m_lo"],
                     "margin_bracket_high_s": b["hi"], "margin_at_high_per_s": b["m_hi"],
                     "margin_root_runs": b["evaluations"],
                     "threshold_max_stable_step": hs, "threshold_first_unstable_step": hu,
                     "threshold_verdict": verdict,
                     "stable_step_vs_jacobi_zoh": gain,
                     "stable_step_vs_monolithic": vs_mono,
                     f"task_error_at_{step:g}s_vs_jacobi_zoh": error_ratio})
    definition = {"completed": True, **stable.as_dict(), "bisection_rel_tol": tol,
                  "verdict": "orchestrator/outputs/verdict.py: the thresholds, then the margin"}
    margin = plan.margin.as_dict() if isinstance(plan.margin, MarginSettings) else None
    (out / "max_stable_step.json").write_text(strict_json(
        {**_as_run(plan), "inputs": plan.inputs, "stable_means": definition,
         "margin": margin,
         "margin_note": plan.margin_note or None, "configurations": rows}))
    with (out / "max_stable_step.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["configuration"])
        w.writeheader()
        w.writerows({k: "" if v is None or isinstance(v, float) and not math.isfinite(v)
                     else v for k, v in r.items()} for r in rows)
    print(f"{'configuration':<44} {'max stable step [s]':>19} {'verdicts [s]':>14} "
          f"{'x jacobi/zoh':>12} {'x monolithic':>12}   (max stable step: margin's root, "
          "or the largest stable run below an unstable one; verdicts: their bisection's)")
    for r in rows:
        gain, vs_mono = r["stable_step_vs_jacobi_zoh"], r["stable_step_vs_monolithic"]
        print(f"{r['configuration']:<44} {r['max_stable_step_text']:>19} "
              f"{r['threshold_verdict'][:14]:>14} "
              f"{'-' if gain is None else format(gain, '.3f'):>12} "
              f"{'-' if vs_mono is None else format(vs_mono, '.3f'):>12}")
    for r in rows:
        if r["limited_by"].startswith("the run at"):
            print(f"  {r['configuration']}: {r['limited_by']}")
    if plan.margin_note:
        print(f"note: {plan.margin_note}")
    try:
        from .plots import plot_margins, plot_sweep

        plot_sweep(all_rows, out, stable, config_label, plan.config_of, margin_limit)
        plot_margins(all_rows, out, config_label, plan.config_of, margin_limit, MONOLITHIC,
                     by_period=len(plan.controller_periods) > 1)
    except Exception as err:  # plots never cost the table
        print(f"plots not written: {err}", file=sys.stderr)


def parse_param_axis(items: list[str]) -> dict[str, list]:
    """``NAME=V1,V2,...`` per item; values as TOML reads them; a name once."""
    from ..system.scenario import parse_value

    axes = {}
    for item in items or []:
        if "=" not in item:
            raise ScenarioError(f"--param {item!r}: expected NAME=V1,V2,...")
        name, values = (t.strip() for t in item.split("=", 1))
        if not name:
            raise ScenarioError(f"--param {item!r}: no name before '='")
        if name in axes:
            raise ScenarioError(f"--param {name}: given twice; list every value once: "
                                f"--param {name}=V1,V2,...")
        texts = [v.strip() for v in values.split(",")]
        if any(not t for t in texts) and any(texts):  # none at all: said below
            raise ScenarioError(f"--param {name}={values}: an empty item (a doubled or "
                                "trailing comma)")
        texts = [t for t in texts if t]
        # a number-looking value must read as typed (TOML would take 1_0 as 10)
        odd = [t for t in texts if not is_decimal(t) and (
            t[:1].isdigit() or t[:1] in "+-." or any(c.isdigit() and not c.isascii()
                                                     for c in t))]
        if odd:  # TOML would read 1_0 as 10
            raise ScenarioError(f"--param {name}: {odd[0]!r} is not a number as typed "
                                "(ASCII digits, a point, an exponent)")
        parsed = [parse_value(t) for t in texts]
        if not parsed:
            raise ScenarioError(f"--param {item!r}: no values")
        # each value once (1 and 1.0 are kept apart: an Integer refuses 1.0)
        axes[name] = list({(type(v).__name__, json.dumps(v, sort_keys=True)): v
                           for v in parsed}.values())
    return axes


def parse_floats(text: str, what: str) -> list[float]:
    """Comma-separated numbers, each finite and > 0, each once; sorted. An empty item
    (`1e-4,`) or a value given twice is refused: it reads as a slip of the hand."""
    items = [v.strip() for v in text.split(",")]
    if not any(items):
        raise ScenarioError(f"{what} {text!r}: no value given")
    if not all(items):
        raise ScenarioError(f"{what} {text!r}: an empty item between commas")
    try:
        values = [decimal_value(v) if is_decimal(v) else float("x") for v in items]
    except ValueError as err:
        detail = str(err) if "too small" in str(err) else "expected numbers separated by commas"
        raise ScenarioError(f"{what} {text!r}: {detail}") from None
    bad = [v for v in values if not (math.isfinite(v) and v > 0)]
    if bad:
        raise ScenarioError(f"{what} {text!r}: {bad[0]} is not a finite number > 0")
    again = next((j for j, v in enumerate(values) if values.index(v) != j), None)
    if again is not None:
        first = items[values.index(values[again])]
        raise ScenarioError(f"{what} {text!r}: the value {values[again]:g} is given twice "
                            f"({first} and {items[again]})")
    return sorted(values)


__all__ = ["COLUMNS", "MARGIN", "RunTable", "Stability", "SweepPlan", "make_client", "run_one",
           "run_sweep"]
