"""robocosim info, validate and check: what an FMU or system is, its problems, and whether
a scenario fits.
"""

from __future__ import annotations

import logging
from pathlib import Path

from .common import (
    load_target,
)

log = logging.getLogger("robocosim")


def _info(args) -> int:
    from ..system.info import describe

    print(describe(Path(args.file)))
    return 0


def _validate(args) -> int:
    from ..system.info import validate_file

    problems = validate_file(Path(args.file))
    for p in problems:
        print(p)
    print(f"{args.file}: {len(problems)} problem(s)")
    return min(len(problems), 125)


def _check(args) -> int:
    from ..system.fitting import compatibility_report, fit_system
    from ..system.ssd import read_system

    scenario = load_target(args.scenario)
    if args.strict_units:
        scenario.strict_units = True
    system = read_system(scenario.system)
    fit = fit_system(system, scenario.replace, scenario.ports, scenario)
    report, problems = compatibility_report(scenario, system, fit)
    timed = scenario.stop_time is not None and scenario.step_size is not None
    if not problems and timed:  # what only the run's set-up finds (an SSD without times:
        # the run's command line gives them, so its set-up is not tried here)
        why = _whole_steps_problem(scenario) or _set_up_problem(scenario, fit)
        if why is not None:
            problems = [why]
            report = report.rsplit("\n", 1)[0] + f"\nproblem: {why}\n1 problem(s)"
    print(report)
    return min(len(problems), 125)


def _whole_steps_problem(scenario) -> str | None:
    """`run` refuses a stop time that is not a whole number of steps; so does check."""
    from ..common.errors import RobocosimError
    from .run import _check_whole_steps

    try:
        _check_whole_steps(scenario)
    except RobocosimError as err:
        return str(err)
    return None


def _set_up_problem(scenario, fit) -> str | None:
    """The run's own set-up, up to its first step, then undone (the FMUs instantiated and
    initialised, the controller made, the power bonds, the plant's quantities and the
    path checked): why a run would refuse the scenario, or None. `check` then says no
    less than `run` does (a power bond over a deleted connection, a component renamed)."""
    from ..common.errors import RobocosimError
    from ..run.execution import Execution

    ex = None
    try:
        ex = Execution(scenario, (), logging_on=False, stepper="python", fit=fit)
        ex._set_up(ex._count_steps())
    except RobocosimError as err:
        return str(err)
    finally:
        if ex is not None:
            ex._free()
    return None


def add_parser(sub, common, command) -> None:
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
    c = command("check", "compatibility report of a scenario's FMUs, before a run "
                         "(exit code = number of problems)",
                "Report, before anything runs, whether a scenario's FMUs (after [replace] "
                "and [ports]) fit its system: every port, unit conversion and capability.",
                "exit codes: the number of problems found (0: it fits; at most 125); a "
                "scenario that cannot be read\nalso exits 2, with one line on stderr")
    c.add_argument("scenario", type=Path, help="the scenario file (.toml)")
    c.add_argument("--strict-units", action="store_true",
                   help="count a connection with a unit on one side only as a problem "
                        "(default: a warning)")
    c.set_defaults(func=_check)
