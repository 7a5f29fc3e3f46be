"""Section 5's claims, checked on the co-simulation of the shipped scenarios."""

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.outputs.metrics import compute_metrics
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario

CASES = ("sim1_joint_space", "sim1_joint_space_no_robust", "sim2_task_space",
         "torque_rigid_arm", "torque_law_on_motors")


@pytest.fixture(scope="module")
def runs(fmus):
    out = {}
    for case in CASES:
        result = run_scenario(load_scenario(SCENARIOS / f"{case}.toml"))
        out[case] = (result, compute_metrics(result))
    return out


def test_every_case_runs_to_its_stop_time(runs):
    for case, (_result, m) in runs.items():
        assert m["completed"], (case, m["stop_reason"])
        assert m["stop_time_reached_s"] == pytest.approx(2.0)


def test_simulation_1_maximum_task_error_is_within_10_percent_of_the_papers_135_mm(runs):
    assert runs["sim1_joint_space"][1]["max_task_error_mm"] == pytest.approx(135.0, rel=0.10)


def test_simulation_1_joint_error_is_small_while_task_error_stays_large(runs):
    m = runs["sim1_joint_space"][1]
    assert m["max_joint_error_mrad"] < 5.0  # paper: 1.05 (printed "mm"; mrad)
    # X = h(q_hat_d) = X_d / 1.1: the error is 0.0909 |X_d|, 98 mm to 135 mm on this path
    assert m["min_task_error_mm"] > 95.0
    assert m["rms_task_error_mm"] > 100.0


def test_task_space_control_beats_joint_space_under_imperfect_kinematics(runs):
    s1, s2 = runs["sim1_joint_space"][1], runs["sim2_task_space"][1]
    assert 5.0 * s2["max_task_error_mm"] <= s1["max_task_error_mm"]


def test_simulation_2_converges(runs):
    m = runs["sim2_task_space"][1]
    assert m["rms_task_error_second_half_mm"] < m["rms_task_error_first_half_mm"]
    assert m["final_task_error_mm"] < m["max_task_error_mm"]


def test_torque_law_converges_on_the_torque_input_arm(runs):
    m = runs["torque_rigid_arm"][1]
    assert m["max_task_error_mm"] < 20.0
    assert m["rms_task_error_second_half_mm"] < m["rms_task_error_first_half_mm"]


def test_torque_law_converted_by_eq_51_fails_on_the_electric_arm(runs):
    fail, s2 = runs["torque_law_on_motors"][1], runs["sim2_task_space"][1]
    assert (not fail["completed"]) or fail["max_task_error_mm"] >= 10 * s2["max_task_error_mm"]


def test_removing_the_robust_term_degrades_joint_tracking(runs):
    with_rl = runs["sim1_joint_space"][1]["max_joint_error_mrad"]
    without = runs["sim1_joint_space_no_robust"][1]["max_joint_error_mrad"]
    assert without > 2.0 * with_rl


@pytest.mark.parametrize("case", ["sim1_joint_space", "sim2_task_space"])
def test_voltages_and_currents_stay_bounded_and_current_loop_tracks(runs, case):
    m = runs[case][1]
    assert m["max_voltage_V"] < 150.0
    assert m["max_current_A"] < 10.0
    assert m["max_current_error_after_50ms_A"] < 0.05  # A, after the first 50 ms
