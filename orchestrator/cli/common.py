"""What every subcommand shares: exit codes, the one-line parser, options given once,
negative values, the SIGTERM exit.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from ..common.errors import RobocosimError

EXIT_STOPPED, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_SIGTERM = 1, 2, 130, 143
EXIT_UNSTABLE = 3  # run --fail-unstable: the run completed, its verdict is not "stable"


EXIT_SIGTERM_SAID = -143  # internal: SIGTERM, and the subcommand has said so already


EXIT_CODES = """exit codes:
  0    done
  1    the run stopped early (an FMU error, a non-finite value, a controller that
       raised); everything recorded up to then is kept
  2    a mistake in the command, the scenario or a file (one line names it)
  3    run --fail-unstable: the run completed but is not judged stable (UNSTABLE, or
       too short to judge); without --fail-unstable such a run exits 0
  130  interrupted by Ctrl-C (a run keeps its results up to then)
  143  ended by SIGTERM (a run keeps its results up to then)"""


def terminate_as_exit(signum, frame):
    raise SystemExit(EXIT_SIGTERM)  # finally blocks run: locks released, files closed


def load_target(path: Path):
    """A scenario file, or an SSP system (folder, .ssd, .ssp) run open loop on its own."""
    from ..system.scenario import load_scenario, scenario_from_system

    p = Path(path)
    if p.is_dir() or p.suffix.lower() in (".ssd", ".ssp"):
        return scenario_from_system(p)
    if p.suffix.lower() == ".fmu":
        raise RobocosimError(f"{p}: an FMU; run and check take a scenario (.toml) or an "
                             "SSP system (.ssd, .ssp or a folder) that uses it (info and "
                             "validate take an FMU)")
    if p.is_file() and p.suffix.lower() != ".toml":  # a results.csv, a metrics.json, ...
        raise RobocosimError(f"{p}: a {p.suffix or 'suffix-less'} file; run and check take a "
                             "scenario (.toml) or an SSP system (.ssd, .ssp or a folder)")
    return load_scenario(p)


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


_ONCE = type("GivenOnceStore", (_GivenOnce, argparse._StoreAction), {})
