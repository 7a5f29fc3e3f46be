"""FMI 3.0 co-simulation FMUs are taken too: the motor's pythonfmu3 build swapped in."""

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.fmus.build import validate
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario

pytest.importorskip("pythonfmu3")


def test_fmi3_motor_passes_fmpy_validate(fmus):
    assert validate(fmus["Motor3"]) == []


def test_fmi3_motor_swapped_in_by_configuration_matches_the_fmi2_run(fmus):
    a = run_scenario(load_scenario(SCENARIOS / "sim2_task_space.toml").copy(stop_time=0.5))
    b = run_scenario(load_scenario(SCENARIOS / "sim2_fmi3_motor.toml").copy(stop_time=0.5))
    assert b.completed
    ea = np.hypot(a.results["x_d"] - a.results["x"], a.results["y_d"] - a.results["y"])
    eb = np.hypot(b.results["x_d"] - b.results["x"], b.results["y_d"] - b.results["y"])
    assert np.max(np.abs(ea - eb)) <= 1e-6 * np.max(ea)


def test_check_names_the_fmi_version(fmus, capsys):
    assert main(["check", str(SCENARIOS / "sim2_fmi3_motor.toml")]) == 0
    assert "Motor3.fmu, FMI 3.0 co-simulation, platforms x86_64-linux" in capsys.readouterr().out
