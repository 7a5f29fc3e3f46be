"""`robocosim examples`: the shipped scenarios, and an editable copy of them.

The scenarios and their SSP systems ship inside robocosim (``robocosim/scenarios``); a
bare name runs one (``robocosim run sim2_task_space``). ``--copy DIR`` writes them,
with the FMU sources and ``examples/`` (a plant and a controller of one's own), into
DIR laid out as a checkout (``DIR/scenarios``, ``DIR/fmus``, ``DIR/examples``), so the
copied SSDs name their FMUs in ``DIR/fmus/build``: the copy's own, built from the
copy's sources by the command it prints. A copy never writes over a file that is there.
"""

from __future__ import annotations

import argparse
import shutil
import tomllib
from pathlib import Path

from ..common.errors import RobocosimError
from ..common.locations import root, scenarios_dir

#: files of fmus/ that are the build's own (always robocosim's: fmus/build.py), not sources
BUILD_TOOL_FILES = {"__init__.py", "build.py", "cfmu.py", "units.py"}

DESCRIPTION = """\
List the scenarios that ship with robocosim (run one by its bare name:
robocosim run sim2_task_space), or with --copy DIR write an editable copy:
DIR/scenarios (the scenarios and their SSP systems), DIR/fmus (the FMU
sources) and DIR/examples (a plant and a controller of one's own). The
copied SSDs name their FMUs in DIR/fmus/build, built from the copied
sources with the robocosim build command the copy prints."""


def shipped() -> list[tuple[str, str]]:
    """(name, description) of every shipped scenario."""
    return [(path.stem, _description(path)) for path in sorted(scenarios_dir().glob("*.toml"))]


def _description(path: Path) -> str:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8")).get("description", "")
    except (OSError, tomllib.TOMLDecodeError) as err:
        return f"(unreadable: {err})"


def example_files() -> list[tuple[Path, Path]]:
    """(source, path inside the copy) of every file an editable copy holds."""
    files = [(p, Path("scenarios") / p.relative_to(scenarios_dir()))
             for p in sorted(scenarios_dir().rglob("*"))
             if p.is_file() and (p.suffix in (".toml", ".ssd", ".ssv", ".ssm"))]
    own = root() / "examples"  # a system of one's own: its sources, never what was built
    files += [(p, Path("examples") / p.relative_to(own)) for p in sorted(own.rglob("*"))
              if p.is_file() and "__pycache__" not in p.parts
              and p.suffix in (".py", ".ssd", ".toml", ".md")]
    fmus = root() / "fmus"
    for p in sorted(fmus.rglob("*")):
        rel = p.relative_to(fmus)
        if not p.is_file() or rel.parts[0] in ("build", "__pycache__") \
                or (len(rel.parts) == 1 and p.name in BUILD_TOOL_FILES):
            continue
        if p.suffix in (".py", ".c", ".h", ".xml"):
            files.append((p, Path("fmus") / rel))
    return files


def copy_examples(dest: Path) -> list[Path]:
    """Write the editable copy into `dest`; refused, before anything is written, when a
    file of the copy is there already."""
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise RobocosimError(f"--copy {dest}: is a file, expected a folder")
    files = example_files()
    there = [rel for _, rel in files if (dest / rel).exists()]
    if there:
        raise RobocosimError(f"--copy {dest}: {dest / there[0]} exists"
                             + (f" (and {len(there) - 1} more of the copy's files)"
                                if len(there) > 1 else "")
                             + "; copy into a new or empty folder")
    written = []
    try:
        for src, rel in files:
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dest / rel)
            written.append(dest / rel)
    except OSError as err:
        raise RobocosimError(f"--copy {dest}: cannot write {err.filename}: "
                             f"{err.strerror or err}") from None
    return written


def add_parser(sub, common) -> None:
    p = sub.add_parser("examples", parents=[common], help="list the shipped scenarios, or "
                       "copy them (with the FMU sources) to edit",
                       description=DESCRIPTION,
                       epilog="exit codes: 0 listed or copied, 2 a mistake (one line says "
                              "which)",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--copy", type=Path, metavar="DIR", default=None,
                   help="write an editable copy into DIR (a new or empty folder)")
    p.set_defaults(func=run_examples)


def run_examples(args) -> int:
    if args.copy is None:
        names = shipped()
        width = max(len(n) for n, _ in names)
        print(f"shipped scenarios ({scenarios_dir()}):")
        for name, description in names:
            print(f"  {name:<{width}}  {description}")
        own = sorted((root() / "examples").glob("*/*.toml"))
        if own:
            print("a plant and a controller of one's own (in the copy: examples/):")
            for path in own:
                print(f"  {path.parent.name}/{path.name}  {_description(path)}")
        print("run one: robocosim run NAME; edit them: robocosim examples --copy DIR")
        return 0
    dest = args.copy
    written = copy_examples(dest)
    print(f"copied {len(written)} files into {dest}: scenarios/, fmus/ (the FMU sources) and "
          "examples/ (a system of one's own, its README says how to build its FMU)")
    print(f"its SSDs name their FMUs in {dest / 'fmus' / 'build'}; build them with:\n"
          f"  robocosim build --sources {dest / 'fmus'} --out {dest / 'fmus' / 'build'}\n"
          f"then: robocosim run {dest / 'scenarios' / 'sim2_task_space.toml'}")
    return 0
