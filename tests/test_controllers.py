"""The control laws themselves: robust terms, gains, initial states, nominal knowledge."""

import math

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.controllers import make_controller
from robocosim.controllers.robust import robust_term
from robocosim.models.kinematics import fkine, jacob0
from robocosim.orchestrator.outputs.metrics import compute_metrics
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario


def test_robust_term_forms():
    s = (3.0, 4.0)  # |s| = 5
    assert robust_term(*s, delta=2.0, eps=0.0, form="discontinuous") == pytest.approx((1.2, 1.6))
    assert robust_term(*s, delta=2.0, eps=5.0, form="boundary") == pytest.approx((0.6, 0.8))
    assert robust_term(0.0, 0.0, 2.0, 0.1, "discontinuous") == (0.0, 0.0)
    # eq. (31) with nu = 0 is the boundary layer; larger nu approaches the switch
    assert robust_term(*s, 2.0, 5.0, "eq31", 0.0) == pytest.approx((0.6, 0.8))
    far = robust_term(*s, 2.0, 0.5, "eq31", 4.0)
    assert math.hypot(*far) == pytest.approx(2.0, rel=1e-3)
    with pytest.raises(ValueError, match="not one of"):
        robust_term(*s, 1.0, 1.0, "tanh")


def test_gains_that_violate_eq_25_are_refused():
    with pytest.raises(ValueError, match=r"eq. \(25\)"):
        make_controller("task_space", 1e-4, {"lambda": 1.0, "gamma": 0.2})


def test_unknown_parameter_is_named():
    with pytest.raises(ValueError, match="has no parameter\\(s\\) alpha"):
        make_controller("task_space", 1e-4, {"alpha": 1.0})


@pytest.mark.parametrize("name", ["task_space", "task_space_sampled", "torque_task_space",
                                  "torque_on_motors"])
def test_task_space_laws_start_with_zero_task_error(name):
    c = make_controller(name, 1e-4)
    q, qd = c.initial_state((0.75, 0.75))
    X_d, dX_d, _ = c.nominal.path(0.0)
    assert np.allclose(fkine(q, 0.75, 0.75), X_d, atol=1e-12)
    assert np.allclose(jacob0(q, 0.75, 0.75) @ qd, dX_d, atol=1e-12)


def test_joint_space_law_starts_on_its_imperfect_joint_reference():
    c = make_controller("joint_space", 1e-4)
    q, qd = c.initial_state((0.75, 0.75))
    # h_hat(q) = 1.1 h(q): the true tool sits at X_d / 1.1 (NOTES.md)
    assert np.allclose(1.1 * fkine(q, 0.75, 0.75), c.nominal.path(0.0)[0], atol=1e-12)


def test_desired_current_derivative_is_a_backward_difference():
    c = make_controller("task_space", 1e-3, {"gamma": 0.0 + 6.0, "delta_m": 0.0})
    y = (0.5, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    u0, s0 = c.step(0.0, y)
    u1, s1 = c.step(1e-3, y)
    did = [(s1[4 + k] - s0[4 + k]) / 1e-3 for k in (0, 1)]
    L, R, Kb = c.L_hat, c.R_hat, c.Kb_hat
    e = [y[8 + k] - s1[4 + k] for k in (0, 1)]
    expect = [L[k] * did[k] + R[k] * y[8 + k] + Kb[k] * y[2 + k] - 6.0 * e[k] for k in (0, 1)]
    assert u1 == pytest.approx(tuple(expect))


@pytest.mark.parametrize("case, metric", [("sim2_task_space", "max_task_error_mm"),
                                          ("sim1_joint_space", "max_joint_error_mrad"),
                                          ("torque_rigid_arm", "max_task_error_mm")])
def test_knowing_the_nominal_arm_dynamics_improves_tracking(fmus, case, metric):
    sc = load_scenario(SCENARIOS / f"{case}.toml")
    blind = compute_metrics(run_scenario(sc))[metric]
    sc.controller_parameters["dynamics"] = "nominal"
    informed = compute_metrics(run_scenario(sc))[metric]
    assert informed < 0.9 * blind


def test_voltage_saturation_is_off_by_default_and_clips_when_set(fmus):
    sc = load_scenario(SCENARIOS / "sim2_task_space.toml").copy(stop_time=0.2)
    free = run_scenario(sc).results
    assert np.max(np.abs(free["u2"])) > 30.0  # the start-up transient of Fig. 11
    sc.controller_parameters["command_limit"] = 24.0  # a 24 V drive
    limited = run_scenario(sc)
    assert limited.completed
    assert np.max(np.abs(limited.results["u1"])) <= 24.0
    assert np.max(np.abs(limited.results["u2"])) <= 24.0
    assert compute_metrics(limited)["final_task_error_mm"] < 10.0  # still tracks


def test_the_built_in_laws_are_registered_as_entry_points_as_a_plugin_would_be():
    """pyproject.toml's group robocosim.controllers names exactly the built-in laws."""
    import tomllib

    from conftest import ROOT
    from robocosim.controllers import CONTROLLERS

    group = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "entry-points"]["robocosim.controllers"]
    assert group == {name: f"{cls.__module__}:{cls.__qualname__}"
                     for name, cls in CONTROLLERS.items()}


def test_a_controller_from_an_installed_entry_point_is_found(monkeypatch):
    """A name that is not built in is looked up in the entry point group (as a package
    that registers a law would make it known)."""
    from importlib import metadata

    from robocosim.controllers import controller_class
    from robocosim.controllers.laws import TaskSpaceVoltageLaw

    class Law(TaskSpaceVoltageLaw):
        name = "vendor_law"

    point = metadata.EntryPoint("vendor_law", "x:Law", "robocosim.controllers")
    monkeypatch.setattr(metadata.EntryPoint, "load", lambda self: Law)
    monkeypatch.setattr(metadata, "entry_points",
                        lambda group=None: [point] if group == "robocosim.controllers" else [])
    assert controller_class("vendor_law") is Law
    with pytest.raises(ValueError, match="unknown controller 'vendr_law'"):
        controller_class("vendr_law")


def test_a_class_that_is_not_a_controller_is_refused_by_name(tmp_path):
    from robocosim.controllers import controller_class

    (tmp_path / "mine.py").write_text("class Law:\n    pass\n")
    with pytest.raises(ValueError, match="Law is not a subclass"):
        controller_class("mine.py:Law", tmp_path)
    with pytest.raises(ValueError, match="has no 'Other'"):
        controller_class("mine.py:Other", tmp_path)
