"""The co-simulation against a monolithic high-accuracy integration of the same loop."""

from pathlib import Path

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.studies.reference import cosim_error_mm, run_reference
from robocosim.orchestrator.system.scenario import Scenario, load_scenario

OPEN_LOOP = {"u1": 3.0, "u2": 1.0, "q2_start": 1.0}


def _open_loop(h, algorithm="jacobi"):
    return Scenario(path=None, system=Path(SCENARIOS / "systems" / "motor_arm"), stop_time=0.4,
                    step_size=h, algorithm=algorithm, start_values=dict(OPEN_LOOP))


def test_closed_loop_cosimulation_at_the_default_step_agrees_with_the_reference(fmus):
    sc = load_scenario(SCENARIOS / "sim2_task_space.toml").copy(stop_time=0.5)
    error = cosim_error_mm(run_scenario(sc).results, run_reference(sc))
    assert error < 0.05  # mm, at h = 0.1 ms; the tracking error itself is ~3 mm


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_coupling_error_falls_at_least_linearly_as_the_step_halves(fmus, algorithm):
    errors = []
    for h in (4e-3, 2e-3, 1e-3, 5e-4):
        sc = _open_loop(h, algorithm)
        errors.append(cosim_error_mm(run_scenario(sc).results, run_reference(sc)))
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(r >= 1.8 for r in ratios), (errors, ratios)
    assert errors[-1] < 5.0  # mm at h = 0.5 ms


def test_gauss_seidel_couples_more_accurately_than_jacobi(fmus):
    j = _open_loop(1e-3, "jacobi")
    g = _open_loop(1e-3, "gauss-seidel")
    ej = cosim_error_mm(run_scenario(j).results, run_reference(j))
    eg = cosim_error_mm(run_scenario(g).results, run_reference(g))
    assert eg < 0.7 * ej


def test_torque_only_system_has_no_coupling_error(fmus):
    sc = load_scenario(SCENARIOS / "torque_rigid_arm.toml").copy(stop_time=0.3)
    # one FMU, no coupling: what is left is the arm's RK4 error, far below a micrometre
    assert cosim_error_mm(run_scenario(sc).results, run_reference(sc)) < 1e-3
