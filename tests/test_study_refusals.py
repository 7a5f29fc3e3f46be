"""Mistakes a new user made with the studies (a fresh-clone trial), each refused in one
line before anything runs, or judged as what it is."""

import csv

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main

SIM2 = SCENARIOS / "sim2_task_space.toml"
CLOSED = SCENARIOS / "sim2_closed_loop.toml"


def _one_line(capsys, code, *parts):
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    for p in parts:
        assert p in err, err


@pytest.mark.parametrize("folder", ["", " ", ".", "/", "~", "..", "/tmp"])
@pytest.mark.parametrize("study", [
    ["sweep", str(SIM2), "--step-sizes", "1e-4"],
    ["robustness", str(SIM2), "--step-sizes", "1e-4", "--vary", "arm.m2=0.5:1",
     "--criterion", "max_task_error_mm<=20"]], ids=["sweep", "robustness"])
def test_an_empty_output_dir_is_refused_not_the_current_folder(fmus, tmp_path, capsys,
                                                               monkeypatch, study, folder):
    monkeypatch.chdir(tmp_path)
    _one_line(capsys, main([*study, "--output-dir", folder]), "give a folder")
    assert list(tmp_path.iterdir()) == []


def test_a_controller_period_for_a_controller_fmu_is_refused(fmus, tmp_path, capsys):
    """The controller FMU samples at its own `period` parameter: the option would be
    ignored (the rows were labelled with periods that never applied)."""
    _one_line(capsys, main(["run", str(CLOSED), "--controller-period", "2e-4", "--no-plots",
                            "--output-dir", str(tmp_path / "r")]),
              "--controller-period", "no Python controller", "controller.period")
    _one_line(capsys, main(["sweep", str(CLOSED), "--step-sizes", "1e-4",
                            "--controller-periods", "1e-4,2e-4",
                            "--output-dir", str(tmp_path / "s")]),
              "--controller-periods", "no Python controller")


def test_a_sweep_of_fmus_without_state_is_judged_by_the_thresholds(vendor_fmu, tmp_path,
                                                                   capsys):
    """The margin branches a run by FMU state get/set: a vendor FMU without it gets no
    margin (said in margin_error) and is not counted unstable for that."""
    out = tmp_path / "out"
    code = main(["sweep", str(SCENARIOS / "sim2_vendor_motor.toml"), "--step-sizes", "1e-4",
                 "--no-bisect", "--stop-time", "0.08", "--workers", "1",
                 "--output-dir", str(out)])
    assert code == 0, capsys.readouterr().err
    (row,) = csv.DictReader((out / "runs.csv").open(newline=""))
    assert row["status"] == "ok" and row["stability_margin"] == ""
    assert row["margin_error"].startswith("not applicable: motor: FMU cannot get and set")
    (summary,) = csv.DictReader((out / "max_stable_step.csv").open(newline=""))
    assert summary["max_stable_step"] == "" and summary["threshold_verdict"] == ">= 0.0001"


def test_a_margin_that_is_not_monotone_is_no_number(fmus, tmp_path, capsys):
    """The light payload fails at 0.2 ms where the heavy one passes: the one-crossing
    bisection has nothing to say (it said "< 0.5" while 2 met the criterion)."""
    out = tmp_path / "rb"
    code = main(["robustness", str(SIM2), "--step-sizes", "2e-4", "--vary", "arm.m2=0.5:2",
                 "--criterion", "max_task_error_mm<=20",
                 "--criterion", "max_current_error_after_50ms_A<=1", "--stop-time", "0.2",
                 # the thresholds as written: the verdict's margin calls the heavy payload's
                 # loop unstable too (every value fails: no crossing left to test)
                 "--criterion-ignores-stability",
                 "--workers", "1", "--no-report", "--output-dir", str(out)])
    assert code == 0, capsys.readouterr().err
    (row,) = csv.DictReader((out / "margins.csv").open(newline=""))
    assert row["kind"] == "not_monotone" and row["margin"].startswith("n/a: not monotone")
    assert row["smallest_failing"] == "0.5" and row["largest_passing"] == ""


def test_report_refuses_a_missing_scenario_and_an_empty_folder(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    _one_line(capsys, main(["report", str(tmp_path / "empty")]), "an empty folder")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "metrics.json").write_text("{}")
    _one_line(capsys, main(["report", str(tmp_path / "run"), "--scenario",
                            str(tmp_path / "nosuch.toml")]), "--scenario", "file not found")
    assert not (tmp_path / "run" / "report.html").exists()
