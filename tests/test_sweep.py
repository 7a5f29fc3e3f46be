"""The communication-step study on Dask: rows, resuming, bisection, real workers, a lost one."""

import csv
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.studies.sweep import (
    RunTable,
    Stability,
    SweepPlan,
    make_client,
    run_sweep,
)

SIM2 = SCENARIOS / "sim2_task_space.toml"
DASK = Path(sys.executable).with_name("dask")


def _rows(out):
    with (out / "runs.csv").open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def local_client(fmus):
    client, cluster = make_client(workers=2)
    yield client
    client.close()
    cluster.close()


def test_grid_rows_carry_every_axis_and_metric_and_a_rerun_skips_them(local_client, tmp_path):
    plan = SweepPlan(SIM2, [5e-5, 1e-4], algorithms=["jacobi", "gauss-seidel"],
                     params={"arm.substeps": [1, 0]}, stop_time=0.05)
    run_sweep(plan, tmp_path, local_client, bisect_tol=None, progress=False)
    rows = _rows(tmp_path)
    assert len(rows) == 8 and len({r["run_key"] for r in rows}) == 8
    ok = [r for r in rows if '"arm.substeps": 1' in r["params"]]
    bad = [r for r in rows if '"arm.substeps": 0' in r["params"]]
    assert all(r["status"] == "ok" and r["stable"] == "True" for r in ok)
    assert all(float(r["max_task_error_mm"]) < 10 for r in ok)
    # a failing run is a row with its error, never a lost sweep
    assert all(r["status"] == "error" and "substeps" in r["error"] for r in bad)
    run_sweep(plan, tmp_path, local_client, bisect_tol=None, progress=False)
    assert len(_rows(tmp_path)) == 8  # resumed: nothing ran again


def test_maximum_stable_step_is_bracketed_to_the_tolerance(local_client, tmp_path):
    plan = SweepPlan(SIM2, [1e-4, 1e-3], stop_time=0.2)
    result = run_sweep(plan, tmp_path, local_client, bisect_tol=0.1, progress=False)
    (h_s, h_u), = result["threshold_max_stable_step"].values()
    assert 1e-4 < h_s < h_u < 1e-3
    assert h_u / h_s - 1.0 <= 0.1
    stable = Stability()
    rows = {float(r["step_size"]): r for r in RunTable(tmp_path / "runs.csv").rows.values()}
    assert stable(rows[h_s]) and not stable(rows[h_u])  # both ends are real runs
    assert (tmp_path / "max_stable_step.json").exists()
    assert (tmp_path / "stability_map.png").stat().st_size > 5000
    # the margin's root, refined by runs of the margin alone, lies in its own bracket:
    # the margin is > 0 below it and <= 0 (or not measurable) above it, on real runs
    root, = result["max_stable_step"].values()
    assert root["lo"] < root["root"] < root["hi"] and root["hi"] / root["lo"] - 1 <= 0.02
    margins = {float(r["step_size"]): r["stability_margin"]
               for r in RunTable(tmp_path / "runs.csv").rows.values()}
    assert float(margins[root["lo"]]) > 0
    assert margins[root["hi"]] == "" or float(margins[root["hi"]]) <= 0


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cluster(fmus, tmp_path):
    """A real `dask scheduler` and two `dask worker` processes on loopback."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    log = open(tmp_path / "dask.log", "w")
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], stdout=log, stderr=log, env=env,
                              start_new_session=True)]
    time.sleep(1.0)
    for _ in range(2):
        procs.append(subprocess.Popen([str(DASK), "worker", address, "--nworkers", "1",
                                       "--nthreads", "1", "--no-dashboard"], stdout=log,
                                      stderr=log, env=env, start_new_session=True))
    from dask.distributed import Client

    client = Client(address, timeout="30s")
    client.wait_for_workers(2, timeout=60)
    yield address, client, procs
    client.close()
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=30)
    log.close()


def test_sweep_runs_on_a_real_scheduler_and_workers(dask_cluster, tmp_path):
    from robocosim.orchestrator.cli.main import main

    address, _client, _procs = dask_cluster
    out = tmp_path / "out"
    assert main(["sweep", str(SIM2), "--step-sizes", "1e-4,2e-4,2.5e-4", "--algorithms",
                 "jacobi,gauss-seidel", "--stop-time", "0.05", "--scheduler", address,
                 "--no-bisect", "--output-dir", str(out)]) == 0
    rows = _rows(out)
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    assert all(float(r["stop_time_reached_s"]) == pytest.approx(0.05) for r in rows)
    assert len({r["worker"] for r in rows}) == 2  # both workers took runs


def test_sweep_survives_a_killed_worker_with_every_run_once(dask_cluster, tmp_path):
    address, client, procs = dask_cluster
    plan = SweepPlan(SIM2, [1e-4, 1.5e-4, 2e-4, 2.5e-4], algorithms=["jacobi", "gauss-seidel"],
                     repeat=2, stop_time=0.4)
    expected = {s["run_key"] for s in plan.specs()}

    def kill_when_started():
        deadline = time.time() + 120
        while time.time() < deadline:
            if (tmp_path / "runs.csv").exists() and len(_rows(tmp_path)) >= 2:
                os.killpg(procs[1].pid, signal.SIGKILL)  # a worker and its nanny, no goodbye
                return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_when_started)
    killer.start()
    run_sweep(plan, tmp_path, client, bisect_tol=None, progress=False)
    killer.join()
    assert procs[1].poll() is not None  # the worker really died
    rows = _rows(tmp_path)
    keys = [r["run_key"] for r in rows if r["phase"] == "grid"]  # then the margin's roots
    assert sorted(keys) == sorted(expected) and len(keys) == len(set(keys)) == 16
    assert len({r["run_key"] for r in rows}) == len(rows)
    assert all(r["status"] == "ok" for r in rows)


def test_a_run_takes_its_axes_start_values_controller_parameters_and_controller(fmus):
    from robocosim.orchestrator.studies.sweep import run_one

    plan = SweepPlan(SIM2, [2e-4], controllers=[None, "joint_space"],
                     params={"controller.lambda": [4.0, 8.0]}, stop_time=0.05)
    rows = {(s["controller"], s["params"]): run_one(s) for s in plan.specs()}
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows.values())
    assert all(r["steps"] == 250 for r in rows.values())  # 0.05 s at 0.2 ms
    errors = {k: r["max_task_error_mm"] for k, r in rows.items()}
    assert len(set(errors.values())) == 4  # every axis changed the run
    joint = [v for (c, _), v in errors.items() if c == "joint_space"]
    task = [v for (c, _), v in errors.items() if c == ""]
    assert min(joint) > 5 * max(task)  # the joint-space law keeps the 0.0909 |X_d| error


def test_a_sweep_resumed_with_other_thresholds_judges_its_rows_again(fmus, tmp_path):
    """Found by a trial: the rows of the first sweep kept their old verdict (|u| 71 V <=
    200 V, stable) beside a headline judged with --stable-voltage-V 50; and the headline of
    a grid whose only run is UNSTABLE said '>= 0.0001'."""
    import csv as csv_module
    import json

    from robocosim.orchestrator.cli.main import main

    out = tmp_path / "sw"
    args = ["sweep", str(SIM2), "--step-sizes", "1e-4", "--stop-time", "0.06", "--no-margin",
            "--no-bisect", "--workers", "1", "--output-dir", str(out)]
    assert main(args) == 0
    with open(out / "runs.csv", newline="") as f:
        first = list(csv_module.DictReader(f))
    assert [r["stable"] for r in first] == ["True"]
    assert main([*args, "--stable-voltage-V", "50"]) in (0, 1)
    with open(out / "runs.csv", newline="") as f:
        again = list(csv_module.DictReader(f))
    assert [r["run_key"] for r in again] == [r["run_key"] for r in first]  # no new run
    assert [r["stable"] for r in again] == ["False"]
    assert "> 50 V" in again[0]["stability_reason"]
    head = json.loads((out / "max_stable_step.json").read_text())
    text = json.dumps(head)
    assert "< 0.0001" in text and ">= 0.0001" not in text
