"""A single `robocosim run` from start to end: its folder, its signals, its resources.

Real subprocess runs are stopped by Ctrl-C, SIGTERM and kill -9 once their progress
shows them stepping; the rest runs the CLI in-process.
"""

import json
import os
import re
import select
import signal
import subprocess
import sys
import time
import tracemalloc
import zipfile

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS, default_sigint
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common import budget
from robocosim.orchestrator.common.errors import FmuError, ScenarioError
from robocosim.orchestrator.common.jsonio import dumps_strict
from robocosim.orchestrator.core import fmu_check
from robocosim.orchestrator.core.observers import TimeSeriesRecorder
from robocosim.orchestrator.outputs.run_folder import FolderLock
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario

SIM2 = SCENARIOS / "sim2_task_space.toml"
RIGID = SCENARIOS / "torque_rigid_arm.toml"


def _strict_json(path):
    def refuse(name):
        raise AssertionError(f"{path}: non-standard JSON constant {name}")

    return json.loads(path.read_text(), parse_constant=refuse)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("robocosim: error: "), err
    return err[0]


# -- real runs in a subprocess -------------------------------------------------------------

def _open_loop_scenario(tmp_path):
    """The motor-arm plant alone, 2 V on motor 1: the native stepper runs it in chunks."""
    s = tmp_path / "open_loop.toml"
    s.write_text(f'system = "{SCENARIOS / "systems" / "motor_arm"}"\n'
                 "[simulation]\nstep_size = 1e-4\n[start_values]\nu1 = 2.0\n")
    return s


def _start_run(tmp_path, out, *extra, scenario=SIM2):
    """A long `robocosim run` with a private TMPDIR (where fmpy extracts the FMUs)."""
    tmp = tmp_path / "tmpdir"
    tmp.mkdir(exist_ok=True)
    env = {**os.environ, "TMPDIR": str(tmp), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "robocosim", "run", str(scenario),
         "--stop-time", "100", "--output-dir", str(out), "--no-plots", "--progress", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path,
        preexec_fn=default_sigint)  # Ctrl-C reaches it however the suite was started
    return proc, tmp


def _wait_for_progress(proc, min_t=0.0, timeout=60.0) -> str:
    """Read stderr until the progress bar shows a time >= min_t; returns what was read."""
    seen, end = b"", time.monotonic() + timeout
    fd = proc.stderr.fileno()
    while time.monotonic() < end:
        ready, _, _ = select.select([fd], [], [], 0.2)
        if ready:
            chunk = os.read(fd, 4096)
            if not chunk:
                break
            seen += chunk
            times = re.findall(rb"t = ([0-9.]+) s", seen)
            if times and float(times[-1]) >= min_t:
                return seen.decode()
    proc.kill()
    raise AssertionError(f"the run never showed progress: {seen[-500:]!r}")


def _rows(path) -> np.ndarray:
    lines = path.read_text().splitlines()
    width = len(lines[0].split(","))
    assert all(len(line.split(",")) == width for line in lines[1:]), "a torn row"
    return np.array([[float(v) for v in line.split(",")] for line in lines[1:]])


@pytest.mark.parametrize("signum, exit_code, label, stepper, open_loop", [
    (signal.SIGINT, 130, "Ctrl-C", "native", False),
    (signal.SIGTERM, 143, "SIGTERM", "native", False),
    (signal.SIGINT, 130, "Ctrl-C", "python", False),
    (signal.SIGTERM, 143, "SIGTERM", "native", True),  # native chunks between two looks
])
def test_a_stop_signal_ends_the_run_between_steps_and_keeps_its_results(
        fmus, tmp_path, capsys, signum, exit_code, label, stepper, open_loop):
    out = tmp_path / "run"
    scenario = _open_loop_scenario(tmp_path) if open_loop else SIM2
    proc, tmp = _start_run(tmp_path, out, "--stepper", stepper, scenario=scenario)
    _wait_for_progress(proc, min_t=0.05)
    # while it runs, the folder is its own: a second run into it is refused
    assert main(["run", str(RIGID), "--stop-time", "0.01", "--output-dir", str(out),
                 "--no-plots"]) == 2
    assert re.search(rf"another robocosim run \(pid {proc.pid}\) is writing into this folder",
                     _one_error_line(capsys))
    sent = time.monotonic()
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=60)
    assert time.monotonic() - sent < 10
    stderr = stderr.decode()
    assert proc.returncode == exit_code, stderr
    m = re.search(rf"run stopped: interrupted \({label}\) at t = ([0-9.e-]+) s", stderr)
    assert m, stderr
    assert "fatal" not in stderr.lower() and "Traceback" not in stderr
    t_stop = float(m.group(1))
    rows = _rows(out / "results.csv")
    assert rows[-1, 0] == pytest.approx(t_stop) and len(rows) == round(t_stop / 1e-4) + 1
    assert np.all(np.diff(rows[:, 0]) > 0)
    metrics = _strict_json(out / "metrics.json")
    assert metrics["completed"] is False and label in metrics["stop_reason"]
    assert metrics["stop_time_reached_s"] == pytest.approx(t_stop)
    assert _strict_json(out / "run.json")["stop_reason"] == metrics["stop_reason"]
    assert list(tmp.iterdir()) == []  # fmpy's extraction folders are gone


def test_a_killed_run_leaves_complete_rows_in_results_csv(fmus, tmp_path):
    out = tmp_path / "run"
    proc, _tmp = _start_run(tmp_path, out)
    _wait_for_progress(proc, min_t=0.05)
    csv = out / "results.csv"
    end = time.monotonic() + 30
    while time.monotonic() < end and csv.stat().st_size < 20_000:  # a block was written
        time.sleep(0.1)
    proc.kill()  # SIGKILL: nothing of robocosim runs after this
    proc.communicate(timeout=30)
    rows = _rows(csv)
    assert len(rows) > 10
    assert np.allclose(np.diff(rows[:, 0]), 1e-4)  # every row, from t = 0, none torn
    assert rows[0, 0] == 0.0


# -- the output folder -----------------------------------------------------------------------

def test_an_explicit_folder_with_an_earlier_run_needs_overwrite(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    args = ["run", str(RIGID), "--stop-time", "0.01", "--no-plots", "--output-dir", str(out)]
    assert main(args) == 0
    first = (out / "results.csv").read_text()
    (out / "reference.csv").write_text("stale\n")  # as an earlier --reference run leaves
    capsys.readouterr()
    assert main(args) == 2
    assert re.search(r"o: holds an earlier run \(results.csv\); pass --overwrite",
                     _one_error_line(capsys))
    assert (out / "results.csv").read_text() == first
    assert main([*args, "--overwrite"]) == 0
    assert not (out / "reference.csv").exists()
    assert (out / "results.csv").read_text() == first  # the same run, written again


def test_a_locked_folder_is_refused_and_a_default_folder_steps_past_it(fmus, tmp_path, capsys,
                                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    busy = tmp_path / "out" / "torque_rigid_arm"
    busy.mkdir(parents=True)
    with FolderLock(busy):  # another run, as far as flock can tell
        args = ["run", str(RIGID), "--stop-time", "0.01", "--no-plots"]
        assert main([*args, "--output-dir", str(busy)]) == 2
        assert "another robocosim run" in _one_error_line(capsys)
        assert main(args) == 0  # the default folder: the next free one
    assert (tmp_path / "out" / "torque_rigid_arm-2" / "results.csv").exists()
    assert not (busy / "results.csv").exists()


# -- resources -------------------------------------------------------------------------------

def test_a_recording_beyond_the_memory_is_refused_before_any_fmu_loads(fmus):
    sc = load_scenario(SIM2).copy(stop_time=1e2, step_size=1e-9)  # 1e11 steps
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=r"the recording would take at least [0-9.]+ [TPE]B of "
                                            r"memory .*record_every"):
        run_scenario(sc)
    assert time.perf_counter() - start < 0.5


def test_a_results_csv_beyond_the_free_disk_is_refused_in_one_line(fmus, tmp_path, capsys):
    start = time.perf_counter()
    code = main(["run", str(SIM2), "--stop-time", "1e2", "--step-size", "1e-9",
                 "--controller-period", "1e-9", "--output-dir", str(tmp_path / "o")])
    assert time.perf_counter() - start < 1.0
    assert code == 2
    line = _one_error_line(capsys)
    assert re.search(r"results.csv would take at least [0-9.]+ [TPE]B \(\d+ rows x at least "
                     r"2 columns\) and .* free: record fewer points", line), line
    assert not (tmp_path / "o" / "results.csv").exists()


def test_a_run_of_more_steps_than_any_run_can_make_is_refused(fmus, capsys):
    assert main(["run", str(SIM2), "--stop-time", "1e308", "--no-plots"]) == 2
    assert "steps a run" in _one_error_line(capsys)


def test_the_exact_width_is_checked_once_the_fmus_are_loaded(fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # fmpy extracts into tmp_path now
    monkeypatch.setattr(budget, "memory_available", lambda: 20_000)  # 102 rows x 2 fit, x 37 not
    with pytest.raises(ScenarioError, match=r"102 rows x \d\d columns"):
        run_scenario(load_scenario(SIM2).copy(stop_time=0.01))
    assert list(tmp_path.iterdir()) == []  # the FMUs were freed and their folders removed


def test_a_run_too_big_for_memory_streams_to_the_file_and_its_metrics_agree(fmus, tmp_path,
                                                                            monkeypatch):
    from robocosim.orchestrator.outputs.run_files import RunFilesWriter

    sc = load_scenario(SIM2).copy(stop_time=0.2)
    kept = run_scenario(sc)  # in memory, for comparison
    monkeypatch.setattr(budget, "memory_available", lambda: 100_000)
    out = tmp_path / "o"
    out.mkdir()
    recorder = TimeSeriesRecorder(stream_to=out / "results.csv", block_rows=300)
    writer = RunFilesWriter(out)
    streamed = run_scenario(sc, [recorder, writer])
    assert recorder.plan.keep_in_memory is False and streamed.results is None
    rows = _rows(out / "results.csv")
    assert len(rows) == len(kept.results) == 2001  # 7 blocks and a bit, all there
    names = [n.strip('"') for n in (out / "results.csv").read_text().split("\n", 1)[0].split(",")]
    for name in ("time", "x", "u1"):  # as %.16g writes them
        assert np.allclose(rows[:, names.index(name)], kept.results[name], rtol=1e-15, atol=0)
    from robocosim.orchestrator.outputs.metrics import compute_metrics

    a, b = compute_metrics(kept), writer.metrics
    for key in ("max_task_error_mm", "rms_task_error_mm", "rms_task_error_second_half_mm",
                "max_current_error_after_50ms_A", "max_voltage_V"):
        assert b[key] == pytest.approx(a[key], rel=1e-12), key
    assert not list(out.glob("*.png"))  # no plots without the recording in memory


def test_streamed_blocks_give_the_results_of_one_block(fmus):
    sc = load_scenario(RIGID).copy(stop_time=0.1, record_every=3)
    one = run_scenario(sc, stepper="native").results
    for stepper in ("native", "python"):
        many = run_scenario(sc, [TimeSeriesRecorder(3, block_rows=7)], stepper=stepper).results
        assert len(many) == len(one) == 1000 // 3 + 2
        for name in one.dtype.names:
            assert np.array_equal(one[name], many[name]), (stepper, name)


def test_a_huge_model_description_is_refused_before_it_is_read(motor_fmu, tmp_path):
    big = tmp_path / "big.fmu"
    packed = {"compression": zipfile.ZIP_DEFLATED, "compresslevel": 1}
    with zipfile.ZipFile(motor_fmu) as zin, zipfile.ZipFile(big, "w", **packed) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":  # valid XML: trailing white space
                data += b" " * (65 << 20)
            zout.writestr(item.filename, data)
    assert big.stat().st_size < 2_000_000
    tracemalloc.start()
    try:
        with pytest.raises(FmuError, match=r"big.fmu: modelDescription.xml is 65.\d+ MiB, "
                                           r"beyond the limit of 64 MiB; not read"):
            fmu_check.check_fmu(big)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5_000_000


def test_an_fmu_that_unpacks_beyond_the_limit_is_refused(motor_fmu, monkeypatch):
    monkeypatch.setattr(fmu_check, "MAX_ARCHIVE_BYTES", 100_000)
    with pytest.raises(FmuError, match=r"Motor.fmu: the FMU unpacks to [0-9.]+ MiB, beyond the "
                                       r"limit of 0.09537 MiB; not extracted"):
        fmu_check.check_fmu(motor_fmu)


# -- files written ---------------------------------------------------------------------------

def test_json_is_strict_and_run_json_traces_the_run(fmus, tmp_path):
    from robocosim.orchestrator.common.provenance import file_digest

    out = tmp_path / "o"
    assert main(["run", str(SCENARIOS / "sim2_vendor_motor.toml"), "--stop-time", "0.01",
                 "--set", "controller.command_limit=inf", "--output-dir", str(out),
                 "--no-plots", "--stepper", "python"]) == 0
    run = _strict_json(out / "run.json")  # command_limit = inf was "Infinity" before
    _strict_json(out / "metrics.json")
    assert run["controller"]["command_limit"] == "inf"  # the law's describe() says it so
    assert run["stepper"] == "python" and run["coupling"] == "zoh"
    assert run["controller_period_s"] == 1e-4 and run["record_every"] == 1
    vendor = run["fmus"]["motor"]
    assert vendor.endswith("VendorMotor.fmu")  # the FMU used, after [replace]
    assert run["digests"]["fmus"]["motor"]["sha256"] == file_digest(vendor)
    assert run["digests"]["scenario"] == file_digest(SCENARIOS / "sim2_vendor_motor.toml")
    assert run["packages"]["fmpy"] and run["completed"] is True


def test_dumps_strict_writes_null_for_non_finite_numbers():
    text = dumps_strict({"a": float("nan"), "b": [np.float64("inf"), 1.5], "c": np.int64(3),
                         "d": ROOT})
    assert json.loads(text) == {"a": None, "b": [None, 1.5], "c": 3, "d": str(ROOT)}


# -- mistakes on the run path: one line, exit 2 ------------------------------------------------

@pytest.mark.parametrize("extra, message", [
    (["--stop-time", "inf"], "--stop-time inf: not a finite time"),
    (["--stop-time", "nan"], "--stop-time nan: not a finite time"),
    (["--step-size", "nan"], "--step-size nan: must be a finite number > 0"),
    (["--controller-period", "inf"], "--controller-period inf: must be a finite number > 0"),
    (["--controller-period", "0"], "--controller-period 0: must be a finite number > 0"),
    (["--set", "controller.elbow=sideways"],
     "--set controller.elbow=sideways: controller 'task_space' parameter elbow = 'sideways': "
     "expected one of 'up', 'down'"),
    (["--stop-time", "0.01", "--step-size", "0.5"],
     r"step_size = 0.5 s is longer than the run \(0 s to 0.01 s\): no step would be taken"),
    (["--stop-time", "0.01", "--set", "controller.path_radius=2"],
     r"controller 'task_space': its path \(centre \(0.8, 1\) m, radius 2 m\) reaches "
     r"3.28062 m from the base, beyond l1 \+ l2 = 1.5 m: .*see controller.path_centre, "
     r"path_radius"),
])
def test_impossible_runs_are_refused_in_one_line(fmus, tmp_path, capsys, extra, message):
    start = time.perf_counter()
    assert main(["run", str(SIM2), *extra, "--output-dir", str(tmp_path / "o")]) == 2
    assert re.search(message, _one_error_line(capsys))
    assert time.perf_counter() - start < 5
    assert not (tmp_path / "o" / "results.csv").exists()


def test_a_non_finite_start_time_in_the_scenario_is_named(tmp_path, capsys):
    s = tmp_path / "s.toml"
    s.write_text(f'system = "{SCENARIOS / "systems" / "motor_arm"}"\n'
                 "[simulation]\nstart_time = inf\n")
    assert main(["run", str(s)]) == 2
    assert "s.toml: start_time = inf must be a finite number" in _one_error_line(capsys)


def test_a_scenario_that_is_not_utf8_is_named(tmp_path, capsys):
    s = tmp_path / "latin1.toml"
    s.write_bytes('name = "Bewegungsbahn für den Arm"\n'.encode("latin-1"))
    assert main(["run", str(s)]) == 2
    assert re.search(r"latin1.toml: not a UTF-8 text file \(byte 23: b'\\xfc'\)",
                     _one_error_line(capsys))


def test_a_path_leaving_the_workspace_stops_the_run_with_the_reason(fmus, tmp_path, capsys):
    """A path the arm reaches (1.45 m of its 1.5 m) but the controller's own model, 10 %
    short (length_factor 0.9: 1.35 m), does not: the run stops when the path leaves it."""
    out = tmp_path / "o"
    code = main(["run", str(SIM2), "--stop-time", "0.2", "--output-dir", str(out), "--no-plots",
                 "--set", "controller.path_radius=0.25", "--set", "controller.path_centre=[0,1.2]",
                 "--set", "controller.path_period=0.4", "--set", "controller.length_factor=0.9"])
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(
        r"run stopped: controller 'task_space' raised WorkspaceError: point .* outside the "
        r"workspace \[0, 1.35\] m .* at t = 0.03\d* s; results up to", err[0]), err
    assert _strict_json(out / "metrics.json")["completed"] is False


def test_a_bad_fmu_parameter_is_one_line_with_the_fmus_message(fmus, tmp_path, capsys, caplog):
    # a NaN is refused before the FMU (typed values); a value the FMU itself refuses:
    code = main(["run", str(SIM2), "--stop-time", "0.01", "--set", "arm.m1=-1",
                 "--output-dir", str(tmp_path / "o")])
    assert code == 2
    line = _one_error_line(capsys)
    assert line == ("robocosim: error: arm: fmi2ExitInitializationMode returned fatal (arm: arm "
                    "parameter m1 = -1.0 must be finite and > 0)")
    loud = [r for r in caplog.records if r.name.startswith("robocosim.fmu")
            and r.levelno >= 30]
    assert loud == []  # the FMU's message is in the line; pythonfmu's trailer is debug


def test_a_link_length_the_controller_cannot_use_is_refused_before_the_fmu(fmus, tmp_path,
                                                                          capsys):
    """arm.l1 is also the controller's plant (its PLANT link_lengths): refused by it first,
    naming where the value came from."""
    code = main(["run", str(SIM2), "--stop-time", "0.01", "--set", "arm.l1=-1",
                 "--output-dir", str(tmp_path / "o")])
    assert code == 2
    line = _one_error_line(capsys)
    assert "controller 'task_space' needs link_lengths" in line
    assert "> 0: arm.l1 = -1 as set" in line


# -- the command line ---------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [["-v", "run", "nowhere.toml"], ["run", "nowhere.toml", "-v"]])
def test_verbose_before_or_after_the_subcommand_shows_the_traceback(argv):
    done = subprocess.run([sys.executable, "-m", "robocosim", *argv],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "Traceback" in done.stderr
    assert done.stderr.strip().splitlines()[-1] == ("robocosim: error: nowhere.toml: scenario "
                                                    "file not found")


def test_without_verbose_there_is_no_traceback(capsys):
    from robocosim.orchestrator.cli.main import make_parser

    assert make_parser().parse_args(["run", "x"]).verbose is False
    assert main(["run", "nowhere.toml"]) == 2
    _one_error_line(capsys)


@pytest.mark.parametrize("command", ["run", "build", "info", "validate", "check", "reproduce"])
def test_each_subcommand_says_what_it_does_and_its_exit_codes(command, capsys):
    from robocosim.orchestrator.cli.main import make_parser

    parser = make_parser()
    sub = parser._subparsers._group_actions[0].choices[command]
    assert sub.description
    assert [a.dest for a in sub._actions if not a.help] == []  # every option has help
    with pytest.raises(SystemExit):
        parser.parse_args([command, "--help"])
    text = capsys.readouterr().out
    assert "exit codes:" in text
    if command == "run":
        for code in ("130", "143", "  1 ", "  2 "):
            assert code in text


def test_stop_handlers_are_restored_after_a_run_and_left_alone_in_a_thread(fmus):
    import threading

    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    sc = load_scenario(RIGID).copy(stop_time=0.01)
    assert run_scenario(sc).completed
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    done = []
    worker = threading.Thread(target=lambda: done.append(run_scenario(sc).completed))
    worker.start()  # signal.signal would raise ValueError outside the main thread
    worker.join(60)
    assert done == [True]


#: a file that fills up (a file-size limit: EFBIG, the same path as a full disk's ENOSPC)
needs_file_size_limit = pytest.mark.skipif(
    not hasattr(__import__("resource"), "RLIMIT_FSIZE"),
    reason="needs RLIMIT_FSIZE (a POSIX system) to make a file fill up")


def _run_with_file_limit(limit: int, *args: str) -> subprocess.CompletedProcess:
    """`robocosim run sim2_task_space.toml --no-plots ARGS` in a process whose files may not
    grow beyond `limit` bytes (SIGXFSZ ignored: a write fails instead)."""
    code = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))\n"
        "from robocosim.orchestrator.cli.main import main\n"
        f"sys.exit(main(['run', {str(SCENARIOS / 'sim2_task_space.toml')!r}, '--no-plots', "
        f"*{list(args)!r}]))\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)


@needs_file_size_limit
@pytest.mark.parametrize("limit, stop", [(3_000_000, 1.3), (300_000, 0.3)])
def test_a_results_file_that_fills_up_stops_the_run_with_whole_rows(fmus, tmp_path, limit,
                                                                    stop):
    """A disk that fills up (here: a file-size limit, EFBIG, the same path as ENOSPC),
    mid-run (the second block of rows) or in the last block: the run stops, exit 1, one
    line naming results.csv and from which time on rows are missing; results.csv holds
    whole rows only, up to that time; metrics.json and run.json are whole and say why."""
    import csv

    out = tmp_path / "run"
    done = _run_with_file_limit(limit, "--stop-time", str(stop), "--output-dir", str(out))
    assert done.returncode == 1, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("robocosim: run stopped: ") and "results.csv: File too large" in line
    missing_from = float(line.split("the rows from t = ")[1].split(" s on")[0])
    rows = list(csv.reader(open(out / "results.csv")))
    assert {len(r) for r in rows} == {len(rows[0])}  # the header's width, every row
    times = [float(r[0]) for r in rows[1:]]
    assert (times[-1] < missing_from) if times else missing_from == 0.0
    metrics = json.loads((out / "metrics.json").read_text())
    run = json.loads((out / "run.json").read_text())
    assert metrics["completed"] is False and run["completed"] is False
    assert "results.csv: File too large" in metrics["stop_reason"] == run["stop_reason"]


def test_two_ctrl_c_leave_no_run_json_saying_running(fmus, tmp_path):
    """Two Ctrl-C at once (the second raises at once, wherever the run is): exit 130 and
    run.json says the run did not complete (before: 'running' was left in it)."""
    out = tmp_path / "run"
    proc, _ = _start_run(tmp_path, out, "--stepper", "python")
    _wait_for_progress(proc, min_t=0.05)
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    run = json.loads((out / "run.json").read_text())
    assert run["completed"] is False and run["stop_reason"] != "running", run["stop_reason"]
    assert "Ctrl-C" in run["stop_reason"]


@needs_file_size_limit
def test_a_results_npz_that_cannot_be_written_is_no_completed_run(fmus, tmp_path):
    """--format npz, the file too big for the disk: exit 1, the summary still shown, and
    metrics.json and run.json say the run did not complete (before: 'completed', no data)."""
    out = tmp_path / "run"
    done = _run_with_file_limit(300_000, "--stop-time", "0.3", "--format", "npz",
                                "--output-dir", str(out))
    assert done.returncode == 1, done.stderr
    assert "max task error" in done.stdout
    assert "results.npz: not written: File too large" in done.stderr.strip().splitlines()[-1]
    assert not (out / "results.npz").exists()
    for name in ("metrics.json", "run.json"):
        data = json.loads((out / name).read_text())
        assert data["completed"] is False and "results.npz: not written" in data["stop_reason"]


@pytest.mark.parametrize("signum, exit_code, label", [(signal.SIGINT, 130, "Ctrl-C"),
                                                      (signal.SIGTERM, 143, "SIGTERM")])
def test_a_stop_signal_while_the_margin_is_measured_leaves_no_margin_and_its_exit_code(
        fmus, tmp_path, signum, exit_code, label):
    """The run completes, then its margin is measured (the run again, window by window):
    a signal then ends the margin at its next step. metrics.json has no margin (not one
    from the windows done so far), the run's rows are whole, the exit code says it."""
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "robocosim", "run", str(SIM2), "--stop-time", "1.0",
         "--output-dir", str(out), "--no-plots", "--stepper", "python"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path,
        preexec_fn=default_sigint)
    end = time.monotonic() + 120
    while not (out / "metrics.json").exists():  # written when the run itself is done
        assert proc.poll() is None and time.monotonic() < end, proc.stderr.read()
        time.sleep(0.05)
    time.sleep(1.0)  # into the margin's windows
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=60)
    stderr = stderr.decode()
    assert proc.returncode == exit_code, stderr
    assert f"interrupted by {label} while the stability margin was measured" in stderr
    assert "Traceback" not in stderr
    metrics = _strict_json(out / "metrics.json")
    assert metrics["completed"] is True and metrics["stability_margin"] is None
    assert f"interrupted by {label}" in metrics["margin_error"]
    # not judged: the thresholds alone do not stand in for a margin cut short
    assert metrics["stable"] is None and f"interrupted by {label}" in \
        metrics["stability_reason"]
    assert len(_rows(out / "results.csv")) == 10001  # every row of the run: t = 0 .. 1 s


def test_a_stop_signal_with_the_last_step_is_kept_for_the_exit_and_skips_the_margin(
        fmus, tmp_path):
    """A Ctrl-C noted as the last step completes leaves the run whole (completed) but is
    not dropped: no margin is started, metrics.json says why, the verdict is not judged,
    and the exit code (returned here with the metrics) is the signal's."""
    from robocosim.orchestrator.cli.run import _add_verdict
    from robocosim.orchestrator.outputs.metrics import compute_metrics
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.system.scenario import load_scenario

    sc = load_scenario(SIM2)
    sc.stop_time = 0.2
    result = run_scenario(sc)
    assert result.completed and result.stop_request is None
    result.stop_request = signal.SIGTERM  # as the run's StopRequests notes it at k == final
    (tmp_path / "o").mkdir()
    metrics, signum = _add_verdict(sc, result, tmp_path / "o", compute_metrics(result))
    assert signum == signal.SIGTERM
    assert metrics["stability_margin"] is None and metrics["margin_error"] == (
        "no margin: interrupted by SIGTERM as the run ended, before the stability margin "
        "was measured")
    assert metrics["stable"] is None
    assert _strict_json(tmp_path / "o" / "metrics.json")["margin_error"] == \
        metrics["margin_error"]
