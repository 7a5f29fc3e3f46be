"""The command line as a user meets it."""

import json

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.outputs.run_files import write_csv


def test_run_writes_results_metrics_and_plots_readable_by_fmpy(fmus, tmp_path, capsys):
    from fmpy.util import read_csv

    out = tmp_path / "sim2"
    code = main(["run", str(SCENARIOS / "sim2_task_space.toml"), "--stop-time", "0.2",
                 "--output-dir", str(out), "--reference"])
    assert code == 0
    summary = capsys.readouterr().out
    assert "max task error" in summary and "completed" in summary
    m = json.loads((out / "metrics.json").read_text())
    for key in ("max_task_error_mm", "rms_task_error_mm", "final_task_error_mm",
                "max_joint_error_mrad", "max_voltage_V", "max_current_A",
                "max_current_error_A", "completed", "stop_reason", "stop_time_reached_s",
                "steps", "wall_time_s", "cosim_error_mm"):
        assert key in m, key
    assert m["completed"] is True and m["steps"] == 2000
    r = read_csv(str(out / "results.csv"))
    assert r.dtype.names[0] == "time" and len(r) == 2001
    assert {"x", "y", "x_d", "y_d", "u1", "i1_d", "motor.tau1"} <= set(r.dtype.names)
    for png in ("task_space_path", "task_error", "joint_error", "voltages", "currents"):
        assert (out / f"{png}.png").stat().st_size > 10_000


def test_csv_round_trips_through_fmpy(tmp_path):
    import numpy as np
    from fmpy.util import read_csv

    a = np.zeros(3, dtype=[("time", float), ("arm.q1", float)])
    a["time"], a["arm.q1"] = [0, 0.1, 0.2], [1 / 3, np.pi, -2e-17]
    write_csv(tmp_path / "r.csv", a)
    b = read_csv(str(tmp_path / "r.csv"))
    assert b.dtype.names == a.dtype.names and np.array_equal(a["arm.q1"], b["arm.q1"])


def test_set_overrides_reach_the_fmu_and_the_controller(fmus, tmp_path):
    out = tmp_path / "o"
    assert main(["run", str(SCENARIOS / "sim2_task_space.toml"), "--stop-time", "0.05",
                 "--set", "arm.disturbance_scale=0", "--set", "controller.beta=50",
                 "--output-dir", str(out), "--no-plots"]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["controller"]["beta"] == 50
    assert run["start_values"]["arm.disturbance_scale"] == 0


def test_reproduce_writes_every_figure_and_the_comparison_table(fmus, tmp_path):
    out = tmp_path / "repro"
    assert main(["reproduce", "--output-dir", str(out)]) == 0
    figures = sorted(p.name for p in out.glob("fig*.png"))
    assert len(figures) == 12 and figures[0].startswith("fig01_")
    report = json.loads((out / "reproduction.json").read_text())
    assert all(c["holds"] for c in report["claims"])
    assert "135 mm" in (out / "reproduction.md").read_text()
    assert report["cosim_error_mm"] < 0.05


def test_info_and_version(fmus, capsys, motor_fmu):
    assert main(["info", str(motor_fmu)]) == 0
    text = capsys.readouterr().out
    assert "canGetAndSetFMUstate=True" in text and "N.m/A" in text
    assert main(["info", str(SCENARIOS / "systems" / "motor_arm")]) == 0
    assert "motor.tau1" in capsys.readouterr().out


def test_an_ssp_archive_with_its_fmus_inside_runs(fmus, tmp_path):
    import zipfile

    import numpy as np
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.system.scenario import Scenario

    ssd = (SCENARIOS / "systems" / "motor_arm" / "SystemStructure.ssd").read_text()
    ssd = ssd.replace("../../../fmus/build/", "resources/")
    ssp = tmp_path / "motor_arm.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(fmus["Motor"], "resources/Motor.fmu")
        z.write(fmus["TwoLinkArm"], "resources/TwoLinkArm.fmu")
    def run(system):
        return run_scenario(Scenario(path=None, system=system, stop_time=0.01, step_size=1e-3,
                                     start_values={"u1": 2.0})).results

    packed, folder = run(ssp), run(SCENARIOS / "systems" / "motor_arm")
    assert len(packed) == 11 and packed["i1"][-1] > 0.1
    for name in folder.dtype.names:
        assert np.array_equal(packed[name], folder[name]), name


def test_default_output_folder_never_overwrites_an_earlier_run(fmus, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["run", str(SCENARIOS / "torque_rigid_arm.toml"), "--stop-time", "0.01", "--no-plots"]
    assert main(args) == 0 and main(args) == 0
    assert (tmp_path / "out" / "torque_rigid_arm" / "results.csv").exists()
    assert (tmp_path / "out" / "torque_rigid_arm-2" / "results.csv").exists()


def test_an_output_folder_that_cannot_be_made_fails_before_the_run(fmus, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code = main(["run", str(SCENARIOS / "torque_rigid_arm.toml"), "--stop-time", "0.01",
                 "--output-dir", str(blocker / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "Not a directory" in err[0]


@pytest.mark.parametrize("argv, words", [
    (["run", "--stop-time", "abc", "x.toml"], "robocosim run: error: argument --stop-time: "
                                               "invalid number: 'abc' (see robocosim run "
                                               "--help)"),
    (["frobnicate"], "robocosim: error: argument command: invalid choice: 'frobnicate'"),
    (["sweep"], "robocosim sweep: error: the following arguments are required: scenario"),
])
def test_a_usage_mistake_is_one_line(argv, words, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
