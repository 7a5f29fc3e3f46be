"""The arm the run steps is the arm the controller's initial state and path are checked
for: its own link lengths (an arm.l1 set is honoured), a path it cannot reach refused."""

from __future__ import annotations

import math

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario

SIM2 = SCENARIOS / "sim2_task_space.toml"


def _start_error(sc) -> float:
    """|X(0) - X_d(0)| [m] of a run: zero when the run starts on the path."""
    r = run_scenario(sc.copy(stop_time=1e-3)).results
    return math.hypot(r["x"][0] - r["x_d"][0], r["y"][0] - r["y_d"][0])


@pytest.mark.parametrize("l1", [0.75, 0.8, 0.9])
def test_the_initial_state_is_on_the_path_for_the_arm_that_runs(fmus, l1):
    """arm.l1 set (as --set arm.l1 does): the initial state is computed for that arm, so
    the run starts on the path (before: computed for the default 0.75 m arm, off it)."""
    sc = load_scenario(SIM2)
    sc.apply_overrides([f"arm.l1={l1}"])
    assert _start_error(sc) < 1e-9


def test_link_lengths_that_contradict_the_arm_are_refused(fmus, tmp_path, capsys):
    text = SIM2.read_text().replace("[controller]", "[initial_state]\nlink_lengths = "
                                    "[0.75, 0.75]\n\n[controller]")
    (tmp_path / "s.toml").write_text(text.replace('system = "systems/motor_arm"',
                                                  f'system = "{SCENARIOS}/systems/motor_arm"'))
    code = main(["run", str(tmp_path / "s.toml"), "--set", "arm.l1=0.8", "--stop-time",
                 "0.01", "--no-plots", "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "link_lengths = [0.75, 0.75] but the arm runs with arm.l1 = 0.8 as set" in err


@pytest.mark.parametrize("sets, says", [
    (["controller.path_centre=[0.5, 0.5]", "controller.path_radius=0.9"],
     "reaches 1.60711 m from the base, beyond l1 + l2 = 1.5 m"),
    (["arm.l1=0.5"], "reaches 1.48062 m from the base, beyond l1 + l2 = 1.25 m"),
    (["arm.l1=1.2", "controller.path_centre=[0.3, 0.0]", "controller.path_radius=0.1"],
     "comes within 0.2 m of the base, inside |l1 - l2| = 0.45 m"),
])
def test_a_path_the_arm_cannot_reach_is_refused(fmus, tmp_path, capsys, sets, says):
    """Before: the run went on to the end, 'completed', kilovolts and a metre of error."""
    args = ["run", str(SIM2), "--stop-time", "0.01", "--no-plots", "--output-dir",
            str(tmp_path / "o")]
    for s in sets:
        args += ["--set", s]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and says in err, err
    assert "cannot follow it" in err


def test_a_controller_fmus_path_the_arm_cannot_reach_is_refused(fmus, tmp_path, capsys):
    """The closed-loop SSD, its controller an FMU: the same check, on the FMU's path
    parameters (before: the run went on, 'completed', 2.4 m of error and 6 kV)."""
    code = main(["run", str(SCENARIOS / "sim2_closed_loop.toml"), "--stop-time", "0.01",
                 "--set", "arm.l1=0.3", "--no-plots", "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "controller FMU 'controller': its path (centre (0.8, 1) m, radius 0.2 m) " \
           "reaches 1.48062 m from the base, beyond l1 + l2 = 1.05 m" in err


def test_a_controller_fmu_period_the_step_does_not_divide_is_refused(fmus, tmp_path, capsys):
    """Before: the run stopped at t = 0 with the FMU's fatal doStep, exit 1."""
    code = main(["run", str(SCENARIOS / "sim2_closed_loop.toml"), "--step-size", "2e-4",
                 "--stop-time", "0.01", "--no-plots", "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "the controller FMU 'controller' samples every 0.0001 s" in err
    assert "--set controller.period=P" in err


def test_a_path_start_the_controllers_own_model_cannot_reach_is_refused(fmus, tmp_path,
                                                                       capsys):
    """length_factor 0.5: the controller's model of the arm reaches 0.75 m, the path starts
    at 1.41 m (before: 0 steps, exit 1, WorkspaceError at t = 0)."""
    code = main(["run", str(SIM2), "--set", "controller.length_factor=0.5", "--stop-time",
                 "0.01", "--no-plots", "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "out of the reach of the controller's own model of the arm" in err
