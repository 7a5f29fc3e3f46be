"""robocosim sweep: the communication-step study on Dask."""

from __future__ import annotations

import argparse
import logging
import sys

from ..common.errors import RobocosimError
from ..common.typed_text import option_float, option_int
from ..system.scenario import scenario_argument
from .common import (
    EXIT_INTERRUPTED,
    EXIT_SIGTERM,
    EXIT_SIGTERM_SAID,
    EXIT_STOPPED,
    terminate_as_exit,
)

log = logging.getLogger("robocosim")


def _sweep(args) -> int:
    from ..studies.checks import (
        check_bisect_tol,
        check_scheduler,
        check_step_timeout,
        check_workers,
        name_list,
    )
    from ..studies.sweep import (
        Stability,
        SweepPlan,
        parse_floats,
        parse_param_axis,
        prepare,
    )
    from ..system.scenario import ALGORITHMS, COUPLINGS, load_scenario

    # every option is refused here, before a cluster starts or an FMU is loaded
    check_workers(args.workers)
    check_step_timeout(args.step_timeout)
    check_scheduler(args.scheduler, args.scheduler_timeout)
    if args.no_bisect and args.bisect_tol is not None:
        raise RobocosimError("--bisect-tol and --no-bisect contradict each other: give one")
    tol = None if args.no_bisect else (0.1 if args.bisect_tol is None else args.bisect_tol)
    check_bisect_tol(tol)
    stable = Stability(args.stable_task_error_mm, args.stable_voltage_V,
                       args.stable_current_error_A)
    load_scenario(args.scenario)  # a bad scenario is named before anything else of it
    algorithms = name_list(args.algorithms, "--algorithms")
    couplings = name_list(args.couplings, "--couplings")
    for value, allowed, what in ((algorithms, ALGORITHMS, "--algorithms"),
                                 (couplings, COUPLINGS, "--couplings")):
        bad = [v for v in value if v not in allowed]
        if bad:
            raise RobocosimError(f"{what}: {', '.join(bad)} not one of {', '.join(allowed)}")
    from ..studies.margin import MarginSettings

    given = [v for v in (args.margin_at, args.margin_window, args.margin_perturbation)
             if v is not None]
    if args.no_margin and given:
        raise RobocosimError("--no-margin with --margin-at/--margin-window/"
                             "--margin-perturbation: choose one")
    margin = None if args.no_margin else "auto" if not given else MarginSettings(
        *(d if v is None else v for v, d in ((args.margin_at, MarginSettings.at),
                                             (args.margin_window, MarginSettings.window),
                                             (args.margin_perturbation,
                                              MarginSettings.perturbation))))
    plan = SweepPlan(scenario=args.scenario,
                     step_sizes=parse_floats(args.step_sizes, "--step-sizes"),
                     algorithms=algorithms, couplings=couplings,
                     controllers=list(dict.fromkeys(args.controller or [None])),
                     params=parse_param_axis(args.param), repeat=args.repeat,
                     stop_time=args.stop_time,
                     controller_periods=(parse_floats(args.controller_periods,
                                                      "--controller-periods")
                                         if args.controller_periods is not None else []),
                     reference=args.reference, margin=margin)
    from ..outputs.run_folder import output_folder

    out = output_folder(args.output_dir)
    for note in prepare(plan, out, tol, args.margin_tol):
        print(f"robocosim: note: {note}", file=sys.stderr)
    from ..outputs.run_folder import claim_study_folder

    with claim_study_folder(out, "sweep") as lock:  # held until the report is written
        return _sweep_in(args, plan, out, stable, tol, lock)


def _sweep_in(args, plan, out, stable, tol, lock) -> int:
    import signal
    import threading

    from ..studies.sweep import make_client, run_sweep

    main_thread = threading.current_thread() is threading.main_thread()
    # SIGTERM as an exit, so that the cluster is closed and runs.csv is left whole
    previous = signal.signal(signal.SIGTERM, terminate_as_exit) if main_thread else None
    try:
        client, cluster = make_client(args.scheduler, args.workers, args.scheduler_timeout)
        from ..studies import runner

        runner.step_timeout = args.step_timeout  # each run's, in its supervised child
        try:
            result = run_sweep(plan, out, client, stable, tol, margin_tol=args.margin_tol,
                               lock=lock)
        finally:
            for name in ("distributed", "distributed.client"):  # shutdown chatter
                logging.getLogger(name).setLevel(logging.CRITICAL)
            client.close()
            if cluster is not None:
                cluster.close()
    except KeyboardInterrupt:  # Ctrl-C: the same words as SIGTERM's, and the way back
        print(f"robocosim: sweep interrupted (Ctrl-C); the rows done are in "
              f"{out / 'runs.csv'}: the same command resumes", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as stop:
        if stop.code == EXIT_SIGTERM:  # said here, with the way back, instead of in main
            print(f"robocosim: sweep ended by SIGTERM; the rows done are in "
                  f"{out / 'runs.csv'}: the same command resumes", file=sys.stderr)
            raise SystemExit(EXIT_SIGTERM_SAID) from None
        raise
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    print(f"written: {out / 'runs.csv'}, max_stable_step.csv/json, plots")
    from ..outputs.report import try_write_report  # report.html of the sweep (robust, issue 11)
    try_write_report(out, args.scenario)
    if result["runs"] and result["failed"] == result["runs"]:
        print(f"robocosim: every run of the sweep failed ({result['failed']} of "
              f"{result['runs']}); their errors are in {out / 'runs.csv'}", file=sys.stderr)
        return EXIT_STOPPED
    return 0


SWEEP_DESCRIPTION = """\
Run a grid of runs of SCENARIO over the communication step (and controller
periods, algorithms, couplings, controllers, start values, controller
parameters) on Dask. Each run gets a stability margin (minus the growth rate
of a small kick, > 0 stable) and one verdict (docs/verdicts.md: the
--stable-* thresholds, then the margin), written in runs.csv's `stable` and
`stability_reason`; each configuration's maximum stable step is the margin's
root, refined by runs of the margin alone, capped by any run judged unstable
at or below it (`limited_by` says which), with the verdicts' bisection beside
it as a second opinion. --reference adds the monolithic loop
per controller period: the controller's own limit. Rows go to
OUTPUT_DIR/runs.csv as they arrive; the same command again runs only what is
missing. A run's key holds every axis, the stop time and digests of the
scenario, the system, every FMU and robocosim's version: after an edit, runs
are run again (the earlier rows stay in runs.csv, unused). A torn last row of
runs.csv is dropped with a warning and run again.

Every option is checked before a cluster starts or an FMU is loaded."""


SWEEP_EXIT_CODES = """\
exit codes:
  0    the sweep finished (runs that failed are rows with their error)
  1    every run of the sweep failed
  2    a mistake in the command, the scenario or runs.csv (one line on stderr),
       or a scheduler that does not answer
  130  interrupted (Ctrl-C); runs.csv keeps the rows written so far"""


def add_parser(sub, common, command) -> None:
    from ..system.scenario import ALGORITHMS  # jacobi, gauss-seidel, ecco, ...

    sw = sub.add_parser("sweep", parents=[common],
                        help="a grid of runs over the communication step (and more) "
                             "on Dask, with the maximum stable step",
                        description=SWEEP_DESCRIPTION, epilog=SWEEP_EXIT_CODES,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    sw.add_argument("scenario", type=scenario_argument,
                    help="the scenario (TOML, or a shipped one's name) every run starts from")
    sw.add_argument("--step-sizes", required=True,
                    help="communication steps [s], comma-separated, e.g. 1e-4,2e-4; each "
                         "finite, > 0 and not longer than the run; the controller samples "
                         "at every step unless --controller-periods is given")
    sw.add_argument("--algorithms", default="jacobi",
                    help=f"comma-separated, of: {', '.join(ALGORITHMS)} (default jacobi)")
    sw.add_argument("--controller-periods",
                    help="controller sampling periods [s], comma-separated: an axis beside "
                         "the step (the controller samples every m-th step; a pair whose "
                         "period is no whole multiple of the step is left out, with a note); "
                         "default: the controller samples at every step")
    sw.add_argument("--reference", action="store_true",
                    help="add, per controller period, the monolithic reference (the closed "
                         "loop as one ODE, controller sampled at that period): the "
                         "configuration monolithic/controller-period, the controller's own "
                         "limit")
    sw.add_argument("--margin-at", type=option_float, metavar="SECONDS",
                    help="the stability margin's first window starts this long after the "
                         "start (default 0.05 s: after the start-up); windows tile the run "
                         "to its end and the least margin counts")
    sw.add_argument("--margin-window", type=option_float, metavar="SECONDS",
                    help="length of each margin window (default 0.01 s, or 20 of the "
                         "longest step); at least 20 steps")
    sw.add_argument("--margin-perturbation", type=option_float, metavar="REL",
                    help="relative size of the margin's kick to every exchanged signal "
                         "(default 1e-8; at most 1e-3)")
    sw.add_argument("--no-margin", action="store_true",
                    help="no stability margin per run (about 3-10x cheaper a run): the "
                         "maximum stable step from the thresholds' bisection alone")
    sw.add_argument("--margin-tol", type=option_float, default=0.02,
                    help="relative width to which the margin's root (the maximum stable "
                         "step) is refined (default 0.02)")
    sw.add_argument("--couplings", default="zoh",
                    help="comma-separated: zoh, extrapolate, input-derivatives (default zoh); "
                         "other than zoh needs jacobi: the grid leaves out such a pair with "
                         "another algorithm, and says so")
    sw.add_argument("--param", action="append", metavar="NAME=V1,V2",
                    help="an axis over a start value (instance.variable or a system "
                         "input/parameter connector) or controller.PARAM; names and types "
                         "are checked against the scenario; repeatable, once per name")
    sw.add_argument("--controller", action="append",
                    help="an axis over controllers by name (default: the scenario's); a "
                         "controller other than the scenario's starts from its defaults; "
                         "repeatable")
    sw.add_argument("--repeat", type=option_int, default=1,
                    help="runs of every configuration and step, 1 to 1000 (default 1), for "
                         "wall-time statistics")
    sw.add_argument("--stop-time", type=option_float,
                    help="stop time [s] of every run (default: the scenario's); finite, after "
                         "the start time")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running Dask scheduler "
                                           "(SCHEME://HOST:PORT, e.g. tcp://127.0.0.1:8786)")
    where.add_argument("--workers", type=option_int, help="workers of the embedded LocalCluster, "
                                                   "1 to 4 per core (default: the cores)")
    sw.add_argument("--step-timeout", type=option_float, default=None, metavar="SECONDS",
                    help="a run that makes no progress for this long is stopped, a failed "
                         "row (default 120; 0: never); see docs/failures.md")
    sw.add_argument("--scheduler-timeout", type=option_float, default=5.0, metavar="SECONDS",
                    help="how long to wait for --scheduler to answer and to have a worker "
                         "(default 5 s)")
    sw.add_argument("--output-dir", required=True,
                    help="folder of runs.csv, max_stable_step.csv/json and the plots; a sweep "
                         "into a folder holding runs.csv resumes it")
    sw.add_argument("--bisect-tol", type=option_float, default=None,
                    help="relative tolerance of the maximum stable step, at least 1e-5 "
                         "(default 0.1); at most 40 bisection rounds")
    sw.add_argument("--no-bisect", action="store_true",
                    help="report the bracket of the grid alone, no bisection runs")
    sw.add_argument("--stable-task-error-mm", type=option_float, default=200.0,
                    help="a stable run's maximum task error is at most this (default 200 mm)")
    sw.add_argument("--stable-voltage-V", type=option_float, default=200.0,
                    help="a stable run's largest |voltage| is at most this (default 200 V)")
    sw.add_argument("--stable-current-error-A", type=option_float, default=1.0,
                    help="a stable run's current error after the first 50 ms is at most this "
                         "(default 1 A)")
    sw.set_defaults(func=_sweep)
