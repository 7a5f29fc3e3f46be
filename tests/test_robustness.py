"""`robocosim robustness`: margins confirmed by direct runs, Monte Carlo reproducible from
its seed, the front the best of direct runs, resumable, and mistakes refused in one line
before any cluster starts."""

import csv
import json

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.studies import runner
from robocosim.orchestrator.studies.robustness import RobustnessPlan, run_study
from robocosim.orchestrator.studies.robustness_options import (
    CRITERION_METRICS,
    parse_criterion,
    parse_vary,
)
from robocosim.orchestrator.studies.runner import make_client

SIM2 = SCENARIOS / "sim2_task_space.toml"
STOP = "0.3"  # s: long enough for the disturbance to matter, ~0.5 s a run


@pytest.fixture(scope="module")
def cluster(fmus):
    """One two-worker LocalCluster for the module: (client, scheduler address)."""
    client, local = make_client(workers=2)
    yield client, local.scheduler_address
    client.close()
    local.close()


def _csv(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _direct_run(tmp_path, name, step, *sets):
    """`robocosim run` of the same scenario and settings: the study's machinery unused."""
    out = tmp_path / name
    argv = ["run", str(SIM2), "--stop-time", STOP, "--step-size", str(step), "--no-plots",
            "--output-dir", str(out)]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 0
    return json.loads((out / "metrics.json").read_text())


def test_a_margin_is_confirmed_by_direct_runs_inside_and_outside_it(cluster, tmp_path,
                                                                   capsys):
    _, address = cluster
    out = tmp_path / "study"
    # the task error's bisection against direct runs: stability left out of the criterion
    # (at 0.2 ms the current loop is unstable: tests/test_verdict.py checks that side)
    assert main(["robustness", str(SIM2), "--step-sizes", "1e-4,2e-4",
                 "--vary", "arm.disturbance_scale=0.5:6", "--criterion",
                 "max_task_error_mm<=20", "--criterion-ignores-stability",
                 "--margin-tol", "0.05", "--stop-time", STOP,
                 "--scheduler", address, "--output-dir", str(out)]) == 0
    rows = _csv(out / "margins.csv")
    assert [r["step_size"] for r in rows] == ["0.0001", "0.0002"]
    for r in rows:
        assert r["kind"] == "bisected" and r["parameter"] == "arm.disturbance_scale"
        inside, outside = float(r["largest_passing"]), float(r["smallest_failing"])
        assert float(r["margin"]) == inside
        assert 0.5 < inside < outside < 6 and outside - inside <= 0.05 * 5.5
        h = float(r["step_size"])
        ok = _direct_run(tmp_path, f"in{h}", h, f"arm.disturbance_scale={inside!r}")
        bad = _direct_run(tmp_path, f"out{h}", h, f"arm.disturbance_scale={outside!r}")
        assert ok["completed"] and ok["max_task_error_mm"] <= 20 < bad["max_task_error_mm"]
    assert (out / "margins_vs_step.png").stat().st_size > 5000
    assert (out / "report.html").exists()


def test_a_range_end_that_fails_or_passes_is_said_not_bisected(cluster, tmp_path):
    client, _ = cluster
    plan = RobustnessPlan(SIM2, [1e-4], parse_vary(["arm.disturbance_scale=20:30",
                                                    "controller.length_factor=1.0:1.3"]),
                          [parse_criterion("max_task_error_mm<=20")], stop_time=0.3)
    result = run_study(plan, tmp_path, client, progress=False, log=lambda m: None)
    rows = {r["parameter"]: r for r in _csv(tmp_path / "margins.csv")}
    below, above = rows["arm.disturbance_scale"], rows["controller.length_factor"]
    assert below["kind"] == "below_lo" and below["margin"] == "< 20"
    assert below["largest_passing"] == "" and below["runs"] == "2"  # no number, no bisection
    assert above["kind"] == "at_least_hi" and above["margin"] == ">= 1.3"
    ran = {json.dumps(json.loads(r["params"])): float(r["max_task_error_mm"])
           for r in result["rows"]}
    assert ran['{"arm.disturbance_scale": 20.0}'] > 20  # LO itself fails
    assert ran['{"controller.length_factor": 1.3}'] <= 20  # HI itself passes


def _mc_plan(seed):
    return RobustnessPlan(SIM2, [1e-4], parse_vary(["arm.disturbance_scale=0:3",
                                                    "controller.motor_factor=0.6:1.2"]),
                          [parse_criterion("max_task_error_mm<=15")], samples=4, seed=seed,
                          stop_time=0.1, margins=False)


def test_monte_carlo_is_reproducible_from_its_seed(cluster, tmp_path):
    client, _ = cluster
    quiet = {"progress": False, "log": lambda m: None}
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        run_study(_mc_plan(seed), tmp_path / name, client, **quiet)
    a, b, c = ((tmp_path / n / "samples.csv").read_text() for n in "abc")
    assert a == b and a != c
    rows = _csv(tmp_path / "a" / "samples.csv")
    # the draws are numpy's PCG64 uniform draws of that seed, in --vary order
    expected = np.random.Generator(np.random.PCG64(7)).uniform([0, 0.6], [3, 1.2], (4, 2))
    drawn = [[float(r["arm.disturbance_scale"]), float(r["controller.motor_factor"])]
             for r in rows]
    assert drawn == expected.tolist()
    summary, = _csv(tmp_path / "a" / "monte_carlo.csv")
    errors = sorted(float(r["max_task_error_mm"]) for r in rows)
    assert float(summary["max_task_error_mm_q50"]) in errors
    assert float(summary["max_task_error_mm_q05"]) == errors[0]
    assert float(summary["fraction_meeting"]) == sum(e <= 15 for e in errors) / 4
    assert (tmp_path / "a" / "monte_carlo_band.png").stat().st_size > 5000


def test_the_front_is_the_best_direct_run_and_a_second_command_runs_nothing(
        cluster, tmp_path, capsys, monkeypatch):
    _, address = cluster
    out = tmp_path / "front"
    argv = ["robustness", str(SIM2), "--step-sizes", "1e-4", "--front",
            "controller.lambda=4,8", "--criterion", "max_task_error_mm<=20",
            "--stop-time", STOP, "--scheduler", address, "--output-dir", str(out)]
    assert main(argv) == 0
    assert "(2 new run(s))" in capsys.readouterr().out
    row, = _csv(out / "front.csv")
    direct = {lam: _direct_run(tmp_path, f"l{lam}", 1e-4, f"controller.lambda={lam}")
              ["max_task_error_mm"] for lam in (4, 8)}
    best = min(v for v in direct.values() if v <= 20)
    assert float(row["best_max_task_error_mm"]) == pytest.approx(best, rel=1e-12)
    before = (out / "runs.csv").read_text()
    # an earlier study's margin table in the folder (a --vary study): not this study's
    (out / "margins.csv").write_text("step_size,parameter,margin\n0.0001,x,1\n")
    (out / "margins_vs_step.png").write_bytes(b"\x89PNG stale")
    monkeypatch.setattr(runner, "make_client", lambda *a, **k: pytest.fail("a cluster for "
                                                                           "nothing to run"))
    assert main(argv) == 0
    assert "(0 new run(s))" in capsys.readouterr().out
    assert (out / "runs.csv").read_text() == before  # resumed: nothing ran again
    assert not (out / "margins.csv").exists() and not (out / "margins_vs_step.png").exists()


def test_an_edited_scenario_runs_again(cluster, tmp_path):
    client, _ = cluster
    system = (SCENARIOS / "systems" / "motor_arm").resolve()
    scenario = tmp_path / "sim2.toml"
    scenario.write_text(SIM2.read_text().replace('system = "systems/motor_arm"',
                                                 f'system = "{system}"'))
    quiet = {"progress": False, "log": lambda m: None}

    def study():
        plan = RobustnessPlan(scenario, [1e-4], [], [parse_criterion("max_task_error_mm<=50")],
                              front={"controller.lambda": [4.0]}, stop_time=0.05)
        return run_study(plan, tmp_path / "out", client, **quiet)

    assert study()["ran"] == 1 and study()["ran"] == 0
    scenario.write_text(scenario.read_text().replace("beta = 100.0", "beta = 20.0"))
    again = study()
    assert again["ran"] == 1  # the key holds the inputs' digest: never a stale row
    assert len(_csv(tmp_path / "out" / "runs.csv")) == 2


def test_the_criterion_metrics_are_those_a_run_measures(fmus, tmp_path):
    """Every metric metrics.py measures of a run's signals (not its bookkeeping or the
    algorithm's own statistics) is a criterion's, and nothing else."""
    from fmpy.util import read_csv
    from robocosim.orchestrator.outputs.metrics import MetricsAccumulator

    metrics = _direct_run(tmp_path, "m", 1e-4)
    assert set(CRITERION_METRICS) <= set(metrics)
    r = read_csv(str(tmp_path / "m" / "results.csv"))
    acc = MetricsAccumulator(r.dtype.names, float(r["time"][0]), float(r["time"][-1]))
    acc.add(r)
    assert set(acc.metrics()) == set(CRITERION_METRICS)


NO_CRITERION = "(no --criterion)"
MISTAKES = [
    (["--vary", "arm.m2=0.5-2"], "--vary 'arm.m2=0.5-2': expected NAME=LO:HI"),
    (["--vary", "arm.m2=2:1"], "--vary arm.m2=2:1: LO must be below HI"),
    (["--vary", "arm.m2=1:1"], "LO must be below HI"),
    (["--vary", "arm.m2=0.5:1_0"], "'1_0' is not a number as typed"),
    (["--vary", "arm.m2=0.5:inf"], "'inf' is not a finite number"),
    (["--vary", "arm.nosuch=0:1"], "arm.nosuch"),
    (["--vary", "controller.nosuch=0:1"], "nosuch"),
    (["--vary", "arm.substeps=1:3"], "arm.substeps"),
    (["--vary", "controller.robust=0:1"], "robust"),
    (["--vary", "arm.m2=0.5:1", "--vary", "arm.m2=1:2"], "--vary arm.m2: given twice"),
    (["--vary", "arm.m2=0.5:1", "--criterion", "max_task_error_mm<20"],
     "expected METRIC<=VALUE or METRIC>=VALUE"),
    (["--vary", "arm.m2=0.5:1", "--criterion", "max_task_eror_mm<=20"],
     "did you mean max_task_error_mm"),
    (["--vary", "arm.m2=0.5:1", "--criterion", "wall_time_s<=20"], "'wall_time_s' is not a"),
    (["--vary", "arm.m2=0.5:1", "--criterion", "max_task_error_mm<=abc"], "'abc' is not a"),
    (["--vary", "arm.m2=0.5:1", "--samples", "5"], "--samples 5: give --seed S too"),
    (["--vary", "arm.m2=0.5:1", "--seed", "3"], "--seed 3: only with --samples"),
    (["--vary", "arm.m2=0.5:1", "--samples", "0", "--seed", "1"], "--samples 0"),
    (["--front", "controller.lambda=abc"], "controller.lambda"),
    (["--front", "controller.lambda=4", "--vary", "controller.lambda=1:5"],
     "--vary controller.lambda and --front controller.lambda"),
    (["--vary", "arm.m2=0.5:1", "--controller", "nosuch"], "--controller nosuch"),
    (["--vary", "arm.m2=0.5:1", "--margin-tol", "0"], "--margin-tol 0"),
    (["--vary", "arm.m2=0.5:1", "--no-margins"], "--no-margins: and no --samples"),
    (["--vary", "arm.m2=0.5:1", "--algorithms", "nosuch"], "--algorithms: nosuch"),
    (["--vary", "arm.m2=0.5:1", "--controller-periods", "1.5e-4"],
     "none is a whole multiple"),
    (["--vary", "arm.m2=0.5:1", "--algorithms", "gauss-seidel", "--couplings",
      "extrapolate"], "coupling other than zoh needs the jacobi algorithm"),
    (["--vary", "arm.m2=0.5:1", "--error-metric", "steps"], "--error-metric steps"),
    (["--vary", "arm.m2=0.5:1", NO_CRITERION], "--criterion: give what a run must meet"),
    (["--vary", "arm.m2=0.5:1", "--stop-time", "0.04", "--criterion",
      "max_current_error_after_50ms_A<=1"], "would never be measured"),
    ([], "nothing to study"),
    (["--vary", "motor.qd1=0:1"], "motor.qd1 (fed by arm.qd1)"),  # as sweep --param
    (["--front", "controller.lambda=2,,4"], "--front controller.lambda=2,,4: an empty item"),
    (["--vary", "arm.m2=0.5:1", "--step-timeout", "-1"], "--step-timeout -1: seconds >= 0"),
]


@pytest.mark.parametrize("extra,words", MISTAKES, ids=[" ".join(m[0]) for m in MISTAKES])
def test_a_mistake_is_one_line_before_any_cluster(extra, words, tmp_path, capsys,
                                                  monkeypatch):
    def no_cluster(*a, **k):
        raise AssertionError("a cluster was started for a mistake")

    monkeypatch.setattr(runner, "make_client", no_cluster)
    argv = ["robustness", str(SIM2), "--step-sizes", "1e-4,2e-4", "--output-dir",
            str(tmp_path / "out"), *(e for e in extra if e != NO_CRITERION)]
    if "--criterion" not in extra and NO_CRITERION not in extra:
        argv += ["--criterion", "max_task_error_mm<=20"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("robocosim: error: "), err
    assert words in err, err
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_a_sweeps_runs_csv_is_refused_and_a_torn_row_dropped(tmp_path, capsys, monkeypatch):
    from robocosim.orchestrator.outputs.run_table import COLUMNS as SWEEP_COLUMNS
    from robocosim.orchestrator.outputs.study_table import COLUMNS, StudyTable

    monkeypatch.setattr(runner, "make_client", lambda *a, **k: pytest.fail("a cluster"))
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "runs.csv").write_text(",".join(SWEEP_COLUMNS) + "\n")
    assert main(["robustness", str(SIM2), "--step-sizes", "1e-4", "--vary", "arm.m2=0.5:1",
                 "--criterion", "max_task_error_mm<=20", "--output-dir", str(sweep)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds a sweep (runs.csv), not a robustness" in err

    given = {"run_key": "k1", "inputs": "d", "status": "ok", "error": "",
             "step_size": "0.0001", "algorithm": "jacobi", "coupling": "zoh",
             "controller": "task_space", "controller_period": "0.0001", "params": "{}",
             "repeat": "0", "phase": "margin", "worker": "w"}
    whole = [given.get(c, "1") for c in COLUMNS]  # by name: the columns may grow
    torn = tmp_path / "runs.csv"
    torn.write_text(",".join(COLUMNS) + "\n" + ",".join(whole) + "\n" + "k2,d,ok,,0.00")
    warnings = []
    table = StudyTable(torn, warn=warnings.append)
    table.close()
    assert list(table.rows) == ["k1"] and "dropped 1 torn" in warnings[0]
    assert torn.read_text().count("\n") == 2  # rewritten without the torn row
