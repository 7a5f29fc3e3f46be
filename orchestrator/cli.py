"""The ``robocosim`` command line, shaped like fmpy's and cosim-cli's.

    robocosim build [--out DIR] [--sources DIR] [--force]
    robocosim run SCENARIO [--stop-time T] [--step-size H] [--algorithm A]
                  [--set NAME=VALUE ...] [--output-dir DIR [--overwrite]] [--no-plots]
    robocosim info FILE            (FMU, .ssd, .ssp or system folder)
    robocosim validate FILE        (exit code = number of problems)

A user mistake ends with one line on stderr and exit code 2; ``-v`` (before or
after the subcommand) adds the traceback. A run that stops early exits 1, one
stopped by Ctrl-C 130 and by SIGTERM 143, its results kept (EXIT_CODES).
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
import textwrap
from pathlib import Path

from robocosim import __version__

from .errors import RobocosimError, ScenarioError
from .typed_text import option_float, option_int

log = logging.getLogger("robocosim")

EXIT_STOPPED, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_SIGTERM = 1, 2, 130, 143
EXIT_SIGTERM_SAID = -143  # internal: SIGTERM, and the subcommand has said so already

EXIT_CODES = """exit codes:
  0    done
  1    the run stopped early (an FMU error, a non-finite value, a controller that
       raised); everything recorded up to then is kept
  2    a mistake in the command, the scenario or a file (one line names it)
  130  interrupted by Ctrl-C (a run keeps its results up to then)
  143  ended by SIGTERM (a run keeps its results up to then)"""


def _build(args) -> int:
    from robocosim.fmus.build import BuildError, build_all

    from .native import build_with_reason

    try:
        build_all(args.out, force=args.force, log=lambda m: print(m), sources=args.sources)
    except BuildError as err:
        raise RobocosimError(str(err)) from err  # -v shows the chain
    lib, why = build_with_reason(force=args.force)
    print(f"native stepper: {lib}" if lib else
          f"native stepper: not built: {why}; the Python stepper will be used")
    from .native import build_loop

    loop, why = build_loop(force=args.force)
    print(f"controller loop: {loop}" if loop else
          f"controller loop: not built: {why}; the Python loop will be used")
    return 0


def _claim_output_dir(args, scenario):
    """(folder, its lock): --output-dir (refused if it holds a run, unless --overwrite), or
    out/<name>, out/<name>-2, ...: a default never overwrites an earlier run."""
    from .run_folder import claim_default_folder, claim_folder, output_folder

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


def _terminate_as_exit(signum, frame):
    raise SystemExit(EXIT_SIGTERM)  # finally blocks run: locks released, files closed


def _load(path: Path):
    """A scenario file, or an SSP system (folder, .ssd, .ssp) run open loop on its own."""
    from .scenario import load_scenario, scenario_from_system

    p = Path(path)
    if p.is_dir() or p.suffix.lower() in (".ssd", ".ssp"):
        return scenario_from_system(p)
    if p.suffix.lower() == ".fmu":
        raise RobocosimError(f"{p}: an FMU; run takes a scenario (.toml) or an SSP system "
                             "(.ssd, .ssp or a folder) that uses it")
    if p.is_file() and p.suffix.lower() != ".toml":  # a results.csv, a metrics.json, ...
        raise RobocosimError(f"{p}: a {p.suffix or 'suffix-less'} file; run and check take a "
                             "scenario (.toml) or an SSP system (.ssd, .ssp or a folder)")
    return load_scenario(p)


def _run(args) -> int:
    import signal
    import threading

    scenario = _load(args.scenario)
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
    if args.format == "npz" and args.reference:
        raise RobocosimError("--format npz with --reference: the reference is written as "
                             "reference.csv beside results.csv; use --format csv")
    scenario.check()  # a stop time or step that nothing gave is refused here, by name
    _check_whole_steps(scenario)
    if args.reference:  # a reference that cannot honour the scenario: refused before the run
        from .studies.reference import check_reference

        check_reference(scenario)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate_as_exit) if main_thread else None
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
    """_run_in in a child process that this one supervises (supervisor.py): an FMU that
    crashes, exits or hangs ends the run, not the command, and every row sent is kept."""
    from . import supervisor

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
    from .observers import Observer
    from .run_folder import remove_earlier_run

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
    from .execution import run_scenario
    from .observers import ProgressBar, RunFilesWriter, TimeSeriesRecorder
    from .summary import print_summary

    npz = args.format == "npz"  # results.npz from memory at the end: nothing streamed
    recorder = TimeSeriesRecorder(scenario.record_every,
                                  stream_to=None if npz else out / "results.csv",
                                  keep=True if (args.reference or npz) else None)
    writer = RunFilesWriter(out, plots=not args.no_plots, result_format=args.format)
    observers = [recorder, writer]
    if args.overwrite:  # first: the earlier run's files go once this one is set up
        observers.insert(0, _earlier_run_remover(out))
    if args.progress or (args.progress is None and sys.stderr.isatty()):
        observers.append(ProgressBar())
    try:
        result = run_scenario(scenario, observers, logging_on=not args.no_fmu_logging,
                              stepper=args.stepper)
    except KeyboardInterrupt:  # a second Ctrl-C: out at once, but run.json says so
        if writer.metadata is not None:
            from .jsonio import write_json

            write_json(out / "run.json", {
                **writer.metadata, "completed": False,
                "stop_reason": "interrupted by a second Ctrl-C: the run's end and its "
                               "metrics were not recorded; results.csv holds the rows "
                               "written until then"})
        raise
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
    print_summary(result, metrics, writer.files)
    if not result.completed:
        kept = (f"metrics.json covers the run up to t = {result.stop_time_reached:.6g} s"
                if recorder.write_failure else  # results.csv ends where the file failed
                f"results up to t = {result.stop_time_reached:.6g} s kept in {out}")
        print(f"robocosim: run stopped: {result.stop_reason}; {kept}", file=sys.stderr)
        return 128 + result.interrupted if result.interrupted else EXIT_STOPPED
    return 0


def _add_reference(scenario, result, out, metrics, writer):
    """Run the monolithic reference; write reference.csv and cosim_error_mm."""
    from .jsonio import write_json
    from .outputs import write_csv
    from .studies.reference import cosim_error_mm, run_reference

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


def _info(args) -> int:
    from .info import describe

    print(describe(Path(args.file)))
    return 0


def _validate(args) -> int:
    from .info import validate_file

    problems = validate_file(Path(args.file))
    for p in problems:
        print(p)
    print(f"{args.file}: {len(problems)} problem(s)")
    return min(len(problems), 125)


def _check(args) -> int:
    from .fitting import compatibility_report, fit_system
    from .system import read_system

    scenario = _load(args.scenario)
    system = read_system(scenario.system)
    fit = fit_system(system, scenario.replace, scenario.ports, scenario)
    report, problems = compatibility_report(scenario, system, fit)
    print(report)
    return min(len(problems), 125)


def _sweep(args) -> int:
    from .scenario import ALGORITHMS, COUPLINGS, load_scenario
    from .studies.checks import check_bisect_tol, check_scheduler, check_workers
    from .studies.sweep import (
        Stability,
        SweepPlan,
        parse_floats,
        parse_param_axis,
        prepare,
    )

    # every option is refused here, before a cluster starts or an FMU is loaded
    check_workers(args.workers)
    check_scheduler(args.scheduler, args.scheduler_timeout)
    if args.no_bisect and args.bisect_tol is not None:
        raise RobocosimError("--bisect-tol and --no-bisect contradict each other: give one")
    tol = None if args.no_bisect else (0.1 if args.bisect_tol is None else args.bisect_tol)
    check_bisect_tol(tol)
    stable = Stability(args.stable_task_error_mm, args.stable_voltage_V,
                       args.stable_current_error_A)
    load_scenario(args.scenario)  # a bad scenario is named before anything else of it
    algorithms = list(dict.fromkeys(a.strip() for a in args.algorithms.split(",") if a.strip()))
    couplings = list(dict.fromkeys(c.strip() for c in args.couplings.split(",") if c.strip()))
    for value, allowed, what in ((algorithms, ALGORITHMS, "--algorithms"),
                                 (couplings, COUPLINGS, "--couplings")):
        bad = [v for v in value if v not in allowed]
        if bad:
            raise RobocosimError(f"{what}: {', '.join(bad)} not one of {', '.join(allowed)}")
    from .studies.margin import MarginSettings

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
    from .run_folder import output_folder

    out = output_folder(args.output_dir)
    for note in prepare(plan, out, tol, args.margin_tol):
        print(f"robocosim: note: {note}", file=sys.stderr)
    from .run_folder import claim_study_folder

    with claim_study_folder(out, "sweep") as lock:  # held until the report is written
        return _sweep_in(args, plan, out, stable, tol, lock)


def _sweep_in(args, plan, out, stable, tol, lock) -> int:
    import signal
    import threading

    from .studies.sweep import make_client, run_sweep

    main_thread = threading.current_thread() is threading.main_thread()
    # SIGTERM as an exit, so that the cluster is closed and runs.csv is left whole
    previous = signal.signal(signal.SIGTERM, _terminate_as_exit) if main_thread else None
    try:
        client, cluster = make_client(args.scheduler, args.workers, args.scheduler_timeout)
        from .studies import runner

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
    from .report import try_write_report  # report.html of the sweep (robust, issue 11)
    try_write_report(out, args.scenario)
    if result["runs"] and result["failed"] == result["runs"]:
        print(f"robocosim: every run of the sweep failed ({result['failed']} of "
              f"{result['runs']}); their errors are in {out / 'runs.csv'}", file=sys.stderr)
        return EXIT_STOPPED
    return 0


def _reproduce(args) -> int:
    from .run_folder import claim_study_folder
    from .studies.reproduce import SCENARIO_DIR, load_cases, reproduce

    load_cases(Path(args.scenarios or SCENARIO_DIR))  # a missing case: said before the lock
    with claim_study_folder(Path(args.output_dir), "reproduction"):  # locked while it runs
        return reproduce(Path(args.output_dir), args.scenarios)


SWEEP_DESCRIPTION = """\
Run a grid of runs of SCENARIO over the communication step (and controller
periods, algorithms, couplings, controllers, start values, controller
parameters) on Dask. Each run gets a stability margin (minus the growth rate
of a small kick, > 0 stable); each configuration's maximum stable step is the
margin's root, refined by runs of the margin alone, with the thresholds'
bisection beside it as a second opinion. --reference adds the monolithic loop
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

REPRODUCE_DESCRIPTION = """\
Run the five cases of the paper's Section 5 (the scenarios of scenarios/),
write each run's files, Figures 1-12, and reproduction.md / reproduction.json:
the paper's claims beside ours, with whether each holds."""

REPRODUCE_EXIT_CODES = """\
exit codes:
  0    every claim holds
  1    at least one claim does not hold (reproduction.md says which)
  2    a mistake: a missing or malformed scenario, an unwritable folder
  130  interrupted (Ctrl-C)"""


#: where a parse keeps the single-valued options given so far (removed when it ends)
_GIVEN = "_robocosim_options_given"


class OneLineParser(argparse.ArgumentParser):
    """argparse with a usage mistake as one line (the usage itself is in --help)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def _get_values(self, action, arg_strings):
        action.typed = arg_strings  # the text as typed, for _GivenOnce's message
        return super()._get_values(action, arg_strings)

    def parse_known_args(self, args=None, namespace=None):
        namespace, rest = super().parse_known_args(args, namespace)
        vars(namespace).pop(_GIVEN, None)
        return namespace, rest


class _GivenOnce:
    """A single-valued option given twice is refused, naming both values: argparse would
    keep the last one without a word (`--stop-time 1 --stop-time 2` ran to 2 s)."""

    def __call__(self, parser, namespace, values, option_string=None):
        typed = getattr(self, "typed", None)
        typed = " ".join(typed) if isinstance(typed, list) else values
        given = vars(namespace).setdefault(_GIVEN, {})
        if self.dest in given:
            first_option, first = given[self.dest]
            raise argparse.ArgumentError(
                self, f"given twice ({first_option} {first!s} and {option_string} "
                      f"{typed!s}); give it once")
        given[self.dest] = (option_string, typed)
        super().__call__(parser, namespace, values, option_string)


def refuse_repeated_options(parser: argparse.ArgumentParser) -> None:
    """Every option that takes one value, of `parser` and its subcommands, refuses to be
    given twice (options that append, `--set`, `--param`, ..., are repeatable by design,
    and a flag given twice says the same thing twice)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                refuse_repeated_options(sub)
        elif (type(action) is argparse._StoreAction and action.option_strings
              and action.nargs in (None, "?")):
            action.__class__ = _ONCE


def _value_options(parser: argparse.ArgumentParser) -> set[str]:
    """The option strings, of `parser` and its subcommands, that take a value."""
    out = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                out |= _value_options(sub)
        elif action.option_strings and isinstance(action, (argparse._StoreAction,
                                                           argparse._AppendAction)):
            out.update(action.option_strings)  # (once-only options are _StoreActions too)
    return out


#: a negative number as an option's value: argparse takes "-1e-4" for an option (its own
#: test for negative numbers knows no exponent) and says "expected one argument"
_NEGATIVE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


def join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """`--step-size -1e-4` as `--step-size=-1e-4`, so that the value is read (and refused
    by the option's own check, naming it) instead of taken for an unknown option."""
    takes = _value_options(parser)
    out, i = [], 0
    while i < len(argv):
        token = argv[i]
        if token in takes and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def make_parser() -> argparse.ArgumentParser:
    raw = argparse.RawDescriptionHelpFormatter
    p = OneLineParser(prog="robocosim", formatter_class=raw, epilog=EXIT_CODES,
                                description=(
        "FMI co-simulation of electrically driven robot arms under robust task-space "
        "voltage control"))
    p.add_argument("--version", action="version", version=f"robocosim {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging and tracebacks")
    p.add_argument("--log-level", default=None, help="logging level (default WARNING)",
                   choices=["DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"])
    # -v after the subcommand too; SUPPRESS keeps a -v given before it
    common = OneLineParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                        help="debug logging and tracebacks")
    sub = p.add_subparsers(dest="command", required=True)

    def command(name, summary, description, exits=EXIT_CODES):
        return sub.add_parser(name, help=summary, parents=[common], formatter_class=raw,
                              description=textwrap.fill(description, 79), epilog=exits)

    b = command("build", "build the FMUs from fmus/ and validate them",
                "Build the FMUs of fmus/ (pythonfmu, and the C vendor FMU with gcc) into "
                "fmus/build/, validate them, and compile the native stepper.",
                "exit codes: 0 built, 2 a build failed (one line says which)")
    b.add_argument("--out", type=Path, default=None, help="output folder (default fmus/build)")
    b.add_argument("--sources", type=Path, default=None,
                   help="folder of FMU sources laid out as fmus/ (default: robocosim's fmus/)")
    b.add_argument("--force", action="store_true", help="rebuild even when up to date")
    b.set_defaults(func=_build)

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
    from .scenario import ALGORITHMS  # jacobi, gauss-seidel, ecco, ...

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
    r.add_argument("--no-fmu-logging", action="store_true",
                   help="instantiate the FMUs with logging off (their errors may go unsaid)")
    r.set_defaults(func=_run)

    i = command("info", "describe an FMU or an SSP system",
                "Describe an FMU (variables, units, capabilities) or an SSP system "
                "(.ssd, .ssp or a folder: components, connectors, connections).",
                "exit codes: 0 described, 2 the file cannot be read (one line says why)")
    i.add_argument("file", help="an .fmu, .ssd, .ssp or system folder")
    i.set_defaults(func=_info)

    v = command("validate", "check an FMU or SSP system; exit code = problems",
                "Check an FMU or SSP system and list its problems.",
                "exit codes: the number of problems (0: none; at most 125)")
    v.add_argument("file", help="an .fmu, .ssd, .ssp or system folder")
    v.set_defaults(func=_validate)

    sw = sub.add_parser("sweep", parents=[common],
                        help="a grid of runs over the communication step (and more) "
                             "on Dask, with the maximum stable step",
                        description=SWEEP_DESCRIPTION, epilog=SWEEP_EXIT_CODES,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    sw.add_argument("scenario", type=Path, help="the scenario (TOML) every run starts from")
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

    c = command("check", "compatibility report of a scenario's FMUs, before a run "
                         "(exit code = number of problems)",
                "Report, before anything runs, whether a scenario's FMUs (after [replace] "
                "and [ports]) fit its system: every port, unit conversion and capability.",
                "exit codes: the number of problems found (0: it fits; at most 125); a "
                "scenario that cannot be read\nalso exits 2, with one line on stderr")
    c.add_argument("scenario", type=Path, help="the scenario file (.toml)")
    c.set_defaults(func=_check)

    from .report import add_parser as add_report  # issue 11: robustness and report
    from .studies.robustness_cli import add_parser as add_robustness
    add_robustness(sub, common)
    add_report(sub, common)

    rp = sub.add_parser("reproduce", parents=[common],
                        help="run every case of the paper's Section 5",
                        description=REPRODUCE_DESCRIPTION, epilog=REPRODUCE_EXIT_CODES,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    rp.add_argument("--output-dir", default="out/reproduction",
                    help="folder of the runs, figures and reproduction.md/json "
                         "(default out/reproduction)")
    rp.add_argument("--scenarios", type=Path, default=None,
                    help="folder with the five scenario files (default: scenarios/)")
    rp.set_defaults(func=_reproduce)
    refuse_repeated_options(p)
    return p


_ONCE = type("GivenOnceStore", (_GivenOnce, argparse._StoreAction), {})


def main(argv=None) -> int:
    import faulthandler

    if not faulthandler.is_enabled():  # an FMU that crashes the process: say where
        faulthandler.enable()
    parser = make_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(join_negative_values(parser, argv))
    level = "DEBUG" if args.verbose else (args.log_level or "WARNING")
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except RobocosimError as err:
        if args.verbose:
            log.exception("failed")
        print(f"robocosim: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except OSError as err:  # a file that cannot be written, a scheduler that does not answer
        if args.verbose:
            log.exception("failed")
        where = f"{err.filename}: " if getattr(err, "filename", None) else ""
        print(f"robocosim: error: {where}{err.strerror or err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("robocosim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as done:
        if done.code == EXIT_SIGTERM_SAID:
            raise SystemExit(EXIT_SIGTERM) from None
        if done.code == EXIT_SIGTERM:
            print("robocosim: ended by SIGTERM", file=sys.stderr)
        raise


def console_main() -> int:
    """The ``robocosim`` command: :func:`main`, then the objects it made are frozen out of
    the collector (gc.freeze), so the interpreter's collections at exit do not walk them
    again: 30 ms of a 0.5 s run. Exit stays the normal one (atexit hooks, finalisers, the
    pythonfmu finaliser, files closed). Not in main(), which scripts and tests call in a
    process that goes on."""
    import gc

    code = main()
    gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(console_main())
