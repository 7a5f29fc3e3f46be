"""robocosim build: the FMUs from fmus/ and the native stepper."""

from __future__ import annotations

import logging
from pathlib import Path

from ..common.errors import RobocosimError

log = logging.getLogger("robocosim")


def _build(args) -> int:
    from robocosim.fmus.build import BuildError, build_all

    from ..core.native import build_with_reason

    try:
        build_all(args.out, force=args.force, log=lambda m: print(m), sources=args.sources)
    except BuildError as err:
        raise RobocosimError(str(err)) from err  # -v shows the chain
    lib, why = build_with_reason(force=args.force)
    print(f"native stepper: {lib}" if lib else
          f"native stepper: not built: {why}; the Python stepper will be used")
    from ..core.native import build_loop

    loop, why = build_loop(force=args.force)
    print(f"controller loop: {loop}" if loop else
          f"controller loop: not built: {why}; the Python loop will be used")
    return 0


def add_parser(sub, common, command) -> None:
    b = command("build", "build the FMUs from fmus/ and validate them",
                "Build the FMUs of fmus/ (pythonfmu, and the C vendor FMU with gcc) into "
                "fmus/build/, validate them, and compile the native stepper.",
                "exit codes: 0 built, 2 a build failed (one line says which)")
    b.add_argument("--out", type=Path, default=None, help="output folder (default fmus/build)")
    b.add_argument("--sources", type=Path, default=None,
                   help="folder of FMU sources laid out as fmus/ (default: robocosim's fmus/)")
    b.add_argument("--force", action="store_true", help="rebuild even when up to date")
    b.set_defaults(func=_build)
