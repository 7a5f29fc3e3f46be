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
import sys
import textwrap

from robocosim import __version__

from ..common.errors import RobocosimError
from . import build, examples, inspect, plot, report, reproduce, robustness, run, sweep
from .common import (
    EXIT_CODES,
    EXIT_INTERRUPTED,
    EXIT_SIGTERM,
    EXIT_SIGTERM_SAID,
    EXIT_USAGE,
    OneLineParser,
    join_negative_values,
    refuse_repeated_options,
)

log = logging.getLogger("robocosim")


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

    build.add_parser(sub, common, command)


    run.add_parser(sub, common, command)


    inspect.add_parser(sub, common, command)



    sweep.add_parser(sub, common, command)



    robustness.add_parser(sub, common)
    report.add_parser(sub, common)
    plot.add_parser(sub, common)

    reproduce.add_parser(sub, common, command)
    examples.add_parser(sub, common)
    refuse_repeated_options(p)
    return p


def main(argv=None) -> int:
    import faulthandler

    if not faulthandler.is_enabled():  # an FMU that crashes the process: say where
        faulthandler.enable()
    for stream in (sys.stdout, sys.stderr):  # a path the terminal cannot show, escaped
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError):  # not a TextIOWrapper (a test's capture)
            pass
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
