"""robocosim run: one scenario (or an SSP system open loop), its results kept whatever stops it."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from ..common.errors import RobocosimError, ScenarioError
from ..common.typed_text import option_float, option_int
from .common import (
    EXIT_STOPPED,
    EXIT_UNSTABLE,
    load_target,
    terminate_as_exit,
)

log = logging.getLogger("robocosim")


def _claim_output_dir(args, scenario):
    """(folder, its lock): --output-dir (refused if it holds a run, unless --overwrite), or
    out/<name>, out/<name>-2, ...: a default never overwrites an earlier run."""
    from ..outputs.run_folder import claim_default_folder, claim_folder, output_folder

    if args.output_dir is not None:
        out = output_folder(args.output_dir)
        return out, claim_folder(out, args.overwrite)
    return claim_default_folder(Path("out") / scenario.name)


def _forget_refused_folder(out: Path) -> None:
    """A folder left empty (its lock file is gone with the lock) is removed."""
    try:
        out.rmdir()  # only an empty folder
    except OSError:
        pass


def prepare_scenario(args):
    """The scenario a run takes from its options (``robocosim run`` and ``robocosim.run``
    alike): times, step, algorithm, controller period, --set, record_every applied and
    checked, every mistake refused by name before anything is loaded or written."""
    scenario = load_target(args.scenario)
    original_step = scenario.step_size
    _check_typed_times(args, scenario)
    changes = {"stop_time": args.stop_time, "step_size": args.step_size,
               "algorithm": args.algorithm}
    for key, value in changes.items():
        if value is not None:
            setattr(scenario, key, value)
    if args.step_size is not None and scenario.controller_period is not None \
            and args.controller_period is None:
        if scenario.controller_period != original_step:  # it samples every n-th step
            raise ScenarioError(
                f"--step-size {args.step_size:g}: {scenario.path or 'the scenario'}'s "
                f"controller samples every {scenario.controller_period:g} s, not at its step "
                f"({original_step:g} s); give --controller-period too")
        scenario.controller_period = args.step_size  # at the step: it follows the new step
    if args.controller_period is not None:
        if not scenario.controller:
            raise ScenarioError(f"--controller-period: {scenario.path or 'the scenario'} has "
                                "no Python controller (a controller FMU samples at its own "
                                "`period` parameter: --set controller.period=...)")
        scenario.controller_period = args.controller_period
    scenario.apply_overrides(args.set or [])
    if args.record_every is not None:
        if args.record_every < 1:
            raise RobocosimError(f"--record-every {args.record_every}: record every n-th "
                                 "step needs a whole number n >= 1")
        scenario.record_every = args.record_every
    scenario.outputs = [*scenario.outputs, *(getattr(args, "record", None) or [])]
    if getattr(args, "strict_units", False):
        scenario.strict_units = True
    if args.format == "npz" and args.reference:
        raise RobocosimError("--format npz with --reference: the reference is written as "
                             "reference.csv beside results.csv; use --format csv")
    scenario.check()  # a stop time or step that nothing gave is refused here, by name
    _check_whole_steps(scenario)
    if args.reference:  # a reference that cannot honour the scenario: refused before the run
        from ..studies.reference import check_reference

        check_reference(scenario)
    return scenario


def _run(args) -> int:
    import signal
    import threading

    scenario = prepare_scenario(args)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminate_as_exit) if main_thread else None
    try:
        out, lock = _claim_output_dir(args, scenario)
        try:
            with lock:
                return _run_supervised(args, scenario, out)
        except (RobocosimError, KeyboardInterrupt):
            _forget_refused_folder(out)  # refused before step 1: leave no empty folder behind
            raise
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


def _run_supervised(args, scenario, out: Path) -> int:
    """_run_in in a child process that this one supervises (run/supervisor.py): an FMU that
    crashes, exits or hangs ends the run, not the command, and every row sent is kept."""
    from ..run import supervisor

    timeout = supervisor.STEP_TIMEOUT if args.step_timeout is None else args.step_timeout
    if not (timeout >= 0 and timeout != float("inf")):
        raise RobocosimError(f"--step-timeout {timeout:g}: seconds >= 0 (0: no timeout)")
    if not supervisor.available():
        return _run_in(args, scenario, out)
    outcome = supervisor.supervise(lambda: _run_in(args, scenario, out), step_timeout=timeout)
    return supervisor.finish(outcome, scenario, out)


def _earlier_run_remover(folder: Path):
    """--overwrite: an observer that removes the earlier run's files when the new run has
    passed every check and is about to step (a refused run leaves them); it sees no step
    (Observer's step_complete: no call at all)."""
    from ..core.observers import Observer
    from ..outputs.run_folder import remove_earlier_run

    class EarlierRunRemover(Observer):
        def simulation_initialized(self, execution, n_steps):
            remove_earlier_run(folder)

    return EarlierRunRemover()


def _check_typed_times(args, scenario) -> None:
    """The times typed on the command line, refused by their option (not blamed on the
    scenario file, which says something else)."""
    import math

    for option, value in (("--step-size", args.step_size),
                          ("--controller-period", args.controller_period)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise RobocosimError(f"{option} {value:g}: must be a finite number > 0 [s]")
    if args.stop_time is not None:
        if not math.isfinite(args.stop_time):
            raise RobocosimError(f"--stop-time {args.stop_time:g}: not a finite time [s]")
        if args.stop_time <= scenario.start_time:
            raise RobocosimError(f"--stop-time {args.stop_time:g}: must be after the start "
                                 f"time, {scenario.start_time:g} s")


def _check_whole_steps(scenario) -> None:
    """A run ends at its stop time exactly: one that is no whole number of steps from the
    start is refused, with the two nearest that are (a study's runs may end at the last
    whole step instead, and record where)."""
    import math

    t0, t1, h = scenario.start_time, scenario.stop_time, scenario.step_size
    n = (t1 - t0) / h
    if n < 1:  # no step at all: the run's own check says so, naming the step
        return
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        below, above = t0 + math.floor(n) * h, t0 + math.ceil(n) * h
        raise ScenarioError(
            f"{scenario.path or 'the run'}: stop time {t1:g} s is not a whole number of "
            f"{h:g} s steps from {t0:g} s ({n:.6g} steps): give {below:.10g} s or "
            f"{above:.10g} s (--stop-time), or a step that divides the run")


def _run_in(args, scenario, out: Path) -> int:
    from ..core.observers import ProgressBar, TimeSeriesRecorder
    from ..outputs.run_files import NPZ_ROWS, RunFilesWriter
    from ..outputs.summary import print_header, print_summary
    from ..run.execution import run_scenario

    # results.npz is written from memory at the end; its rows are streamed all the same
    # (NPZ_ROWS), so that a run killed by its FMU keeps them
    npz = args.format == "npz"
    recorder = TimeSeriesRecorder(scenario.record_every,
                                  stream_to=out / (NPZ_ROWS if npz else "results.csv"),
                                  keep=True if (args.reference or npz) else None)
    writer = RunFilesWriter(out, plots=not args.no_plots, result_format=args.format)
    observers = [recorder, writer]
    if args.overwrite:  # first: the earlier run's files go once this one is set up
        observers.insert(0, _earlier_run_remover(out))
    if args.progress or (args.progress is None and sys.stderr.isatty()):
        observers.append(ProgressBar())
    print_header(scenario)  # what runs, before it runs
    try:
        result = run_scenario(scenario, observers, logging_on=not args.no_fmu_logging,
                              stepper=args.stepper)
    except KeyboardInterrupt:  # a second Ctrl-C: out at once, but run.json says so
        if writer.metadata is not None:
            from ..common.jsonio import write_json

            write_json(out / "run.json", {
                **writer.metadata, "completed": False,
                "stop_reason": "interrupted by a second Ctrl-C: the run's end and its "
                               "metrics were not recorded; results.csv holds the rows "
                               "written until then"})
        raise
    if npz and (out / "results.npz").is_file():  # the rows are in results.npz now
        (out / NPZ_ROWS).unlink(missing_ok=True)
    if writer.failure is not None:  # a full disk: the run's files could not be written
        if writer.metrics is not None:  # the numbers all the same, on the screen
            print_summary(result, writer.metrics, writer.files)
        why = "" if result.stop_reason in writer.failure or result.completed else \
            f" ({result.stop_reason})"
        print(f"robocosim: run stopped: {writer.failure}; the run reached "
              f"t = {result.stop_time_reached:.6g} s{why}; what was written is in {out}",
              file=sys.stderr)
        return EXIT_STOPPED
    metrics = dict(writer.metrics)  # as written to metrics.json
    if args.reference:
        metrics = _add_reference(scenario, result, out, metrics, writer)
    metrics, signum = _add_verdict(scenario, result, out, metrics, margin=not args.no_margin)
    print_summary(result, metrics, writer.files)
    if signum is not None:  # the run is whole; its margin, if asked for, not measured
        from ..common.interrupts import NAMES

        why = str(metrics.get("margin_error", ""))
        why = (why.removeprefix("no margin: ") if why.startswith("no margin: interrupted")
               else f"interrupted by {NAMES.get(signum, signum)} as the run ended")
        print(f"robocosim: {why}: the run's files in {out} are whole", file=sys.stderr)
        return 128 + int(signum)
    if not result.completed:
        kept = (f"metrics.json covers the run up to t = {result.stop_time_reached:.6g} s"
                if recorder.write_failure else  # results.csv ends where the file failed
                f"results up to t = {result.stop_time_reached:.6g} s kept in {out}")
        print(f"robocosim: run stopped: {result.stop_reason}; {kept}", file=sys.stderr)
        return 128 + result.interrupted if result.interrupted else EXIT_STOPPED
    if args.fail_unstable and metrics.get("stable") is not True:
        print(f"robocosim: --fail-unstable: {metrics.get('stability_reason')}",
              file=sys.stderr)
        return EXIT_UNSTABLE
    return 0


def _add_verdict(scenario, result, out, metrics, margin=True):
    """The run's one stability verdict (outputs/verdict.py): its margin at the sweep's
    default settings where the run completed and is long enough (the run again, branched
    window by window on the Python stepper), then the thresholds and the margin judged;
    written into `out`/metrics.json (none: the Python API's run in memory)."""
    from ..common.jsonio import write_json
    from ..outputs.verdict import judge

    # a stop request that came with the last step: the run is whole, the margin not begun
    signum = getattr(result, "stop_request", None) if result.completed else None
    if not margin:
        metrics.update(stability_margin=None, margin_at=None,
                       margin_error="no margin: --no-margin")
    elif result.completed and signum is not None:
        from ..common.interrupts import NAMES

        metrics.update(stability_margin=None, margin_at=None,
                       margin_error=f"no margin: interrupted by {NAMES.get(signum, signum)} "
                                    "as the run ended, before the stability margin was "
                                    "measured")
    elif result.completed:
        from ..common.interrupts import StopRequests
        from ..studies.margin import MarginInterrupted
        from ..studies.sweep import margin_of_run

        if sys.stderr.isatty():
            print("measuring the stability margin (--no-margin skips it) ...",
                  file=sys.stderr, flush=True)
        with StopRequests() as stop:  # a stop request ends the margin, not the files
            try:
                metrics.update(margin_of_run(scenario, stop))
            except MarginInterrupted as err:  # no margin from the windows done so far
                metrics.update(stability_margin=None, margin_at=None,
                               margin_error=f"no margin: {err} while the stability margin "
                                            "was measured")
        signum = stop.signum
    verdict = judge(metrics)
    metrics.update(verdict.as_dict())
    if out is not None:
        write_json(out / "metrics.json", metrics)
    return metrics, signum


def _add_reference(scenario, result, out, metrics, writer):
    """Run the monolithic reference; write reference.csv and cosim_error_mm."""
    from ..common.jsonio import write_json
    from ..outputs.run_files import write_csv
    from ..studies.reference import cosim_error_mm, run_reference

    # the plant the co-simulation ran: every start value it set (the SSD's bindings, the
    # controller's initial state, the scenario's), typed, in the order they were applied
    same_plant = scenario.copy(start_values=dict(result.start_values),
                               initial_from_controller=False)
    try:
        reference = run_reference(same_plant)
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C, SIGTERM: metrics.json says so
        metrics["cosim_error_mm"] = None
        metrics["reference_note"] = ("the monolithic reference (--reference) was "
                                     "interrupted: not computed")
        write_json(out / "metrics.json", metrics)
        print("robocosim: --reference interrupted: the co-simulation's files are whole, "
              "metrics.json has no cosim_error_mm", file=sys.stderr)
        raise
    write_csv(out / "reference.csv", reference)
    metrics["cosim_error_mm"] = cosim_error_mm(result.results, reference)
    write_json(out / "metrics.json", metrics)
    writer.files.append(out / "reference.csv")
    return metrics


def add_parser(sub, common, command) -> None:
    from ..system.scenario import ALGORITHMS  # jacobi, gauss-seidel, ecco, ...

    r = command("run", "run a scenario (TOML)",
                "Run a scenario: load its system's FMUs, co-simulate from start_time to "
                "stop_time, and write results.csv (as the run goes), metrics.json, run.json "
                "and plots into the output folder, which the run locks while it runs. "
                "Ctrl-C or SIGTERM stops the run between two steps and keeps its results.")
    r.add_argument("scenario", type=Path,
                   help="the scenario file (.toml), or an SSP system (.ssd, .ssp or a folder "
                        "holding SystemStructure.ssd) run open loop on its own")
    r.add_argument("--stop-time", type=option_float,
                   help="end of the run [s] (default: the scenario's)")
    r.add_argument("--step-size", type=option_float, help="communication step [s]")
    r.add_argument("--controller-period", type=option_float,
                   help="controller sample period [s] (default: follows --step-size)")
    r.add_argument("--algorithm", choices=list(ALGORITHMS),
                   help="master algorithm (default: the scenario's)")
    r.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="start value (instance.variable or system parameter) or "
                        "controller.parameter; repeatable")
    r.add_argument("--output-dir", type=Path,
                   help="default: out/<scenario name> (out/<name>-2 ... if that holds a run); "
                        "a folder given here that holds a run is refused unless --overwrite")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the earlier run in --output-dir (its files are removed first)")
    r.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    r.add_argument("--record-every", type=option_int, metavar="N",
                   help="record every N-th communication step (default: the scenario's "
                        "[output] record_every, else 1); maxima between two are missed")
    r.add_argument("--record", action="append", metavar="PATTERN",
                   help="record this system connector or component variable (instance."
                        "variable; * and ? match, e.g. 'motor.*', '*.tau*'); repeatable; "
                        "default: the system's connectors, or every component output of a "
                        "system without output connectors")
    r.add_argument("--strict-units", action="store_true",
                   help="refuse a connection between a connector with a unit and one "
                        "without (default: passed unconverted, with a warning)")
    r.add_argument("--format", choices=["csv", "npz"], default="csv",
                   help="result file: results.csv (default, streamed as the run goes) or "
                        "results.npz (NumPy arrays by column name, written at the end; the "
                        "recording must fit in memory)")
    r.add_argument("--stepper", choices=["auto", "native", "python"], default="auto",
                   help="native: the exchange loop in C (default when a C compiler is "
                        "present); python: the pure-Python stepper; results are identical")
    r.add_argument("--reference", action="store_true",
                   help="also integrate the same closed loop monolithically (scipy) and "
                        "report cosim_error_mm")
    r.add_argument("--progress", action="store_true", default=None,
                   help="draw a progress bar on stderr (default: when stderr is a terminal)")
    r.add_argument("--step-timeout", type=option_float, default=None, metavar="SECONDS",
                   help="end the run if it makes no progress (an FMU call that does not "
                        "return) for this long (default 120; 0: never); see docs/failures.md")
    r.add_argument("--no-margin", action="store_true",
                   help="skip the stability margin (the run again, kicked window by window); "
                        "the verdict is then the thresholds' alone")
    r.add_argument("--fail-unstable", action="store_true",
                   help="exit 3 when the run completes but is not judged stable")
    r.add_argument("--no-fmu-logging", action="store_true",
                   help="instantiate the FMUs with logging off (their errors may go unsaid)")
    r.set_defaults(func=_run)
