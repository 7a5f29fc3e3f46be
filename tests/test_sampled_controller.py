"""task_space_sampled: the task-space law redesigned for its sample period (issue 11).

Independent truths: the motor's exact solution for a held voltage (models.motor), the
monolithic reference (studies/reference.py), the paper's law on the same runs, and the
moonshot's numbers (max task error <= 8 mm, |u| <= 200 V, |i - i_d| <= 0.5 A after 50 ms
at a 1 ms step and controller period).
"""

import json
import math

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.controllers import CONTROLLERS, make_controller, parse_parameter
from robocosim.controllers.sampled_model import DiscreteMotor, NominalArm, smallest_inertia
from robocosim.models.arm import ArmParameters, inertia
from robocosim.models.motor import MotorParameters, current_after_held_step
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.outputs.metrics import compute_metrics
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.studies.reference import run_reference
from robocosim.orchestrator.system.scenario import load_scenario

MOONSHOT = SCENARIOS / "sim2_sampled_1ms.toml"
TASK_MM, VOLTAGE_V, CURRENT_A = 8.0, 200.0, 0.5  # issue 11's moonshot


def _reference_metrics(r: np.ndarray) -> dict:
    """The moonshot's three numbers of a monolithic reference run, computed here."""
    late = r["time"] >= 0.05
    return {"max_task_error_mm": 1e3 * float(np.max(np.hypot(r["x"] - r["x_d"],
                                                             r["y"] - r["y_d"]))),
            "max_voltage_V": float(np.max(np.abs(np.c_[r["u1"], r["u2"]]))),
            "max_current_error_after_50ms_A": float(np.max(np.hypot(
                r["i1"] - r["i1_d"], r["i2"] - r["i2_d"])[late])),
            "end_s": float(r["time"][-1])}


def _scenario(step: float, controller: str = "task_space_sampled", stop: float = 2.0,
              **params):
    sc = load_scenario(MOONSHOT).copy(step_size=step, controller_period=step,
                                      stop_time=stop)
    sc.controller = controller
    if controller != "task_space_sampled":
        sc.controller_parameters = {"beta": 100.0}  # the paper's law, Simulation 2 gains
    sc.controller_parameters.update(params)
    return sc


def _meets_moonshot(m: dict) -> bool:
    return (m["max_task_error_mm"] <= TASK_MM and m["max_voltage_V"] <= VOLTAGE_V
            and m["max_current_error_after_50ms_A"] <= CURRENT_A)


# -- what the law is and knows ------------------------------------------------------------

def test_registered_with_the_measurements_of_the_paper_law_and_typed_parameters():
    assert "task_space_sampled" in CONTROLLERS
    c = make_controller("task_space_sampled", 1e-3)
    paper = make_controller("task_space", 1e-3)
    assert c.inputs == paper.inputs and c.outputs == paper.outputs  # nothing more measured
    assert c.nominal.length_factor == 1.1 and c.nominal.motor_factor == 0.9  # the paper's
    assert json.loads(json.dumps(c.describe(), allow_nan=False))["current_bandwidth"] == 1000
    assert parse_parameter("task_space_sampled", "current_bandwidth", "inf") == math.inf
    with pytest.raises(ValueError, match=r"current_loop = 'zoh1': expected one of 'zoh', "
                                         r"'backward'; did you mean 'zoh'\?"):
        make_controller("task_space_sampled", 1e-3, {"current_loop": "zoh1"})
    with pytest.raises(ValueError, match=r"velocity_bandwidth = 0: expected a finite number"):
        make_controller("task_space_sampled", 1e-3, {"velocity_bandwidth": 0})


@pytest.mark.parametrize("h", [1e-4, 1e-3])
def test_the_zoh_current_loop_reaches_its_target_exactly_on_the_nominal_motor(h):
    """u from the discretisation, held over h on a motor with the nominal parameters,
    lands on the target: checked against eq. (1)'s exact solution for a held voltage."""
    nominal = MotorParameters().scaled(0.9)
    zoh = DiscreteMotor.of(nominal, h)
    i, qd, target = (0.3, -1.2), (2.0, -0.5), (1.7, 0.4)
    u = zoh.voltage(target, i, qd)
    for k in (0, 1):
        reached = current_after_held_step(i[k], u[k], qd[k], h, nominal.L[k], nominal.R[k],
                                          nominal.Kb[k])
        assert reached == pytest.approx(target[k], abs=1e-12)


def test_the_nominal_arm_is_the_arm_model_with_the_nominal_lengths():
    arm_hat = ArmParameters().with_lengths_scaled(1.1)
    known = NominalArm(arm_hat, known=True)
    for q2 in (0.3, 1.4, 2.9):
        assert np.allclose(np.reshape(known.inertia(q2), (2, 2)), inertia((0.1, q2), arm_hat))
    # the smallest eigenvalue over every configuration, against numpy on a finer grid
    low = min(np.linalg.eigvalsh(inertia((0.0, q2), arm_hat))[0]
              for q2 in np.linspace(0.0, np.pi, 2001))
    assert smallest_inertia(arm_hat) == pytest.approx(low, rel=1e-5)


PAPER_LAW = {"current_loop": "backward", "sliding": "continuous", "delay_compensation": False,
             "observer": False, "dynamics": "none"}


@pytest.mark.parametrize("step", [1e-4, 2.5e-4])
def test_every_ingredient_off_is_the_papers_law_sample_for_sample(fmus, step):
    """The ablation's baseline is honest: with each ingredient switched off the law gives
    task_space's commands (laws.py, eqs. 32-39, 16, 44-45) on the same run."""
    paper = run_scenario(_scenario(step, "task_space", stop=0.1)).results
    off = run_scenario(_scenario(step, stop=0.1, **PAPER_LAW)).results
    for name in ("u1", "u2", "i1_d", "i2_d", "x", "y"):
        assert np.allclose(off[name], paper[name], rtol=1e-9, atol=1e-9), name


# -- the paper's step: no worse than the paper's law ------------------------------------

def test_at_the_papers_step_it_tracks_at_least_as_well_as_task_space_on_the_reference():
    """0.1 ms, monolithic reference, the first 0.4 s (they hold the paper law's maximum,
    5.8 mm at 0.23 s): the sampled law's maximum task error is at most the paper law's
    (factor 1; measured over 2 s: 3.59 against 5.80 mm)."""
    paper = _reference_metrics(run_reference(_scenario(1e-4, "task_space", stop=0.4)))
    sampled = _reference_metrics(run_reference(_scenario(1e-4, stop=0.4)))
    assert paper["end_s"] == sampled["end_s"] == pytest.approx(0.4)
    assert paper["max_task_error_mm"] == pytest.approx(5.8, abs=0.1)  # docs/controllers.md's value
    assert sampled["max_task_error_mm"] <= 1.0 * paper["max_task_error_mm"]
    assert sampled["max_voltage_V"] <= VOLTAGE_V
    assert sampled["max_current_error_after_50ms_A"] <= CURRENT_A


# -- the moonshot: 1 ms ------------------------------------------------------------------

def test_moonshot_at_1ms_through_the_cli_and_the_reference_agrees(fmus, tmp_path, capsys):
    out = tmp_path / "moonshot"
    code = main(["run", str(MOONSHOT), "--reference", "--output-dir", str(out)])
    assert code == 0, capsys.readouterr().err
    m = json.loads((out / "metrics.json").read_text())
    assert m["completed"] is True and m["steps"] == 2000
    assert _meets_moonshot(m), m
    run = json.loads((out / "run.json").read_text())
    assert run["controller"]["name"] == "task_space_sampled" and run["controller"]["dt"] == 1e-3
    for png in ("task_space_path", "task_error", "voltages", "currents"):
        assert (out / f"{png}.png").stat().st_size > 10_000
    # the same closed loop as one ODE (--reference wrote it): the same numbers, and the
    # paths within 1 mm
    from fmpy.util import read_csv

    ref = _reference_metrics(read_csv(str(out / "reference.csv")))
    assert ref["end_s"] == pytest.approx(2.0) and _meets_moonshot(ref), ref
    assert ref["max_task_error_mm"] == pytest.approx(m["max_task_error_mm"], rel=0.05)
    assert m["cosim_error_mm"] < 1.0


def test_at_1ms_the_papers_law_is_unstable_even_without_co_simulation(fmus):
    ref = run_reference(_scenario(1e-3, "task_space"))
    assert ref["time"][-1] < 1.0  # the monolithic loop diverged (|state| or |u| > 1e4)
    cosim = compute_metrics(run_scenario(_scenario(1e-3, "task_space")))
    assert cosim["max_task_error_mm"] > 1000.0 and cosim["max_voltage_V"] > 1e4


def test_the_scenarios_uncertainties_are_the_papers_and_are_in_effect(fmus):
    """The moonshot holds under h_hat = 1.1 h, 0.9 x the motor's L, R, Kb and eq. (49)'s
    disturbance (the scenario's values, checked); without them the error is far smaller,
    so they are really exercised, and twice the disturbance still meets the moonshot."""
    sc = load_scenario(MOONSHOT)
    p = sc.controller_parameters
    assert (p["length_factor"], p["motor_factor"]) == (1.1, 0.9)
    assert sc.start_values["arm.disturbance_scale"] == 1.0
    uncertain = compute_metrics(run_scenario(sc))
    exact = _scenario(1e-3, length_factor=1.0, motor_factor=1.0)
    exact.start_values["arm.disturbance_scale"] = 0.0
    known = compute_metrics(run_scenario(exact))
    assert _meets_moonshot(uncertain) and _meets_moonshot(known)
    assert known["max_task_error_mm"] < 0.5 * uncertain["max_task_error_mm"]
    doubled = _scenario(1e-3)
    doubled.start_values["arm.disturbance_scale"] = 2.0
    assert _meets_moonshot(compute_metrics(run_scenario(doubled)))


# -- what each ingredient buys at 1 ms (docs/controllers.md's table, asserted) -------------------

def test_what_each_ingredient_buys_at_1ms(fmus):
    def metrics(**params):
        return compute_metrics(run_scenario(_scenario(1e-3, **params)))

    full = metrics()
    assert _meets_moonshot(full)
    # the discrete reaching law: eq. (39)'s lambda S + tau_rl in its place oscillates
    assert metrics(sliding="continuous")["max_current_error_after_50ms_A"] > CURRENT_A
    # nominal dynamics: with one constant inertia per joint the loop diverges
    assert metrics(dynamics="none")["max_task_error_mm"] > 1000.0
    # the disturbance observer: without it T_d of eq. (49) leaves three times the error
    assert metrics(observer=False)["max_task_error_mm"] > 3.0 * full["max_task_error_mm"]
    # eq. (16)'s backward difference in place of the ZOH current loop also works at 1 ms
    assert _meets_moonshot(metrics(current_loop="backward"))


def test_delay_compensation_and_the_zoh_current_loop_buy_margin_beyond_1ms(fmus):
    at_2_5ms = compute_metrics(run_scenario(_scenario(2.5e-3)))
    assert at_2_5ms["max_task_error_mm"] <= TASK_MM and at_2_5ms["max_voltage_V"] <= VOLTAGE_V
    for params in ({"delay_compensation": False}, {"current_loop": "backward"}):
        assert compute_metrics(run_scenario(_scenario(2.5e-3, **params)))[
            "max_task_error_mm"] > 1000.0, params


@pytest.mark.parametrize("given, switch", [
    ({"lambda": 60.0}, {}),
    ({"observer_bandwidth": 50.0}, {"observer": False}),
    ({"current_bandwidth": 500.0}, {"current_loop": "backward"})])
def test_a_parameter_of_an_ingredient_switched_off_is_refused(given, switch):
    """A value that would change nothing is refused by name, not accepted and ignored."""
    from robocosim.controllers import make_controller

    with pytest.raises(ValueError, match=f"parameter {next(iter(given))} is not used"):
        make_controller("task_space_sampled", 1e-3, {**given, **switch})
    make_controller("task_space_sampled", 1e-3, switch)  # the switch alone is fine


@pytest.mark.parametrize("law, given, switch", [
    ("task_space", {"nu": 0.5}, {}),  # the default form is "boundary"
    ("task_space", {"eps_n": 0.9}, {"robust_form": "discontinuous"}),
    ("task_space", {"eps_m": 0.4}, {"robust_form": "discontinuous"}),
    ("task_space", {"delta_n": 9.0}, {"robust": False}),
    ("task_space", {"eps_n": 0.9}, {"robust": False}),
    ("joint_space", {"delta_n": 9.0}, {"robust": False}),
    ("torque_task_space", {"eps_n": 0.9}, {"robust": False}),
    ("task_space_sampled", {"nu": 0.5}, {}),
    ("task_space_sampled", {"gamma": 3.0}, {}),  # the default current loop is "zoh"
    ("task_space_sampled", {"delta_m": 3.0}, {}),
    ("task_space_sampled", {"eps_m": 0.5}, {})])
def test_a_paper_laws_parameter_that_its_settings_leave_unused_is_refused(law, given,
                                                                          switch):
    """Found by a trial: each was accepted and the results were byte-identical to the run
    without it. The settings alone are fine; so is the parameter where it is used."""
    from robocosim.controllers import make_controller

    name = next(iter(given))
    with pytest.raises(ValueError, match=f"parameter {name} is not used with"):
        make_controller(law, 1e-4, {**given, **switch})
    make_controller(law, 1e-4, switch)
    used = {"nu": {"robust_form": "eq31"}, "eps_n": {}, "eps_m": {}, "delta_n": {},
            "gamma": {}, "delta_m": {}}[name]
    if law == "task_space_sampled" and name in ("gamma", "delta_m", "eps_m"):
        used = {"current_loop": "backward"}
    make_controller(law, 1e-4, {**given, **used})
