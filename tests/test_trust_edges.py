"""Trust at the edges: a value typed twice, a folder of another kind or still being written,
a mistake every run of a sweep would hit: each refused by name, before any work."""

import argparse
import json
import os
import re

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main, make_parser
from robocosim.orchestrator.outputs import run_folder
from robocosim.orchestrator.outputs.run_folder import LOCK_NAME, FolderBusy, FolderLock
from robocosim.orchestrator.outputs.run_table import RunTable
from robocosim.orchestrator.outputs.study_table import StudyTable

SIM2 = SCENARIOS / "sim2_task_space.toml"
RIGID = SCENARIOS / "torque_rigid_arm.toml"
CLOSED = SCENARIOS / "sim2_closed_loop.toml"


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# -- 1. an option given twice ------------------------------------------------------------------

def _single_valued_options():
    """(subcommand, option, two values) for every option of every subcommand that takes one
    value, read from the parser itself: an option added later is covered too."""
    parser = make_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    found = [(None, a) for a in parser._actions]
    found += [(name, a) for name, p in sub.choices.items() for a in p._actions]
    for name, a in found:
        if type(a).__name__ == "GivenOnceStore" or (
                isinstance(a, argparse._StoreAction) and a.option_strings):
            values = list(a.choices)[:2] if a.choices else ["1", "2"]
            yield name, max(a.option_strings, key=len), values


OPTIONS = list(_single_valued_options())


def test_every_subcommand_has_its_single_valued_options_covered():
    commands = {c for c, _, _ in OPTIONS}
    assert {None, "run", "sweep", "robustness", "report", "reproduce", "build"} <= commands
    assert len(OPTIONS) > 40  # run, sweep and robustness alone have over 40


@pytest.mark.parametrize("command, option, values", OPTIONS,
                         ids=[f"{c or 'robocosim'} {o}" for c, o, _ in OPTIONS])
def test_a_single_valued_option_given_twice_is_refused_naming_both_values(command, option,
                                                                          values, capsys):
    first, second = values
    argv = [option, first, option, second]
    argv = argv + ["info", "x"] if command is None else [command, *argv]
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    line = _one_error_line(capsys)
    assert f"argument {option}" in line or f"/{option}" in line, line
    assert f"given twice ({option} {first} and {option} {second}); give it once" in line


def test_the_same_option_twice_by_an_abbreviation_or_with_equals_is_refused(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", str(SIM2), "--stop-time=1", "--stop-t", "2"])
    assert stop.value.code == 2
    assert "--stop-time: given twice (--stop-time 1 and --stop-time 2)" in _one_error_line(capsys)


def test_repeatable_options_stay_repeatable_and_set_twice_is_refused(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", str(RIGID), "--stop-time", "0.002", "--no-plots", "--output-dir",
                 str(out), "--set", "arm.m2=0.5", "--set", "arm.m1=1.5"]) == 0
    assert json.loads((out / "run.json").read_text())["start_values"]["arm.m2"] == 0.5
    capsys.readouterr()
    assert main(["run", str(RIGID), "--stop-time", "0.002", "--no-plots", "--output-dir",
                 str(tmp_path / "p"), "--set", "arm.m2=0.5", "--set", "arm.m2=0.75"]) == 2
    assert "--set arm.m2: given twice ('0.5' and '0.75')" in _one_error_line(capsys)


# -- 2. whose folder it is -------------------------------------------------------------------

def _run(out, *more):
    return main(["run", str(RIGID), "--stop-time", "0.002", "--no-plots", "--output-dir",
                 str(out), *more])


def _sweep_args(out):
    return ["sweep", str(SIM2), "--step-sizes", "2e-4", "--stop-time", "0.01", "--no-margin",
            "--no-bisect", "--workers", "1", "--output-dir", str(out)]


def test_a_finished_run_leaves_no_lock_file(fmus, tmp_path):
    out = tmp_path / "o"
    assert _run(out) == 0
    assert (out / "results.csv").exists() and not (out / LOCK_NAME).exists()


@pytest.mark.parametrize("table, kind", [(RunTable, "sweep"), (StudyTable, "robustness study")])
def test_a_run_into_a_study_folder_is_refused_naming_what_it_holds(fmus, tmp_path, capsys,
                                                                   table, kind):
    out = tmp_path / "study"
    out.mkdir()
    table(out / "runs.csv").close()  # what a sweep or study writes first
    before = sorted(p.name for p in out.iterdir())
    for more in ((), ("--overwrite",)):  # --overwrite replaces a run, never a study
        assert _run(out, *more) == 2
        line = _one_error_line(capsys)
        assert line == (f"robocosim: error: {out}: holds a {kind} (runs.csv), not a run; "
                        "choose another --output-dir"), line
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_sweep_into_a_run_folder_is_refused_before_anything_is_written(fmus, tmp_path,
                                                                         capsys):
    out = tmp_path / "o"
    assert _run(out) == 0
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    assert main(_sweep_args(out)) == 2
    assert _one_error_line(capsys) == (f"robocosim: error: {out}: holds a run (results.csv), "
                                       "not a sweep's results; choose another --output-dir")
    assert sorted(p.name for p in out.iterdir()) == before  # no runs.csv left in it


def test_a_robustness_study_into_a_sweep_folder_is_refused(fmus, tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    (out / "max_stable_step.json").write_text("{}")
    assert main(["robustness", str(SIM2), "--step-sizes", "2e-4", "--stop-time", "0.06",
                 "--vary", "arm.m2=0.5:1", "--criterion", "max_task_error_mm<=20",
                 "--output-dir", str(out)]) == 2
    assert (f"{out}: holds a sweep (max_stable_step.json), not a robustness study's results"
            in _one_error_line(capsys))
    assert not (out / "runs.csv").exists()


def test_a_reproduction_into_a_run_folder_is_refused(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    assert _run(out) == 0
    capsys.readouterr()
    assert main(["reproduce", "--output-dir", str(out)]) == 2
    assert _one_error_line(capsys) == (f"robocosim: error: {out}: holds a run (results.csv), "
                                       "not a reproduction's results; choose another "
                                       "--output-dir")
    assert not any(p.is_dir() for p in out.iterdir())  # no case was run into it


def test_a_sweep_into_a_folder_a_sweep_is_writing_is_refused_as_busy(fmus, tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    with FolderLock(out, "sweep"):
        assert main(_sweep_args(out)) == 2
        line = _one_error_line(capsys)
    assert line == (f"robocosim: error: {out}: busy: another robocosim sweep (pid "
                    f"{os.getpid()}) is writing into this folder; wait for it or choose "
                    "another --output-dir")
    assert not (out / "runs.csv").exists() and not (out / LOCK_NAME).exists()


def test_a_run_into_a_folder_a_sweep_is_writing_is_refused_as_busy(fmus, tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    with FolderLock(out, "robustness study"):
        assert _run(out) == 2
        assert "busy: another robocosim robustness study (pid" in _one_error_line(capsys)


def test_a_report_of_a_folder_still_being_written_is_refused_as_busy(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    assert _run(out) == 0
    with FolderLock(out, "run"):  # a run writing into it, as far as flock can tell
        capsys.readouterr()
        assert main(["report", str(out)]) == 2
        line = _one_error_line(capsys)
        assert not (out / "report.html").exists()
    assert re.fullmatch(rf"robocosim: error: {re.escape(str(out))}: busy: another robocosim "
                        r"run \(pid \d+\) is writing into this folder; report it when that "
                        "has finished", line), line
    assert main(["report", str(out)]) == 0 and (out / "report.html").exists()


def test_only_the_holder_removes_the_lock_file(tmp_path):
    holder = FolderLock(tmp_path, "sweep").acquire()
    with pytest.raises(FolderBusy, match="another robocosim sweep"):
        FolderLock(tmp_path, "run").acquire()
    assert (tmp_path / LOCK_NAME).exists()  # the refused one left it alone
    holder.release()
    assert not (tmp_path / LOCK_NAME).exists()


def test_a_lock_taken_on_a_removed_lock_file_is_taken_again(tmp_path, monkeypatch):
    """The race of removing a lock file: B opens it, its holder A removes it and lets go,
    C makes a new one and locks it, then B's flock succeeds on the removed file. B must see
    that and find C's lock, not hold a lock of its own beside C's."""
    a = FolderLock(tmp_path, "run").acquire()
    real_open, others = os.open, []

    def open_then_race(path, flags, mode=0o777):
        fd = real_open(path, flags, mode)
        if not others:  # between B's open and B's flock: A lets go, C takes the folder
            others.append(FolderLock(tmp_path, "sweep"))
            a.release()
            others[0].acquire()
        return fd

    monkeypatch.setattr(run_folder.os, "open", open_then_race)
    with pytest.raises(FolderBusy, match="another robocosim sweep"):
        FolderLock(tmp_path, "run").acquire()
    monkeypatch.undo()
    others[0].release()
    assert not (tmp_path / LOCK_NAME).exists()


# -- 3. a mistake every run would hit, found before the cluster ------------------------------

@pytest.fixture(scope="module")
def scheduler(fmus):
    """One single-worker LocalCluster for the module: its address."""
    from robocosim.orchestrator.studies.runner import make_client

    client, local = make_client(workers=1)
    yield local.scheduler_address
    client.close()
    local.close()


def _closed_loop_sweep(out, *more):
    return main(["sweep", str(CLOSED), "--stop-time", "0.01", "--no-margin", "--no-bisect",
                 "--workers", "1", "--output-dir", str(out), *more])


@pytest.mark.parametrize("more, words", [
    (["--step-sizes", "1e-4", "--controller", "task_space"],
     r"the runs of jacobi/zoh/task_space at step 0\.0001 s would all fail before their first "
     r"step: .*sim2_closed_loop\.toml: controller 'task_space' needs system input "
     r"connector\(s\) u1, u2"),
    (["--step-sizes", "1e-4", "--algorithms", "jacobi,implicit"],
     r"the runs of implicit/zoh at step 0\.0001 s would all fail before their first step: "
     r".*algorithm 'implicit' would iterate the .*'controller'"),
    (["--step-sizes", "1e-4,2e-4"],
     r"--step-sizes 0\.0002: the controller FMU 'controller' samples every 0\.0001 s \(its "
     r"parameter controller\.period\), which is no whole number of 0\.0002 s steps: .*"
     r"--param controller\.period=P"),
    (["--step-sizes", "1e-4,2e-4", "--param", "controller.period=1e-4,2e-4"],
     r"--step-sizes 0\.0002: the controller FMU 'controller' samples every 0\.0001 s"),
])
def test_a_sweep_whose_runs_would_all_fail_is_refused_before_a_cluster(fmus, tmp_path, capsys,
                                                                        more, words):
    import time

    out = tmp_path / "s"
    t0 = time.perf_counter()
    assert _closed_loop_sweep(out, *more) == 2  # was: exit 1, a grid of failed rows
    took = time.perf_counter() - t0
    line = _one_error_line(capsys)
    assert re.fullmatch("robocosim: error: " + words + ".*", line), line
    assert not (out / "runs.csv").exists() and took < 5  # no cluster was started


def test_a_robustness_study_whose_runs_would_all_fail_is_refused(fmus, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["robustness", str(CLOSED), "--controller", "task_space", "--step-sizes",
                 "1e-4", "--stop-time", "0.06", "--vary", "arm.m2=0.5:1", "--criterion",
                 "max_task_error_mm<=20", "--output-dir", str(out)]) == 2
    assert ("the runs of jacobi/zoh/task_space at step 0.0001 s would all fail before their "
            "first step" in _one_error_line(capsys))
    assert not out.exists()


def test_the_controller_fmus_period_set_by_param_runs_at_a_longer_step(scheduler, tmp_path,
                                                                       capsys):
    """--param controller.period sets the controller FMU's own parameter (it was refused:
    "no controller"); the sweep's run is the run `robocosim run --set` makes."""
    out = tmp_path / "s"
    assert main(["sweep", str(CLOSED), "--stop-time", "0.01", "--no-margin", "--no-bisect",
                 "--scheduler", scheduler, "--output-dir", str(out), "--step-sizes", "2e-4",
                 "--param", "controller.period=2e-4"]) == 0, capsys.readouterr().err
    with (out / "runs.csv").open() as f:
        (row,) = list(__import__("csv").DictReader(f))
    assert row["status"] == "ok", row["error"]
    single = tmp_path / "one"
    assert main(["run", str(CLOSED), "--stop-time", "0.01", "--step-size", "2e-4", "--set",
                 "controller.period=2e-4", "--no-plots", "--output-dir", str(single)]) == 0
    metrics = json.loads((single / "metrics.json").read_text())
    assert metrics["completed"] and metrics["steps"] == 50
    assert float(row["max_task_error_mm"]) == metrics["max_task_error_mm"]
    assert float(row["max_voltage_V"]) == metrics["max_voltage_V"]


# -- 4. --reference on the closed-loop SSD with the Python controller in the FMU's place ------

def test_the_reference_of_the_closed_loop_ssd_with_the_python_controller(fmus, tmp_path):
    """The plant is the motor and the arm once the controller component is replaced: the
    reference integrates it, and agrees with the co-simulation exactly as closely as it does
    for sim2_task_space (the same plant, controller and samples)."""
    from fmpy.util import read_csv

    metrics, references = {}, {}
    for name in ("sim2_task_space", "sim2_closed_loop_python"):
        out = tmp_path / name
        assert main(["run", str(SCENARIOS / f"{name}.toml"), "--stop-time", "0.2",
                     "--reference", "--no-plots", "--output-dir", str(out)]) == 0
        metrics[name] = json.loads((out / "metrics.json").read_text())
        references[name] = read_csv(str(out / "reference.csv"))
    ours, theirs = metrics["sim2_closed_loop_python"], metrics["sim2_task_space"]
    assert 0 < ours["cosim_error_mm"] < 0.01  # 0.1 ms Jacobi: a few micrometres
    assert ours["cosim_error_mm"] == pytest.approx(theirs["cosim_error_mm"], rel=1e-9)
    a, b = references["sim2_closed_loop_python"], references["sim2_task_space"]
    for column in ("time", "x", "y", "i1", "i2", "u1", "u2"):
        assert a[column] == pytest.approx(b[column], rel=1e-12, abs=1e-12), column


def test_the_reference_of_a_controller_fmu_is_refused_before_the_run(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", str(CLOSED), "--reference", "--no-plots", "--output-dir",
                 str(out)]) == 2
    line = _one_error_line(capsys)
    assert ("reference: the monolithic model has no counterpart for component(s) "
            "'controller' of " in line and "[controller] replaces = 'controller'" in line)
    assert not out.exists()  # refused before the run (it was: after 2 s of it)


# -- 5. a controller FMU's metrics compare like with like ----------------------------------

def _run_metrics(tmp_path, name, *more, stop="0.2"):
    from fmpy.util import read_csv

    out = tmp_path / name
    assert main(["run", str(SCENARIOS / f"{name}.toml"), "--stop-time", stop, "--no-plots",
                 "--output-dir", str(out), *more]) == 0
    return json.loads((out / "metrics.json").read_text()), read_csv(str(out / "results.csv"))


def _task_error_mm(r, x_d, y_d):
    import numpy as np

    return 1e3 * np.hypot(r["x"] - x_d, r["y"] - y_d)


def test_a_controller_fmu_runs_task_error_is_the_arm_at_t_k_against_the_path_at_t_k(fmus,
                                                                                    tmp_path):
    """Plain Jacobi: the FMU's sample at t_k is in row k+1. The task error is computed here
    from the arm's recorded position and the controller's nominal path (Circle, eq. 33's
    X_d) at the same instants, never from the FMU's outputs."""
    import numpy as np
    from robocosim.models.trajectory import Circle

    m, r = _run_metrics(tmp_path, "sim2_closed_loop")
    path = Circle()  # the task_space law's path (the FMU's defaults: Simulation 2)
    xd, yd = np.array([path(t)[0] for t in r["time"]]).T
    e = _task_error_mm(r, xd, yd)[:-1]  # the last point: the FMU made no sample there
    assert m["max_task_error_mm"] == pytest.approx(float(e.max()), rel=1e-9)
    assert m["rms_task_error_mm"] == pytest.approx(float(np.sqrt(np.mean(e ** 2))), rel=1e-9)
    as_recorded = _task_error_mm(r, r["x_d"], r["y_d"])  # row k's path is t_(k-1)'s
    assert abs(float(np.sqrt(np.mean(as_recorded ** 2))) - m["rms_task_error_mm"]) > 1e-3
    assert m["controller_signals"].startswith("controller FMU 'controller': its sample at "
                                              "t_k (recorded in row k+1: ")


def test_the_controller_fmu_first_has_the_python_controllers_metrics(fmus, tmp_path):
    """Stepped first, the FMU drives the plant from t_k as the Python controller does (the
    plant equal to the last bit): its metrics are sim2_task_space's, over the points the
    FMU sampled, computed here from sim2_task_space's own recording."""
    import numpy as np

    m, _ = _run_metrics(tmp_path, "sim2_closed_loop_controller_first")
    _, py = _run_metrics(tmp_path, "sim2_task_space")
    py = py[:-1]
    e = _task_error_mm(py, py["x_d"], py["y_d"])
    late = py["time"] >= 0.05
    current = np.hypot(py["i1"] - py["i1_d"], py["i2"] - py["i2_d"])[late]
    assert m["max_task_error_mm"] == pytest.approx(float(e.max()), rel=1e-12)
    assert m["rms_task_error_mm"] == pytest.approx(float(np.sqrt(np.mean(e ** 2))), rel=1e-12)
    assert m["max_current_error_after_50ms_A"] == pytest.approx(float(current.max()),
                                                                rel=1e-12)
    assert m["max_voltage_V"] == pytest.approx(
        float(np.maximum(abs(py["u1"]), abs(py["u2"])).max()), rel=1e-12)


def test_a_controller_fmu_recorded_every_other_step_says_what_it_compares(fmus, tmp_path):
    import numpy as np

    m, r = _run_metrics(tmp_path, "sim2_closed_loop", "--record-every", "2", stop="0.05")
    e = _task_error_mm(r, r["x_d"], r["y_d"])
    assert m["max_task_error_mm"] == pytest.approx(float(e.max()), rel=1e-12)
    assert "as recorded, its sample at t_(k-1) against the plant at t_k (record_every = 2" \
        in m["controller_signals"]
    assert "controller_signals" not in _run_metrics(tmp_path, "sim2_task_space",
                                                    stop="0.01")[0]
    assert np.isfinite(e).all()


# -- 6. SIGTERM on a sweep: robocosim's line only --------------------------------------------

@pytest.mark.parametrize("signame, code, says", [
    ("SIGTERM", 143, "sweep ended by SIGTERM"),
    ("SIGINT", 130, "sweep interrupted (Ctrl-C)")])
def test_sigterm_on_a_sweep_says_one_line_and_keeps_the_rows(fmus, tmp_path, signame, code,
                                                             says):
    """The cluster closed under running tasks: its workers' "... ended with CancelledError"
    warnings were printed before robocosim's line; now the line (beside the progress) is
    all, the rows done are kept and the folder is left unlocked. Ctrl-C says the same
    (before: only 'robocosim: interrupted')."""
    import select
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "s"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "robocosim", "sweep", str(SIM2),
         "--step-sizes", "1e-4,1.1e-4,1.2e-4,1.3e-4,1.4e-4,1.5e-4", "--stop-time", "0.3",
         "--no-margin", "--no-bisect", "--workers", "1", "--output-dir", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path)
    seen, end = b"", time.monotonic() + 120
    while b"| 1/6 runs" not in seen and time.monotonic() < end:
        if select.select([proc.stderr], [], [], 0.2)[0]:
            chunk = os.read(proc.stderr.fileno(), 4096)
            if not chunk:
                break
            seen += chunk
    assert b"| 1/6 runs" in seen, seen[-500:]  # the tqdm line: 1 of 6 runs done
    proc.send_signal(getattr(signal, signame))  # a run is under way on the worker
    _, rest = proc.communicate(timeout=60)
    assert proc.returncode == code
    lines = [line.strip() for line in re.split(r"[\r\n]", (seen + rest).decode())]
    said = [line for line in lines if line and not line.startswith("runs: ")]
    assert said == [f"robocosim: {says}; the rows done are in {out}/runs.csv: "
                    "the same command resumes"], said
    rows = (out / "runs.csv").read_text().splitlines()
    assert 2 <= len(rows) <= 6  # the header and the runs done, none torn
    assert not (out / LOCK_NAME).exists()


def test_a_sweep_with_the_reference_of_the_closed_loop_ssd_and_the_python_controller(
        scheduler, tmp_path, capsys):
    """--reference was refused on sim2_closed_loop_python; its rows (co-simulation and
    monolithic) are sim2_task_space's, the same plant and controller."""
    import csv

    rows = {}
    for name in ("sim2_closed_loop_python", "sim2_task_space"):
        out = tmp_path / name
        assert main(["sweep", str(SCENARIOS / f"{name}.toml"), "--step-sizes", "1e-4",
                     "--stop-time", "0.01", "--reference", "--no-margin", "--no-bisect",
                     "--scheduler", scheduler, "--output-dir", str(out)]) == 0, \
            capsys.readouterr().err
        with (out / "runs.csv").open() as f:
            rows[name] = {r["algorithm"]: r for r in csv.DictReader(f)}
    ours, theirs = rows["sim2_closed_loop_python"], rows["sim2_task_space"]
    assert set(ours) == {"jacobi", "monolithic"}
    for alg in ours:
        assert ours[alg]["status"] == "ok", ours[alg]["error"]
        for metric in ("max_task_error_mm", "max_voltage_V", "max_current_A"):
            assert float(ours[alg][metric]) == pytest.approx(float(theirs[alg][metric]),
                                                             rel=1e-12), (alg, metric)


def test_a_controller_fmu_runs_metrics_read_back_in_blocks_are_the_same(fmus, tmp_path,
                                                                        monkeypatch):
    """A run streamed to results.csv only has its metrics read back in blocks: the FMU's
    sample in the next row is taken across a block's end too."""
    from types import SimpleNamespace

    from robocosim.orchestrator.outputs import metrics as metrics_module
    from robocosim.orchestrator.system.scenario import load_scenario

    m, r = _run_metrics(tmp_path, "sim2_closed_loop", stop="0.06")
    monkeypatch.setattr(metrics_module, "CSV_BLOCK_ROWS", 7)  # 601 rows: 86 blocks
    again = metrics_module.compute_metrics(SimpleNamespace(
        results=None, results_file=tmp_path / "sim2_closed_loop" / "results.csv",
        scenario=load_scenario(CLOSED), components=json.loads(
            (tmp_path / "sim2_closed_loop" / "run.json").read_text())["fmus"],
        completed=True, stop_reason="completed", stop_time_reached=0.06, steps=600,
        wall_time=0.0))
    for key in ("max_task_error_mm", "rms_task_error_mm", "max_current_error_after_50ms_A",
                "max_joint_error_mrad", "max_voltage_V"):
        assert again[key] == pytest.approx(m[key], rel=1e-12), key
    assert again["controller_signals"] == m["controller_signals"]
