"""A new user's mistakes, each honoured exactly or refused by name: a controller period, an
interrupted reference, a file of another kind."""

from __future__ import annotations

import json

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main


def _scenario(tmp_path, period):
    text = (SCENARIOS / "sim2_task_space.toml").read_text()
    text = text.replace("period = 1e-4", f"period = {period}").replace(
        '"systems/motor_arm"', f'"{SCENARIOS}/systems/motor_arm"')
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_a_new_step_with_a_period_not_at_the_step_is_refused(fmus, tmp_path, capsys):
    """period 2e-4 at a 1e-4 step (every 2nd step): --step-size 1.5e-4 alone would have
    made the controller sample at 1.5e-4, silently."""
    code = main(["run", str(_scenario(tmp_path, "2e-4")), "--step-size", "1.5e-4",
                 "--stop-time", "0.01", "--no-plots", "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "controller samples every 0.0002 s, not at its step (0.0001 s)" in err
    assert "--controller-period" in err


def test_a_period_at_the_step_follows_it_and_says_so(fmus, tmp_path, capsys):
    """period = step: the controller follows --step-size; the summary and run.json say the
    period it ran at, as given (3e-4, not 0.00030000000000000003)."""
    out = tmp_path / "o"
    assert main(["run", str(_scenario(tmp_path, "1e-4")), "--step-size", "2e-4",
                 "--stop-time", "0.01", "--no-plots", "--output-dir", str(out)]) == 0
    assert "controller task_space every 0.0002 s, step 0.0002 s" in capsys.readouterr().out
    out2 = tmp_path / "o2"
    assert main(["run", str(_scenario(tmp_path, "1e-4")), "--controller-period", "3e-4",
                 "--stop-time", "0.01", "--no-plots", "--output-dir", str(out2)]) == 0
    run = json.loads((out2 / "run.json").read_text())
    assert repr(run["controller_period_s"]) == "0.0003"


def test_an_interrupted_reference_is_said_in_the_metrics(fmus, tmp_path, monkeypatch, capsys):
    """Ctrl-C or SIGTERM while --reference integrates (after the co-simulation's files are
    written): metrics.json says the reference was not computed (before: nothing said it)."""
    from robocosim.orchestrator.studies import reference

    def interrupted(sc):
        raise KeyboardInterrupt

    monkeypatch.setattr(reference, "run_reference", interrupted)
    out = tmp_path / "o"
    code = main(["run", str(SCENARIOS / "sim2_task_space.toml"), "--reference",
                 "--stop-time", "0.01", "--no-plots", "--output-dir", str(out)])
    metrics = json.loads((out / "metrics.json").read_text())
    assert code == 130 and metrics["cosim_error_mm"] is None
    assert "interrupted: not computed" in metrics["reference_note"]
    assert "--reference interrupted" in capsys.readouterr().err


def test_info_and_validate_refuse_a_file_of_another_kind(tmp_path, capsys):
    """A results.csv given to validate: refused by kind, exit 2 (was: 'not a valid FMU
    (zip) file', exit 1, as for a broken FMU)."""
    csv = tmp_path / "results.csv"
    csv.write_text('"time"\n0\n')
    for command in ("info", "validate"):
        assert main([command, str(csv)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "a .csv file; info and validate take an FMU" in err


@pytest.mark.parametrize("args, says", [
    (["--set", "arm.m2=1e-400"], "arm.m2) is Real: 1e-400 is too small for a double"),
    (["--stop-time", "1e-400"], "--stop-time: 1e-400 is too small for a double"),
    (["--set", "controller.beta=1e-400"], "parameter beta = '1e-400'"),
])
def test_a_number_that_underflows_is_refused_not_read_as_zero(fmus, tmp_path, capsys, args,
                                                              says):
    try:
        code = main(["run", str(SCENARIOS / "sim2_task_space.toml"), "--no-plots",
                     "--output-dir", str(tmp_path / "o"), *args])
    except SystemExit as done:  # argparse's own refusal of an option's value
        code = done.code
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and says in err, err


@pytest.mark.parametrize("args, says", [
    (["--step-size", "-1e-4"], "--step-size -0.0001: must be a finite number > 0 [s]"),
    (["--stop-time", "-1"], "--stop-time -1: must be after the start time, 0 s"),
    (["--controller-period", "-2e-4"], "--controller-period -0.0002: must be a finite"),
    (["--stop-time", "0.1", "--step-size", "1.5e-4"],
     "stop time 0.1 s is not a whole number of 0.00015 s steps from 0 s (666.667 steps): "
     "give 0.0999 s or 0.10005 s"),
])
def test_times_typed_on_the_command_line_are_refused_by_their_option(fmus, tmp_path, capsys,
                                                                     args, says):
    """A negative value after an option is read as its value (argparse took '-1e-4' for an
    option: 'expected one argument'), and refused naming the option, not the scenario
    file; a stop time that is no whole number of steps is refused (before: the run ended
    at 0.0999 s with a warning)."""
    code = main(["run", str(SCENARIOS / "sim2_task_space.toml"), "--no-plots",
                 "--output-dir", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and says in err, err


@pytest.mark.parametrize("steps, says", [
    ("1e-4,", "an empty item between commas"),
    ("1e-4,2e-4,0.0001", "the value 0.0001 is given twice (1e-4 and 0.0001)"),
])
def test_a_slip_in_a_list_of_steps_is_refused(fmus, tmp_path, capsys, steps, says):
    """`--step-sizes 1e-4,` and a value given twice: refused (before: read silently as the
    steps it could make out)."""
    code = main(["sweep", str(SCENARIOS / "sim2_task_space.toml"), "--step-sizes", steps,
                 "--stop-time", "0.01", "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and says in err, err


@pytest.mark.parametrize("mistake", [["--set", "arm.nope=1"], ["--set", "arm.l1=-1"],
                                     ["--set", "u1=5"]])
def test_overwrite_keeps_the_earlier_run_when_the_new_one_is_refused(fmus, tmp_path, capsys,
                                                                      mistake):
    """--overwrite removes the earlier run's files once the new run is set up: a mistake
    refused before (a variable that does not exist, a value the FMU refuses at
    initialisation) leaves the earlier run whole (before: deleted, then refused)."""
    out = tmp_path / "o"
    base = ["run", str(SCENARIOS / "sim2_task_space.toml"), "--stop-time", "0.01",
            "--no-plots", "--output-dir", str(out)]
    assert main(base) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert main([*base, "--overwrite", *mistake]) == 2
    capsys.readouterr()
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_run_refuses_a_file_of_another_kind_and_an_output_dir_that_is_a_file(tmp_path, capsys):
    csv = tmp_path / "results.csv"
    csv.write_text('"time"\n0\n')
    assert main(["run", str(csv)]) == 2
    assert "a .csv file; run and check take a scenario (.toml)" in capsys.readouterr().err
    assert main(["run", str(SCENARIOS / "sim2_task_space.toml"), "--output-dir", str(csv)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
