"""A run survives an FMU that crashes, exits or hangs (orchestrator/supervisor.py).

The FMU is tests/fmu_sources/misbehave.h compiled here around fmus/c's skeleton: an
integrator y' = u (u = 1, so y(t) = t exactly, Euler being exact for a constant input)
that from t >= `at` segfaults, aborts, exits, sleeps or spins in fmi2DoStep, or after a
complete run segfaults in fmi2FreeInstance, or returns fmi2Error from fmi2Terminate.
Each is run by the real command in a process of its own: what it must give is a one-line
reason naming the instance, the call and the time, exit 1, and every row before the
failure in results.csv, with metrics.json saying completed false.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, STEPPERS

MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Misbehave" guid="{robocosim-test-misbehave}"
  generationTool="robocosim tests" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="Misbehave" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous">
      <Real start="1"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous"
      initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="mode" valueReference="2" causality="parameter" variability="fixed">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="at" valueReference="3" causality="parameter" variability="fixed">
      <Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/></Outputs></ModelStructure>
</fmiModelDescription>
"""

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
 xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="bad">
 <ssd:System name="bad">
  <ssd:Connectors><ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
  </ssd:Connectors>
  <ssd:Elements>
   <ssd:Component name="bad" source="Misbehave.fmu">
    <ssd:Connectors><ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
   </ssd:Component>
  </ssd:Elements>
  <ssd:Connections>
   <ssd:Connection startElement="bad" startConnector="y" endConnector="y"/>
  </ssd:Connections>
 </ssd:System>
</ssd:SystemStructureDescription>
"""


@pytest.fixture(scope="module")
def misbehaving_system(tmp_path_factory) -> Path:
    from robocosim.fmus.cfmu import CompileError, build_c_fmu

    folder = tmp_path_factory.mktemp("misbehave")
    try:
        build_c_fmu(ROOT / "tests" / "fmu_sources" / "misbehave.h", MD, "Misbehave",
                    folder / "Misbehave.fmu")
    except CompileError as err:
        if err.missing_compiler:
            pytest.skip(f"the misbehaving C FMU needs a C compiler: {err}")
        raise
    (folder / "SystemStructure.ssd").write_text(SSD)
    return folder


def _command(system, out, mode, *more):
    return [sys.executable, "-m", "robocosim", "run", str(system),
            "--output-dir", str(out), "--no-plots", "--set", f"bad.mode={mode}",
            "--set", "bad.at=0.1", "--stop-time", "0.2", "--step-size", "1e-3", *more]


def _run(system, out, mode, *more, timeout=60):
    return subprocess.run(_command(system, out, mode, *more), capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def _rows(out: Path) -> np.ndarray:
    return np.genfromtxt(out / "results.csv", delimiter=",", names=True)


def _kept_rows_are_the_integral(out: Path, upto: float):
    """results.csv holds whole rows t = 0, 1 ms, ..., y = t (the exact integral of u = 1),
    up to the failure at `upto` at least minus one recorder block."""
    rows = _rows(out)
    assert len(rows) >= 2
    np.testing.assert_allclose(rows["y"],
                               rows["time"], atol=1e-12)
    np.testing.assert_allclose(np.diff(rows["time"]), 1e-3, rtol=1e-9)
    assert rows["time"][-1] <= upto + 1e-12
    return rows


@pytest.mark.parametrize("mode, how", [(1, "crashed (SIGSEGV)"), (2, "crashed (SIGABRT)"),
                                       (3, "exited (status 0)")])
@pytest.mark.parametrize("stepper", STEPPERS)
def test_an_fmu_that_dies_in_do_step_is_named_and_every_row_before_is_kept(
        misbehaving_system, tmp_path, mode, how, stepper):
    out = tmp_path / "run"
    done = _run(misbehaving_system, out, mode, "--stepper", stepper)
    assert done.returncode == 1, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert how in last, last
    assert "bad: fmi2DoStep at t = 0.1 s" in last, last  # each stepper marks every call
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and how in metrics["stop_reason"]
    run = json.loads((out / "run.json").read_text())
    assert run["completed"] is False
    rows = _kept_rows_are_the_integral(out, 0.1)
    # every point up to the failing step: the rows reach the supervisor as recorded
    assert rows["time"][-1] == pytest.approx(0.1, abs=1e-12)
    assert metrics["stop_time_reached_s"] == pytest.approx(rows["time"][-1])


def test_with_format_npz_the_rows_before_a_crash_are_kept_in_results_npz(
        misbehaving_system, tmp_path):
    """results.npz is written whole at the end; its rows are streamed beside it all the
    same, so a segfault keeps them: results.npz holds t = 0 .. 0.1 s, y = t."""
    out = tmp_path / "run"
    done = _run(misbehaving_system, out, 1, "--format", "npz")
    assert done.returncode == 1, done.stderr
    assert "crashed (SIGSEGV)" in done.stderr.strip().splitlines()[-1]
    with np.load(out / "results.npz") as got:
        t, y = got["time"], got["y"]
    np.testing.assert_allclose(y, t, atol=1e-12)
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=1e-9)
    assert t[-1] == pytest.approx(0.1, abs=1e-12)
    assert sorted(p.name for p in out.iterdir()) == [  # the streamed rows file is gone
        "crash_traceback.txt", "metrics.json", "results.npz", "run.json"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False
    assert metrics["stop_time_reached_s"] == pytest.approx(0.1)


def test_with_format_npz_a_complete_run_leaves_results_npz_alone(misbehaving_system,
                                                                  tmp_path):
    out = tmp_path / "run"
    done = _run(misbehaving_system, out, 0, "--format", "npz")
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "results.npz",
                                                     "run.json"]
    with np.load(out / "results.npz") as got:
        assert got["time"][-1] == pytest.approx(0.2)


@pytest.mark.parametrize("mode", [4, 5])
def test_an_fmu_that_hangs_in_do_step_is_stopped_after_the_step_timeout(
        misbehaving_system, tmp_path, mode):
    out = tmp_path / "run"
    t0 = time.monotonic()
    done = _run(misbehaving_system, out, mode, "--step-timeout", "1.5")
    took = time.monotonic() - t0
    assert done.returncode == 1, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert "made no progress for 1.5 s (--step-timeout)" in last, last
    assert "fmi2DoStep at t = 0.1 s" in last or "after t = 0.1 s" in last, last
    assert took < 30
    _kept_rows_are_the_integral(out, 0.1)
    assert json.loads((out / "metrics.json").read_text())["completed"] is False
    assert (out / "crash_traceback.txt").is_file()  # where its Python stack was


def test_sigterm_reaches_the_supervisor_which_kills_a_hung_child_and_keeps_the_rows(
        misbehaving_system, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(_command(misbehaving_system, out, 4, "--step-timeout", "0"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env={**__import__("os").environ,
                                           "ROBOCOSIM_SUPERVISOR_GRACE": "1"})
    deadline = time.monotonic() + 30
    while not (out / "run.json").is_file():  # written when the run starts stepping
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.2)
    time.sleep(1.0)  # hung at t = 0.1 s by now
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert "did not stop within 1 s of SIGTERM and was killed (SIGKILL)" in err, err
    _kept_rows_are_the_integral(out, 0.1)
    assert json.loads((out / "metrics.json").read_text())["completed"] is False


def test_a_crash_in_free_instance_after_a_complete_run_keeps_every_row_and_says_so(
        misbehaving_system, tmp_path):
    out = tmp_path / "run"
    done = _run(misbehaving_system, out, 6)
    assert done.returncode == 1, done.stderr
    assert "bad: fmi2FreeInstance crashed (SIGSEGV)" in done.stderr, done.stderr
    rows = _kept_rows_are_the_integral(out, 0.2)
    assert rows["time"][-1] == pytest.approx(0.2)  # all 201 points
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and "fmi2FreeInstance" in metrics["stop_reason"]


def test_terminate_returning_error_is_not_a_completed_run(misbehaving_system, tmp_path):
    out = tmp_path / "run"
    done = _run(misbehaving_system, out, 7)
    assert done.returncode == 1, done.stderr
    assert "fmi2Terminate returned error" in done.stderr, done.stderr
    assert "terminate refused on purpose" in done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False
    assert _rows(out)["time"][-1] == pytest.approx(0.2)


def test_a_well_behaved_run_is_the_same_supervised_or_not(misbehaving_system, tmp_path):
    import os

    a, b = tmp_path / "a", tmp_path / "b"
    assert _run(misbehaving_system, a, 0).returncode == 0
    env = {**os.environ, "ROBOCOSIM_IN_PROCESS": "1"}
    done = subprocess.run(_command(misbehaving_system, b, 0), capture_output=True, text=True,
                          timeout=60, cwd=ROOT, env=env)
    assert done.returncode == 0, done.stderr
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    assert json.loads((a / "metrics.json").read_text())["completed"] is True


def test_a_sweep_run_whose_fmu_crashes_or_hangs_is_one_failed_row_with_its_reason(
        misbehaving_system, tmp_path):
    """Modes 0 (well), 1 (segfault at t = 0.1 s) and 4 (sleeps at t = 0.1 s): three rows,
    the two bad ones failed, each saying what happened; no worker lost and retried."""
    import csv

    scenario = tmp_path / "bad.toml"
    scenario.write_text(f"""name = "bad"
system = "{misbehaving_system}"
[simulation]
stop_time = 0.2
step_size = 1e-3
algorithm = "jacobi"
[start_values]
"bad.at" = 0.1
""")
    out = tmp_path / "sweep"
    done = subprocess.run(
        [sys.executable, "-m", "robocosim", "sweep", str(scenario),
         "--step-sizes", "1e-3", "--param", "bad.mode=0,1,4", "--workers", "1",
         "--step-timeout", "2", "--output-dir", str(out)],
        capture_output=True, text=True, timeout=240, cwd=ROOT)
    rows = {json.loads(r["params"])["bad.mode"]: r
            for r in csv.DictReader(open(out / "runs.csv"))}
    assert set(rows) == {0, 1, 4}, done.stderr
    assert rows[0]["status"] == "ok", rows[0]
    assert rows[1]["status"] == "failed"
    assert "bad: fmi2DoStep at t = 0.1 s crashed (SIGSEGV)" in rows[1]["error"], rows[1]
    assert rows[4]["status"] == "failed"
    assert "made no progress for 2 s (--step-timeout)" in rows[4]["error"], rows[4]
    assert "KilledWorker" not in done.stderr


def test_the_rows_of_a_killed_npz_run_are_an_earlier_run_of_the_folder(
        misbehaving_system, tmp_path):
    """A run killed outright (supervisor too) leaves only the streamed rows: the next run
    into the folder is refused as over an earlier run, and --overwrite removes them."""
    from robocosim.orchestrator.outputs.run_files import NPZ_ROWS

    out = tmp_path / "run"
    out.mkdir()
    (out / NPZ_ROWS).write_text('"time","bad.y"\n0,0\n')
    done = _run(misbehaving_system, out, 0)
    assert done.returncode == 2 and "holds an earlier run" in done.stderr, done.stderr
    assert (out / NPZ_ROWS).exists()
    done = _run(misbehaving_system, out, 0, "--overwrite")
    assert done.returncode == 0, done.stderr
    assert not (out / NPZ_ROWS).exists() and (out / "results.csv").exists()
