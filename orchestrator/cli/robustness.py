"""`robocosim robustness`: its options, every one checked before a cluster starts."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from ..common.errors import ScenarioError
from ..common.typed_text import option_float, option_int
from ..system.scenario import scenario_argument

DESCRIPTION = """\
Robustness against the communication step, on Dask (resumable, one row per run in
OUTPUT_DIR/runs.csv). For every step (and algorithm, coupling, controller, controller
period): the margin of each --vary uncertainty (the largest value in LO..HI that still
meets the criterion, by bisection; '< LO' when LO already fails, '>= HI' when HI still
meets it), with --samples N --seed S a Monte Carlo over all the --vary ranges at once
(quantiles of the tracking error, fraction meeting the criterion), and with --front a
grid over design parameters: the best tracking error meeting the criterion, per step
(the achievable front). Writes margins.csv, samples.csv and monte_carlo.csv, front.csv,
study.json, the figures and report.html. Every option is checked before a cluster
starts or an FMU is loaded; the same command again runs only what is missing."""

EXIT_CODES = """\
exit codes:
  0    the study finished (runs that failed are rows with their error)
  1    every run of the study failed
  2    a mistake in the command, the scenario or runs.csv (one line on stderr)
  130  interrupted (Ctrl-C); runs.csv keeps the rows written so far
  143  ended by SIGTERM; the same command resumes"""


def add_parser(sub, common) -> None:
    p = sub.add_parser("robustness", parents=[common],
                       help="margins, Monte Carlo and the achievable front against the "
                            "communication step, on Dask",
                       description=DESCRIPTION, epilog=EXIT_CODES,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", type=scenario_argument,
                   help="the scenario (TOML, or a shipped one's name) every run starts from")
    p.add_argument("--step-sizes", required=True,
                   help="communication steps [s], comma-separated, e.g. 1e-4,2e-4")
    p.add_argument("--vary", action="append", metavar="NAME=LO:HI",
                   help="an uncertainty and its range: a Real start value (instance.variable,"
                        " e.g. arm.m2, arm.disturbance_scale) or a controller parameter "
                        "(controller.length_factor, controller.motor_factor); repeatable")
    p.add_argument("--criterion", action="append", metavar="METRIC<=VALUE",
                   help="what a run must meet: METRIC<=VALUE or METRIC>=VALUE, METRIC one "
                        "of metrics.json's (e.g. max_task_error_mm<=20); repeatable: all "
                        "must hold; a run must also complete and be judged stable")
    p.add_argument("--criterion-ignores-stability", action="store_true",
                   help="a run meets the criterion without being judged stable (by default "
                        "'stable', the verdict of outputs/verdict.py, is part of every "
                        "criterion; the report names this option when given)")
    p.add_argument("--samples", type=option_int,
                   help="Monte Carlo: this many draws of every --vary (needs --seed)")
    p.add_argument("--seed", type=option_int, help="seed of the draws (numpy PCG64)")
    p.add_argument("--front", action="append", metavar="NAME=V1,V2",
                   help="the achievable front over a grid of design parameters, e.g. "
                        "controller.eps_n=0.05,0.2; repeatable (the grid is the product)")
    p.add_argument("--error-metric", default="max_task_error_mm",
                   help="the tracking error of the Monte Carlo quantiles and the front "
                        "(default max_task_error_mm)")
    p.add_argument("--margin-tol", type=option_float, default=0.05,
                   help="bisection tolerance, a fraction of HI - LO (default 0.05)")
    p.add_argument("--no-margins", action="store_true",
                   help="no margins (with --samples or --front: the Monte Carlo or the front "
                        "alone; margins.csv is not written)")
    p.add_argument("--algorithms", default="jacobi", help="comma-separated (default jacobi)")
    p.add_argument("--couplings", default="zoh", help="comma-separated (default zoh)")
    p.add_argument("--controller", action="append",
                   help="a controller by name (default: the scenario's); repeatable; one "
                        "other than the scenario's starts from its defaults")
    p.add_argument("--controller-periods",
                   help="controller periods [s], comma-separated (default: the controller "
                        "samples at every step); a period that is no whole multiple of a "
                        "step is left out at that step, with a note")
    p.add_argument("--stop-time", type=option_float,
                   help="stop time [s] of every run (default: the scenario's)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running Dask scheduler "
                                           "(SCHEME://HOST:PORT)")
    where.add_argument("--workers", type=option_int,
                       help="workers of the embedded LocalCluster (default: the cores)")
    p.add_argument("--step-timeout", type=option_float, default=None, metavar="SECONDS",
                   help="a run that makes no progress for this long is stopped, a failed "
                        "row (default 120; 0: never); see docs/failures.md")
    p.add_argument("--scheduler-timeout", type=option_float, default=5.0, metavar="SECONDS",
                   help="how long to wait for --scheduler and a worker (default 5 s)")
    p.add_argument("--output-dir", required=True,
                   help="folder of runs.csv and the study's files; a study into a folder "
                        "holding its runs.csv resumes it")
    p.add_argument("--no-report", action="store_true", help="do not write report.html")
    p.set_defaults(func=command)


def _names(text: str, allowed, option: str) -> list[str]:
    from ..studies.checks import name_list

    if not text.strip():
        raise ScenarioError(f"{option}: no value given")
    values = name_list(text, option)
    bad = [v for v in values if v not in allowed]
    if bad:
        raise ScenarioError(f"{option}: {', '.join(bad)} not one of {', '.join(allowed)}")
    return values


def plan_from_args(args):
    """The plan of the command line, every option checked (ScenarioError by name);
    (plan, notes for the user)."""
    from ..studies.checks import (
        check_combinations,
        check_scheduler,
        check_specs_start,
        check_step_timeout,
        check_times,
        check_workers,
    )
    from ..studies.robustness import MAX_RUNS, RobustnessPlan, count_runs
    from ..studies.robustness_options import (
        CRITERION_METRICS,
        STABLE,
        check_margin_tol,
        check_names,
        check_samples,
        parse_criterion,
        parse_front,
        parse_vary,
    )
    from ..studies.sweep import parse_floats
    from ..system.scenario import ALGORITHMS, COUPLINGS, load_scenario

    check_workers(args.workers)
    check_step_timeout(args.step_timeout)
    check_scheduler(args.scheduler, args.scheduler_timeout)
    varies = parse_vary(args.vary)
    if not args.criterion:
        raise ScenarioError("--criterion: give what a run must meet, e.g. "
                            "--criterion \"max_task_error_mm<=20\"")
    criteria = list(dict.fromkeys(parse_criterion(c) for c in args.criterion))
    if not args.criterion_ignores_stability:  # no margin certifies an unstable loop
        criteria.append(STABLE)
    front = parse_front(args.front)
    check_samples(args.samples, args.seed)
    check_margin_tol(args.margin_tol)
    if args.error_metric not in CRITERION_METRICS:
        raise ScenarioError(f"--error-metric {args.error_metric}: not one of "
                            f"{', '.join(CRITERION_METRICS)}")
    if not varies and not front:
        raise ScenarioError("nothing to study: give --vary NAME=LO:HI (margins, Monte Carlo) "
                            "or --front NAME=V1,V2 (the achievable front)")
    if args.samples and not varies:
        raise ScenarioError(f"--samples {args.samples}: Monte Carlo draws the --vary ranges; "
                            "give at least one --vary NAME=LO:HI")
    scenario = load_scenario(args.scenario)
    plan = RobustnessPlan(
        scenario=args.scenario, step_sizes=parse_floats(args.step_sizes, "--step-sizes"),
        varies=varies, criteria=criteria,
        algorithms=_names(args.algorithms, ALGORITHMS, "--algorithms"),
        couplings=_names(args.couplings, COUPLINGS, "--couplings"),
        controllers=list(dict.fromkeys(args.controller or [None])),
        controller_periods=(parse_floats(args.controller_periods, "--controller-periods")
                            if args.controller_periods is not None else [None]),
        samples=args.samples, seed=args.seed, front=front, margin_tol=args.margin_tol,
        stop_time=args.stop_time, error_metric=args.error_metric,
        margins=not args.no_margins)
    if args.no_margins and not (args.samples or front):
        raise ScenarioError("--no-margins: and no --samples or --front: nothing to study")
    if None in [c or scenario.controller for c in plan.controllers]:
        raise ScenarioError(f"{scenario.path}: has no controller; give --controller NAME")
    plan.controllers = list(dict.fromkeys(c or scenario.controller for c in plan.controllers))
    check_times(plan, scenario)
    _check_measurable(plan, scenario)
    notes = check_combinations(plan, scenario)
    stop = scenario.stop_time if plan.stop_time is None else plan.stop_time
    if STABLE in plan.criteria and stop - scenario.start_time < 0.05:  # the metric: t >= 50 ms
        notes.append(f"runs of {stop - scenario.start_time:g} s: the verdict judges a run "
                     "with motor currents after the first 50 ms, so none of those meets "
                     "the criterion 'stable' (a longer --stop-time, or "
                     "--criterion-ignores-stability)")
    check_names(scenario, varies, front, plan.controllers, plan.step_sizes)
    notes += _period_notes(plan, scenario)
    n = count_runs(plan)
    if n > MAX_RUNS:
        raise ScenarioError(f"the study makes up to {n} runs, more than {MAX_RUNS}: fewer "
                            "steps, samples, grid points or a coarser --margin-tol")
    # what each run checks before its first step, once per configuration (not a study of
    # failed rows), with each varied value set (a --vary of an input a connection feeds
    # is refused here, as the sweep's --param is)
    values = [{}, *({v.name: value} for v in varies for value in (v.lo, v.hi)),
              *({name: value} for name, vals in front.items() for value in vals[:1])]
    check_specs_start([plan.spec(cfg, vals, "check") for cfg in plan.configs()
                       for vals in values], scenario)
    return plan, notes


def _check_measurable(plan, scenario) -> None:
    """A criterion on the current error after the first 50 ms needs a longer run: it
    would never be measured, so never met."""
    from ..outputs.metrics import CURRENT_SETTLING_S

    stop = scenario.stop_time if plan.stop_time is None else plan.stop_time
    if stop - scenario.start_time >= CURRENT_SETTLING_S:  # measured from t = 50 ms on
        return
    for c in plan.criteria:
        if c.metric == "max_current_error_after_50ms_A":
            raise ScenarioError(f"--criterion {c.text()}: the runs end {stop:g} s after they "
                                f"start, before {CURRENT_SETTLING_S * 1e3:g} ms: the metric "
                                "would never be measured (a longer --stop-time)")


def _period_notes(plan, scenario) -> list[str]:
    from ..studies.robustness import whole_multiple

    if plan.controller_periods == [None]:
        return []
    start = scenario.start_time
    stop = scenario.stop_time if plan.stop_time is None else plan.stop_time
    for p in plan.controller_periods:
        if p > stop - start:
            raise ScenarioError(f"--controller-periods: {p:g} s is longer than the run "
                                f"({start:g} to {stop:g} s): it would sample once")
    if not plan.configs():
        periods = ",".join(f"{p:g}" for p in plan.controller_periods)
        raise ScenarioError(f"--controller-periods {periods}: none is a whole multiple of "
                            "any --step-sizes step")
    left = [f"{p:g} s at step {h:g} s" for h in plan.step_sizes
            for p in plan.controller_periods if not whole_multiple(p, h)]
    return [f"left out (a period that is no whole multiple of the step): {', '.join(left)}"] \
        if left else []


def prepare_output(out: Path):
    """The study's folder locked (until the study and its report are written), refused
    when busy or holding another kind of result (run_folder); its runs.csv checked."""
    from ..outputs.run_folder import claim_study_folder
    from ..outputs.study_table import StudyTable

    if not str(out).strip():
        raise ScenarioError("--output-dir '': give a folder")
    lock = claim_study_folder(out, "robustness study")
    try:
        StudyTable(out / "runs.csv").close()  # a foreign or locked runs.csv refused now
    except BaseException:
        lock.release()
        raise
    return lock


def command(args) -> int:
    plan, notes = plan_from_args(args)
    from ..outputs.run_folder import output_folder

    out = output_folder(args.output_dir)
    with prepare_output(out):
        return _study_in(args, plan, notes, out)


def _study_in(args, plan, notes, out) -> int:
    import signal
    import threading

    from ..studies.robustness import LazyClient, run_study
    from ..studies.runner import make_client
    from .common import (
        EXIT_INTERRUPTED,
        EXIT_SIGTERM,
        EXIT_SIGTERM_SAID,
        EXIT_STOPPED,
        terminate_as_exit,
    )

    for note in notes:
        print(f"robocosim: note: {note}", file=sys.stderr)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminate_as_exit) if main_thread else None
    try:
        client = LazyClient(lambda: make_client(args.scheduler, args.workers,
                                                args.scheduler_timeout))
        from ..studies import runner

        runner.step_timeout = args.step_timeout  # each run's, in its supervised child
        try:
            result = run_study(plan, out, client)
        finally:
            for name in ("distributed", "distributed.client"):  # shutdown chatter
                logging.getLogger(name).setLevel(logging.CRITICAL)
            client.close()
    except KeyboardInterrupt:  # Ctrl-C: the same words as SIGTERM's, and the way back
        print(f"robocosim: robustness study interrupted (Ctrl-C); the rows done are in "
              f"{out / 'runs.csv'}: the same command resumes", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as stop:
        if stop.code == EXIT_SIGTERM:
            print(f"robocosim: robustness study ended by SIGTERM; the rows done are in "
                  f"{out / 'runs.csv'}: the same command resumes", file=sys.stderr)
            raise SystemExit(EXIT_SIGTERM_SAID) from None
        raise
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    files = [f.name for f in result["files"]]
    if not args.no_report:
        from ..outputs.report import write_report

        files.append(write_report(out).name)
    print(f"written into {out}: runs.csv, {', '.join(files)} ({result['ran']} new run(s))")
    rows = result["rows"]
    if rows and all(r["status"] != "ok" for r in rows):
        print(f"robocosim: every run of the study failed ({len(rows)}); their errors are in "
              f"{out / 'runs.csv'}", file=sys.stderr)
        return EXIT_STOPPED
    return 0
