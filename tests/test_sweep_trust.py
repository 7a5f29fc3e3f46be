"""A sweep never reports stale rows, never hangs on an option, and refuses mistakes in one
line before any cluster starts."""

import csv
import json
import socket
import time
import zipfile
from pathlib import Path

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common.errors import ScenarioError
from robocosim.orchestrator.outputs.run_table import read_rows
from robocosim.orchestrator.studies import sweep
from robocosim.orchestrator.studies.margin import MarginSettings
from robocosim.orchestrator.studies.sweep import (
    COLUMNS,
    RunTable,
    Stability,
    SweepPlan,
    input_digest,
    make_client,
    run_sweep,
)

SIM2 = SCENARIOS / "sim2_task_space.toml"
STOP = 0.01  # s: 50 steps at 0.2 ms, a few hundred ms a run


def _rows(out):
    with (out / "runs.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _strict(text):
    def refuse(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _scenario_copy(tmp_path, text=None):
    """sim2 in tmp_path, its system given by absolute path (so the copy can be edited)."""
    text = text or SIM2.read_text()
    system = (SCENARIOS / "systems" / "motor_arm").resolve()
    path = tmp_path / "sim2.toml"
    path.write_text(text.replace('system = "systems/motor_arm"', f'system = "{system}"'))
    return path


@pytest.fixture(scope="module")
def cluster(fmus):
    """One single-worker LocalCluster for the module: (client, scheduler address)."""
    client, local = make_client(workers=1)
    yield client, local.scheduler_address
    client.close()
    local.close()


# -- no stale results ------------------------------------------------------------

def test_editing_the_scenario_reruns_and_the_old_rows_no_longer_count(cluster, tmp_path,
                                                                      capsys):
    client, _ = cluster
    scenario = _scenario_copy(tmp_path)
    out = tmp_path / "out"
    plan = SweepPlan(scenario, [2e-4], stop_time=STOP)
    first = run_sweep(plan, out, client, bisect_tol=None, progress=False)
    assert first["runs"] == 1 and first["failed"] == 0
    before = _rows(out)
    run_sweep(plan, out, client, bisect_tol=None, progress=False)
    assert _rows(out) == before  # unchanged inputs: resumed, nothing ran again

    scenario.write_text(scenario.read_text().replace("beta = 100.0", "beta = 20.0"))
    second = run_sweep(plan, out, client, bisect_tol=None, progress=False)
    rows = _rows(out)
    assert len(rows) == 2 and second["runs"] == 1  # ran again; the old row stays, unused
    old, new = rows
    assert old["run_key"] != new["run_key"] and old["inputs"] != new["inputs"]
    assert old["max_task_error_mm"] != new["max_task_error_mm"]  # beta really changed
    summary = _strict((out / "max_stable_step.json").read_text())
    assert summary["inputs"] == new["inputs"] == input_digest(scenario)
    capsys.readouterr()


def test_the_key_holds_every_fmu_the_system_and_every_axis(fmus, tmp_path):
    motor = tmp_path / "Motor.fmu"
    motor.write_bytes(fmus["Motor"].read_bytes())
    scenario = _scenario_copy(tmp_path)
    scenario.write_text(scenario.read_text() + f'\n[replace]\nmotor = "{motor}"\n')
    d1 = input_digest(scenario)
    with zipfile.ZipFile(motor, "a") as z:  # a rebuilt FMU: same name, other bytes
        z.writestr("documentation/rebuilt.txt", "again")
    d2 = input_digest(scenario)
    assert d1 != d2

    # a copied system with an edited SSD is another input too
    system = tmp_path / "motor_arm"
    system.mkdir()
    ssd = (SCENARIOS / "systems" / "motor_arm" / "SystemStructure.ssd").read_text()
    fmu_dir = (SCENARIOS.parent / "fmus" / "build").resolve()
    ssd = ssd.replace("../../../fmus/build", str(fmu_dir))
    (system / "SystemStructure.ssd").write_text(ssd)
    other = tmp_path / "other.toml"
    other.write_text(SIM2.read_text().replace('"systems/motor_arm"', f'"{system}"'))
    d3 = input_digest(other)
    (system / "SystemStructure.ssd").write_text(ssd.replace('description="', 'description="x'))
    d4 = input_digest(other)
    assert d4 != d3
    (system / "values.ssv").write_text("<ssv:ParameterSet/>")  # a binding's value file
    d5 = input_digest(other)
    (system / "values.ssv").write_text("<ssv:ParameterSet name='edited'/>")
    assert len({d4, d5, input_digest(other)}) == 3

    base = SweepPlan(scenario, [1e-4], stop_time=STOP).specs()[0]
    variants = [SweepPlan(scenario, [2e-4], stop_time=STOP),
                SweepPlan(scenario, [1e-4], stop_time=2 * STOP),
                SweepPlan(scenario, [1e-4], algorithms=["gauss-seidel"], stop_time=STOP),
                SweepPlan(scenario, [1e-4], couplings=["extrapolate"], stop_time=STOP),
                SweepPlan(scenario, [1e-4], controllers=["joint_space"], stop_time=STOP),
                SweepPlan(scenario, [1e-4], params={"controller.beta": [50.0]},
                          stop_time=STOP),
                SweepPlan(scenario, [1e-4], controller_periods=[2e-4], stop_time=STOP),
                SweepPlan(scenario, [1e-4], margin=MarginSettings(0.001, 0.005),
                          stop_time=STOP),
                SweepPlan(scenario, [1e-4], margin=MarginSettings(0.001, 0.006),
                          stop_time=STOP)]
    keys = {base["run_key"]} | {v.specs()[0]["run_key"] for v in variants}
    assert len(keys) == 1 + len(variants)
    assert SweepPlan(scenario, [1e-4], repeat=2, stop_time=STOP).specs()[1]["run_key"] \
        not in keys


# -- runs.csv read strictly --------------------------------------------------------

def _table_with(tmp_path, n):
    table = RunTable(tmp_path / "runs.csv")
    for i in range(n):
        table.add({"run_key": f"k{i}", "inputs": "d", "status": "ok", "stable": True,
                   "error": "", "step_size": 1e-4 * (i + 1), "repeat": 0, "phase": "grid",
                   "max_task_error_mm": float("nan"), "max_voltage_V": float("inf")})
    table.close()
    return tmp_path / "runs.csv"


def test_a_torn_last_row_is_dropped_with_one_warning_and_the_file_repaired(tmp_path):
    path = _table_with(tmp_path, 3)
    text = path.read_text()
    assert "nan" not in text.lower() and "inf" not in text.lower()  # strict cells
    path.write_text(text[:-7])  # killed mid-write: a partial last line
    warnings = []
    rows = read_rows(path, warnings.append)
    assert sorted(rows) == ["k0", "k1"]
    assert len(warnings) == 1 and "torn" in warnings[0] and "run again" in warnings[0]
    assert read_rows(path, warnings.append).keys() == rows.keys() and len(warnings) == 1
    table = RunTable(path)  # appending after the repair: no row glued to the fragment
    table.add({"run_key": "k2", "inputs": "d", "status": "ok", "step_size": 3e-4,
               "repeat": 0})
    table.close()
    assert [r["run_key"] for r in _rows(tmp_path)] == ["k0", "k1", "k2"]
    assert all(len(r) == len(COLUMNS) and None not in r for r in _rows(tmp_path))


def test_a_row_with_fewer_fields_is_dropped_too(tmp_path):
    path = _table_with(tmp_path, 2)
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:-1]) + lines[-1].split(",", 3)[0] + ",d,ok\r\n")
    warnings = []
    assert list(read_rows(path, warnings.append)) == ["k0"] and len(warnings) == 1


def test_a_runs_csv_of_another_version_is_refused_not_half_parsed(tmp_path):
    path = tmp_path / "runs.csv"
    old = [c for c in COLUMNS if c != "inputs"]  # the header before the inputs' digest
    path.write_text(",".join(old) + "\r\n" + ",".join("1" for _ in old) + "\r\n")
    with pytest.raises(ScenarioError, match="header.*move it aside"):
        RunTable(path)
    assert path.read_text().startswith("run_key,status")  # left as it was


def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path):
    first = RunTable(tmp_path / "runs.csv")
    try:
        with pytest.raises(ScenarioError, match="another sweep is writing"):
            RunTable(tmp_path / "runs.csv")
    finally:
        first.close()
    RunTable(tmp_path / "runs.csv").close()  # free again once the first is done


def test_a_torn_row_of_a_real_sweep_is_run_again(cluster, tmp_path, capsys):
    client, _ = cluster
    plan = SweepPlan(SIM2, [2e-4, 2.5e-4], stop_time=STOP)
    run_sweep(plan, tmp_path, client, bisect_tol=None, progress=False)
    before = {r["run_key"]: r for r in _rows(tmp_path)}
    text = (tmp_path / "runs.csv").read_text()
    (tmp_path / "runs.csv").write_text(text[: text.rstrip().rfind(",")])  # cut mid-row
    capsys.readouterr()
    result = run_sweep(plan, tmp_path, client, bisect_tol=None, progress=False)
    err = capsys.readouterr().err
    assert err.count("robocosim: warning:") == 1 and "dropped 1 torn" in err
    assert "Traceback" not in err
    after = {r["run_key"]: r for r in _rows(tmp_path)}
    assert after.keys() == before.keys() and result["runs"] == 2 and result["failed"] == 0
    assert all(after[k]["status"] == "ok" for k in after)


# -- bisection always ends ---------------------------------------------------------

@pytest.mark.timeout(10)
def test_bisection_ends_even_below_its_resolution(fmus, tmp_path, monkeypatch):
    """Before the fix, a tolerance of 0 (or below 6 digits) reran the same midpoint forever."""
    calls = []

    def fake_execute(client, task, specs, table, progress, judge):  # stable below 3.3e-4
        calls.append(len(specs))
        for s in specs:
            ok = s["step_size"] < 3.3e-4
            table.add({**s, "status": "ok", "max_task_error_mm": 1.0 if ok else 1e6})

    monkeypatch.setattr(sweep, "execute", fake_execute)
    plan = SweepPlan(SIM2, [1e-4, 1e-3], stop_time=STOP)
    table = RunTable(tmp_path / "runs.csv")
    fake_execute(None, None, plan.specs(), table, None, None)
    for tol in (0.0, 1e-12):
        (h_s, h_u), = sweep.max_stable_steps(plan, table, None, Stability(), tol,
                                             lambda m: None).values()
        assert h_s < 3.3e-4 <= h_u and h_u / h_s - 1 < 1e-5
    table.close()
    assert len(calls) - 1 <= 2 * sweep.MAX_BISECT_ROUNDS


# -- refused before working, in one line -------------------------------------------

REFUSED = [
    (["--couplings", "input-derivatives"], "--couplings input-derivatives: no FMU of"),
    (["--no-margin", "--margin-at", "0.05"], "--no-margin with --margin-at"),
    (["--workers", "0"], "--workers 0: must be between 1 and"),
    (["--workers", "-1"], "--workers -1: must be between 1 and"),
    (["--workers", "100000"], "--workers 100000: must be between 1 and"),
    (["--bisect-tol", "0"], "--bisect-tol 0.0: must be a finite number > 0"),
    (["--bisect-tol", "-0.1"], "--bisect-tol -0.1: must be a finite number > 0"),
    (["--bisect-tol", "nan"], "--bisect-tol nan: must be a finite number > 0"),
    (["--bisect-tol", "1e-9"], "--bisect-tol 1e-09: must be at least 1e-05"),
    (["--no-bisect", "--bisect-tol", "0.1"], "--bisect-tol and --no-bisect contradict"),
    (["--repeat", "0"], "--repeat 0: must be between 1 and 1000"),
    (["--repeat", "1000000000"], "--repeat 1000000000: must be between 1 and 1000"),
    (["--stable-task-error-mm", "-1"], "--stable-task-error-mm -1.0: must be a finite"),
    (["--stable-voltage-V", "inf"], "--stable-voltage-V inf: must be a finite"),
    (["--stable-current-error-A", "nan"], "--stable-current-error-A nan: must be a finite"),
    (["--stop-time", "nan"], "--stop-time nan: must be finite and after"),
    (["--stop-time", "inf"], "--stop-time inf: must be finite and after"),
    (["--stop-time", "0"], "--stop-time 0.0: must be finite and after"),
    (["--step-sizes", "nan"], "--step-sizes 'nan': nan is not a finite number > 0"),
    (["--step-sizes", "1e-4,inf"], "--step-sizes '1e-4,inf': inf is not a finite number"),
    (["--step-sizes=-1e-4"], "--step-sizes '-1e-4': -0.0001 is not a finite number"),
    (["--step-sizes", "0.5"], "step 0.5 s is longer than the run (0 to 0.01 s)"),
    (["--step-sizes", "1e-12"], "step 1e-12 s makes 1e+10 steps from 0 to 0.01 s"),
    (["--stop-time", "1e300"], "makes 5e+303 steps from 0 to 1e+300 s, more than 1e+07"),
    (["--param", "arm.nosuch=1"], "--param arm.nosuch: "),
    (["--param", "nosuch=1"], "--param nosuch: expected instance.variable"),
    (["--param", "motor.i1=1"], "--param motor.i1: motor.i1 is output and cannot be set"),
    (["--param", "arm.substeps=1.5"], "--param arm.substeps (arm.substeps) is Integer: got 1.5"),
    (["--param", "controller.nosuch=1"], "has no parameter(s) nosuch"),
    (["--param", "controller.gamma=0.001"], "--param controller.gamma=0.001"),
    (["--param", "controller.robust=False"], "controller.robust='False' (controller "
                                             "task_space): robust takes a boolean"),
    (["--param", "controller.robust=no"], "robust takes a boolean (true or false)"),
    (["--param", "controller.beta=true"], "controller.beta=True (controller task_space): "
                                          "beta takes a number"),
    (["--param", "controller.beta=1", "--param", "controller.beta=2"], "given twice"),
    (["--param", "q1_start"], "--param 'q1_start': expected NAME=V1,V2"),
    (["--controller", "nosuch"], "--controller nosuch: unknown controller 'nosuch'"),
    (["--algorithms", "gauss-seidel", "--couplings", "extrapolate"],
     "coupling other than zoh needs the jacobi algorithm; add zoh or jacobi"),
    (["--algorithms", "gauss-seidel,jacobi", "--couplings", "extrapolate"],
     "--algorithms gauss-seidel with --couplings extrapolate: coupling other than zoh"),
    (["--algorithms", "leapfrog"], "--algorithms: leapfrog not one of"),
    (["--scheduler", "localhost"], "--scheduler 'localhost': expected SCHEME://HOST:PORT"),
    (["--scheduler", "tcp://host"], "--scheduler 'tcp://host': expected SCHEME://HOST:PORT"),
    (["--scheduler", "host:abc"], "--scheduler 'host:abc': expected SCHEME://HOST:PORT"),
    (["--scheduler", "tcp://host:abc"], "port 'abc' is not a number from 1 to 65535"),
    (["--scheduler", "tcp://host:0"], "port '0' is not a number from 1 to 65535"),
    (["--scheduler", "http://host:80"], "scheme 'http' is not one of"),
    (["--scheduler", "tcp://127.0.0.1:8786", "--scheduler-timeout", "0"],
     "--scheduler-timeout 0.0: must be a finite number > 0"),
    (["--controller-periods", "1.5e-4"], "--controller-periods: period 0.00015 s is no whole "
                                         "multiple of any step of --step-sizes (0.0002)"),
    (["--controller-periods", "0"], "--controller-periods '0': 0.0 is not a finite number"),
    (["--controller-periods", "nan"], "--controller-periods 'nan': nan is not a finite"),
    (["--controller-periods", "0.5"], "--controller-periods: period 0.5 s is longer than the "
                                      "run (0 to 0.01 s)"),
    (["--margin-at", "0.05"], "--margin-at 0.05 + --margin-window 0.01 s end at 0.06 s, after "
                              "the run's stop time 0.01 s"),
    (["--margin-at", "0.001", "--margin-window", "1e-3"],
     "--margin-window 0.001 s: fewer than 20 steps of 0.0002 s"),
    (["--margin-at", "0", "--margin-window", "0.005"], "--margin-at 0.0: must be a finite"),
    (["--margin-at", "0.001", "--margin-window", "0.005", "--margin-perturbation", "0.1"],
     "--margin-perturbation 0.1: at most 1e-3"),
    (["--margin-perturbation", "nan"], "--margin-perturbation nan: must be a finite number"),
    (["--margin-tol", "0"], "--margin-tol 0.0: must be a finite number > 0"),
    (["--margin-tol", "1e-9"], "--margin-tol 1e-09: must be at least 1e-05"),
    (["--algorithms", "jacobi,,gauss-seidel"], "--algorithms jacobi,,gauss-seidel: an "
                                               "empty item"),
    (["--param", "arm.m2=1,,2"], "--param arm.m2=1,,2: an empty item"),
    (["--step-timeout", "-1"], "--step-timeout -1: seconds >= 0"),
]


@pytest.mark.timeout(20)
@pytest.mark.parametrize("extra, message", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_a_mistaken_option_is_one_line_before_any_cluster(fmus, tmp_path, capsys, monkeypatch,
                                                          extra, message):
    def no_cluster(*a, **k):
        raise AssertionError("a cluster was started for a refused option")

    monkeypatch.setattr(sweep, "make_client", no_cluster)
    args = ["sweep", str(SIM2), "--step-sizes", "2e-4", "--stop-time", str(STOP),
            "--output-dir", str(tmp_path / "out")]
    for option in extra:  # an option given in `extra` replaces the default
        option = option.split("=", 1)[0]
        if option in args:
            j = args.index(option)
            del args[j:j + 2]
    t0 = time.perf_counter()
    code = main(args + extra)
    took = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("robocosim: error: ") and message in err
    assert took < 2.0


def test_a_sweep_whose_runs_all_fail_exits_1(cluster, tmp_path, capsys):
    _, address = cluster
    out = tmp_path / "out"
    code = main(["sweep", str(SIM2), "--step-sizes", "2e-4,2.5e-4", "--stop-time", str(STOP),
                 "--param", "arm.substeps=0", "--scheduler", address, "--output-dir", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert "every run of the sweep failed (2 of 2)" in err and "Traceback" not in err
    assert all(r["status"] == "error" and "substeps" in r["error"] for r in _rows(out))


def test_some_failed_runs_are_rows_not_an_exit_code(cluster, tmp_path, capsys):
    _, address = cluster
    code = main(["sweep", str(SIM2), "--step-sizes", "2e-4", "--stop-time", str(STOP),
                 "--param", "arm.substeps=1,0", "--scheduler", address, "--no-bisect",
                 "--output-dir", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    assert sorted(r["status"] for r in _rows(tmp_path)) == ["error", "ok"]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.timeout(20)
def test_an_unreachable_scheduler_fails_within_its_timeout(fmus, tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.perf_counter()
    code = main(["sweep", str(SIM2), "--step-sizes", "2e-4", "--stop-time", str(STOP),
                 "--scheduler", address, "--scheduler-timeout", "1",
                 "--output-dir", str(tmp_path)])
    took = time.perf_counter() - t0
    err = capsys.readouterr().err
    said = [line for line in err.splitlines() if not line.startswith("robocosim: note:")]
    assert code == 2 and len(said) == 1, err  # (a note: these runs are too short to judge)
    assert f"--scheduler {address}: no Dask scheduler answered within 1 s" in err
    assert took < 5.0


@pytest.mark.timeout(30)
def test_a_scheduler_without_workers_is_refused_not_waited_on_forever(fmus, tmp_path, capsys):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=True, dashboard_address=":0") as empty:
        code = main(["sweep", str(SIM2), "--step-sizes", "2e-4", "--stop-time", str(STOP),
                     "--scheduler", empty.scheduler_address, "--scheduler-timeout", "1",
                     "--output-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "the scheduler has no worker after 1 s" in err


def test_sweep_and_reproduce_help_say_what_they_do_and_their_exit_codes(capsys):
    for command, says in (("sweep", "maximum stable step"), ("reproduce", "Section 5")):
        with pytest.raises(SystemExit) as stop:
            main([command, "--help"])
        assert stop.value.code == 0
        text = capsys.readouterr().out
        assert says in text and "exit codes:" in text and "  2 " in text
    import argparse

    from robocosim.orchestrator.cli.main import make_parser

    sub = next(a for a in make_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for command in ("sweep", "reproduce"):
        for action in sub.choices[command]._actions:
            assert action.help, f"{command} {action.option_strings or action.dest}: no help"


def test_summary_json_is_strict(tmp_path):
    assert sweep.strict_json({"a": float("nan"), "b": [float("inf"), 1.0]}) \
        == '{\n  "a": null,\n  "b": [\n    null,\n    1.0\n  ]\n}\n'


@pytest.mark.timeout(10)
def test_an_output_dir_that_is_a_file_is_refused_before_any_cluster(fmus, tmp_path, capsys,
                                                                    monkeypatch):
    monkeypatch.setattr(sweep, "make_client", lambda *a, **k: pytest.fail("cluster started"))
    (tmp_path / "taken").write_text("")
    code = main(["sweep", str(SIM2), "--step-sizes", "2e-4", "--output-dir",
                 str(tmp_path / "taken")])
    err = capsys.readouterr().err
    assert code == 2 and err == f"robocosim: error: --output-dir {str(tmp_path / 'taken')!r}: " \
                                "is a file, not a folder\n"


@pytest.mark.timeout(10)
def test_reproduce_refuses_a_scenario_folder_without_its_five_cases_before_any_run(
        tmp_path, capsys):
    (tmp_path / "sim2_task_space.toml").write_text(SIM2.read_text())
    code = main(["reproduce", "--scenarios", str(tmp_path), "--output-dir",
                 str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "missing torque_rigid_arm.toml" in err and "sim2_task_space" not in err
    assert not (tmp_path / "out").exists()  # nothing was run or written
    assert main(["reproduce", "--scenarios", str(tmp_path / "none")]) == 2
    assert "folder not found" in capsys.readouterr().err


def test_reproduce_claims_with_a_missing_metric_do_not_hold_instead_of_crashing():
    from robocosim.orchestrator.studies.reproduce import CASES, evaluate_claims

    metrics = {case: {"max_task_error_mm": 10.0, "min_task_error_mm": 95.0,
                      "max_joint_error_mrad": 1.0, "rms_task_error_first_half_mm": 2.0,
                      "rms_task_error_second_half_mm": 1.0, "final_task_error_mm": 1.0,
                      "max_voltage_V": 50.0, "max_current_A": 2.0,
                      "max_current_error_after_50ms_A": 0.01, "completed": True,
                      "stop_reason": ""} for case in CASES}
    metrics["sim2_task_space"]["max_current_error_after_50ms_A"] = None  # a run cut short
    claims = {c["claim"]: c for c in evaluate_claims(metrics)}
    late = claims["Current tracking error small after the first 50 ms (< 0.1 A)"]
    assert late["holds"] is False and late["ours"] == "nan A"


def test_a_mixed_grid_leaves_out_only_the_pairs_that_cannot_run_and_says_so(fmus):
    from robocosim.orchestrator.studies.checks import check_plan
    from robocosim.orchestrator.system.scenario import load_scenario

    plan = SweepPlan(SIM2, [2e-4], algorithms=["jacobi", "gauss-seidel"],
                     couplings=["zoh", "extrapolate"], stop_time=STOP)
    notes = check_plan(plan, load_scenario(SIM2))
    assert notes == ["left out of the grid: gauss-seidel/extrapolate (coupling other than "
                     "zoh needs the jacobi algorithm)"]
    pairs = {(s["algorithm"], s["coupling"]) for s in plan.specs()}
    assert pairs == {("jacobi", "zoh"), ("gauss-seidel", "zoh"), ("jacobi", "extrapolate")}


def test_a_run_too_short_to_judge_its_current_loop_is_not_stable():
    from robocosim.orchestrator.studies.sweep import Stability

    row = {"status": "ok", "max_task_error_mm": "3.5", "max_voltage_V": "40",
           "max_current_A": "0.9", "max_current_error_after_50ms_A": ""}
    assert Stability()(row) is False
    assert Stability()({**row, "max_current_error_after_50ms_A": "0.02"}) is True
    rigid = {"status": "ok", "max_task_error_mm": "3.5", "max_voltage_V": "",
             "max_current_A": "", "max_current_error_after_50ms_A": ""}
    assert Stability()(rigid) is True  # no currents: nothing to judge there


def test_an_edited_controller_source_is_a_new_run(fmus):
    """The run key digests robocosim's own source too: a sweep after editing a controller
    runs again instead of answering from the rows of the old code."""
    import robocosim.controllers as controllers

    before = sweep.input_digest(SIM2)
    probe = Path(controllers.__file__).parent / "_edit_probe.py"
    try:
        probe.write_text("# an edit to the controllers\n")
        sweep.code_digest.cache_clear()
        after = sweep.input_digest(SIM2)
    finally:
        probe.unlink()
        sweep.code_digest.cache_clear()
    assert after != before and sweep.input_digest(SIM2) == before
