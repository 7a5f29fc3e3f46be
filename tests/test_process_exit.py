"""A process that makes many runs exits cleanly (issue 9, item 11).

pythonfmu's wrapper library resets a static shared_ptr in a destructor that ``exit``
runs after the C++ static destructors have freed it (see
orchestrator/pythonfmu_finaliser.py). The child process here does what a sweep worker or a
test process does, and exits normally: the checks are on its exit code and stderr,
under glibc's heap checks (cheap, always) and under valgrind (the one that sees the
invalid read on every try; skipped when valgrind is not installed).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MALLOC_DEBUG = Path("/usr/lib/x86_64-linux-gnu/libc_malloc_debug.so.0")
SUPPRESSIONS = ROOT / "dev" / "valgrind-exit.supp"

#: what glibc's malloc checks, the kernel and CPython print for a broken exit
GLIBC_ERRORS = re.compile(r"corrupted|double free|free\(\): invalid|malloc\(\): |munmap_chunk|"
                          r"malloc_consolidate|Segmentation fault|Aborted|Fatal Python error")

# The four ways a pythonfmu library can still be loaded when the process exits:
# 1. the first one loaded stays although fmpy dlcloses it (glibc keeps it: C++ unique
#    symbols); 2. an instance that reported fmi2Fatal is not freed, so its library is
# not closed; 3. an instance nobody freed; 4. a failed instantiation (fmpy keeps the
# library, whose PyState was made before the Python class raised).
CHILD = r"""
import shutil, sys
from fmpy import extract
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.core.fmu_check import check_fmu
from robocosim.orchestrator.system.scenario import load_scenario
from robocosim.orchestrator.common.errors import FmuError
from robocosim.orchestrator.core.slave import FATAL, Fmi2Slave

runs, root, faulty, refusing = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
for fmu in ("Motor", "TwoLinkArm") * 2:
    path = f"{root}/fmus/build/{fmu}.fmu"
    check_fmu(path)
    shutil.rmtree(extract(path))
sc = load_scenario(f"{root}/scenarios/sim2_task_space.toml").copy(stop_time=0.05)
for _ in range(runs):
    assert run_scenario(sc, logging_on=False).completed
crashing = Fmi2Slave(faulty, "crashing", logging_on=False)
crashing.setup(0.0)
crashing.enter_initialization_mode()
crashing.set_value("fail_mode", 3)
crashing.set_value("fail_time", 0.0)
crashing.exit_initialization_mode()
status = crashing.do_step(0.0, 0.01)
assert status == FATAL, status
crashing.note_status(status)
crashing.free()
forgotten = Fmi2Slave(f"{root}/fmus/build/Motor.fmu", "forgotten", logging_on=False)
try:
    Fmi2Slave(refusing, "refuse", logging_on=False)
    raise AssertionError("the refusing FMU was instantiated")
except FmuError:
    pass
print("runs done", flush=True)
"""


REFUSING = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Refusing(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if kwargs["instance_name"] == "refuse":  # the builder's instance must work
            raise RuntimeError("refusing on purpose")
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
"""


def run_child(prefix: list[str], env: dict[str, str], runs: int, built: tuple[Path, Path],
              timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([*prefix, sys.executable, "-c", CHILD, str(runs), str(ROOT),
                           *map(str, built)], cwd=ROOT, env={**os.environ, **env},
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def built(fmus, faulty_fmu, tmp_path_factory) -> tuple[Path, Path]:
    """The shipped FMUs (the child reads them from fmus/build), Faulty.fmu and an FMU
    whose instantiation fails."""
    from conftest import build_pythonfmu

    assert fmus["Motor"].parent == ROOT / "fmus" / "build", fmus["Motor"]
    out = tmp_path_factory.mktemp("refusing")
    (out / "Refusing.py").write_text(REFUSING)
    return faulty_fmu, build_pythonfmu(out / "Refusing.py", out)


def test_a_dozen_runs_exit_cleanly_under_glibc_heap_checks(built):
    env = {"MALLOC_CHECK_": "3", "MALLOC_PERTURB_": "165"}
    if MALLOC_DEBUG.exists():  # since glibc 2.34 MALLOC_CHECK_ needs the debug malloc
        env["LD_PRELOAD"] = str(MALLOC_DEBUG)
    done = run_child([], env, runs=12, built=built, timeout=120)
    errors = [line for line in done.stderr.splitlines() if GLIBC_ERRORS.search(line)]
    assert (done.returncode, errors) == (0, []), done.stderr[-3000:]
    assert "runs done" in done.stdout


@pytest.mark.skipif(shutil.which("valgrind") is None,
                    reason="valgrind is not installed: the exit is checked by glibc only")
def test_many_runs_exit_without_memory_errors_under_valgrind(built):
    # --undef-value-errors=no: CPython's and numpy's uninitialised-value reports are known
    # noise and cost time; reads and writes of freed memory are still all reported
    prefix = ["valgrind", "--error-exitcode=99", "--undef-value-errors=no",
              f"--suppressions={SUPPRESSIONS}"]
    done = run_child(prefix, {"PYTHONMALLOC": "malloc"}, runs=3, built=built, timeout=300)
    invalid = [line for line in done.stderr.splitlines()
               if re.search(r"Invalid (read|write|free)|finalizePythonInterpreter", line)]
    assert (done.returncode, invalid) == (0, []), done.stderr[-4000:]
    assert re.search(r"ERROR SUMMARY: 0 errors", done.stderr), done.stderr[-2000:]
    assert "runs done" in done.stdout


@pytest.mark.parametrize("name", ["Motor", "Motor3"])
def test_pythonfmu_finaliser_is_pending_until_the_instance_is_freed(fmus, name):
    from robocosim.orchestrator.core.slave import open_slave

    if name not in fmus:
        pytest.skip(f"{name}.fmu not built (pythonfmu3 not installed)")
    slave = open_slave(fmus[name], "m", logging_on=False)
    try:
        assert slave._finaliser.pending  # a pythonfmu library exports the finaliser
    finally:
        slave.free()
    assert not slave._finaliser.pending  # it ran, before the library was closed


def test_an_fmu_without_the_finaliser_gets_no_call(fmus):
    from robocosim.orchestrator.core.slave import open_slave

    if "VendorMotor" not in fmus:
        pytest.skip("the C vendor FMU is not built (no C compiler)")
    vendor = open_slave(fmus["VendorMotor"], "v", logging_on=False)
    try:
        assert not vendor._finaliser.pending
    finally:
        vendor.free()
