"""Shared fixtures: the FMUs, built once per test session from fmus/.

A test that needs an optional system library or tool skips, saying which and
how to get it: `requires_c_compiler`, `requires_native_stepper`, `STEPPERS`
(python, and native when it is built), `requires_tool(name)`, `import_optional`
and the `vendor_fmu` fixture (the C FMU, built only when there is a compiler).
"""

from __future__ import annotations

import importlib
import shutil
import signal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def _missing_c_compiler() -> str:
    from robocosim.fmus.cfmu import c_compiler

    why = c_compiler()[1]
    return f"{why}; install gcc (apt-get install gcc)" if why else ""


def _missing_native_stepper() -> str:
    from robocosim.orchestrator.core.native import build_with_reason

    why = build_with_reason()[1]
    return f"native stepper not built: {why}" if why else ""


requires_c_compiler = pytest.mark.skipif(bool(_missing_c_compiler()),
                                         reason=_missing_c_compiler() or "-")
requires_native_stepper = pytest.mark.skipif(bool(_missing_native_stepper()),
                                             reason=_missing_native_stepper() or "-")
#: the steppers a test runs with: python always, native when it could be built
STEPPERS = ["python", pytest.param("native", marks=requires_native_stepper)]


def default_sigint() -> None:
    """A child's SIGINT disposition set to the default before it starts (Popen's
    preexec_fn), so that Python installs its Ctrl-C handler in it: a shell without job
    control starts a background job (`cmd &`, nohup) with SIGINT ignored, the child
    inherits that, and a Ctrl-C test's signal would then do nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def requires_tool(name: str, package: str | None = None):
    """Skip unless the command `name` is on PATH (Debian package `package`)."""
    return pytest.mark.skipif(shutil.which(name) is None,
                              reason=f"{name} not on PATH (apt-get install {package or name})")


def import_optional(module: str, needs: str = ""):
    """Import `module` or skip: not installed (ImportError) or its native library does
    not load (OSError, e.g. a missing system library: `needs` says which and how)."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        pytest.skip(f"{module} not installed ({err})")
    except OSError as err:
        pytest.skip(f"{module} cannot load its native library: {err}"
                    + (f"; {needs}" if needs else ""))


@pytest.fixture(scope="session")
def fmus() -> dict[str, Path]:
    from robocosim.fmus.build import build_all

    return build_all(log=lambda m: None)


@pytest.fixture
def vendor_fmu(fmus):
    """The C vendor motor; skipped when the build had no C compiler for it."""
    if "VendorMotor" not in fmus:
        from robocosim.fmus.build import default_build_dir, why_not_built

        pytest.skip("VendorMotor.fmu not built: "
                    + (why_not_built(default_build_dir() / "VendorMotor.fmu") or "see the build"))
    return fmus["VendorMotor"]


@pytest.fixture
def motor_fmu(fmus):
    return fmus["Motor"]


@pytest.fixture
def arm_fmu(fmus):
    return fmus["TwoLinkArm"]


@pytest.fixture
def slave_factory():
    """Instantiate FMUs by path; every one is freed at the end of the test."""
    from robocosim.orchestrator.core.slave import Fmi2Slave

    made = []

    def make(path, name, **start):
        s = Fmi2Slave(path, name)
        s.setup(0.0)
        s.enter_initialization_mode()
        for k, v in start.items():
            s.set_value(k, v)
        s.exit_initialization_mode()
        made.append(s)
        return s

    yield make
    for s in made:
        s.free()


@pytest.fixture(scope="session")
def faulty_fmu(tmp_path_factory) -> Path:
    """tests/fmu_sources/Faulty.py built with pythonfmu (no model description fix-up)."""
    out = tmp_path_factory.mktemp("faulty")
    return build_pythonfmu(ROOT / "tests" / "fmu_sources" / "Faulty.py", out,
                           handle_state=True)


def write_ssd(path: Path, components: dict, connections, connectors=()) -> Path:
    """A small SSD: components {name: fmu path}, connections [(a.b, c.d)], system
    connectors [(name, kind)]; an endpoint without a dot is a system connector."""
    def end(name, which):
        if "." in name:
            el, c = name.split(".", 1)
            return f'{which}Element="{el}" {which}Connector="{c}"'
        return f'{which}Connector="{name}"'

    comps = "\n".join(f'<ssd:Component name="{n}" source="{p}"/>' for n, p in components.items())
    conns = "\n".join(f"<ssd:Connection {end(a, 'start')} {end(b, 'end')}/>"
                      for a, b in connections)
    sysc = "\n".join(f'<ssd:Connector name="{n}" kind="{k}"/>' for n, k in connectors)
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
 xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="t">
<ssd:System name="t">
{'<ssd:Connectors>' + sysc + '</ssd:Connectors>' if connectors else ''}
<ssd:Elements>{comps}</ssd:Elements>
<ssd:Connections>{conns}</ssd:Connections>
</ssd:System></ssd:SystemStructureDescription>
""")
    return path


def build_pythonfmu(script: Path, dest: Path, handle_state: bool = False,
                    flags=()) -> Path:
    """`pythonfmu build -f SCRIPT -d DEST [--handle-state] [FLAGS]`, as a user builds an FMU, in a
    process of its own: in this one, `pythonfmu` may already be the copy an FMU run here
    bundled (its resources/pythonfmu, which has no binaries to put in a new FMU: the FMU
    built would have none)."""
    import subprocess
    import sys

    tool = Path(sys.executable).parent / "pythonfmu"
    done = subprocess.run([str(tool), "build", "-f", str(script), "-d", str(dest),
                           *(["--handle-state"] if handle_state else []), *flags],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return Path(dest) / f"{Path(script).stem}.fmu"
