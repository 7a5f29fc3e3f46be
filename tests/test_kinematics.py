"""Kinematics of eqs. (47), (48): round trips, derivatives, workspace, singularity."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from robocosim.models import kinematics as kin
from robocosim.models.trajectory import Circle

L1 = L2 = 0.75


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_inverse_kinematics_round_trips_forward_kinematics(elbow):
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(0.05, math.pi - 0.05)])
        if elbow == "down":
            q[1] = -q[1]
        X = kin.fkine(q, L1, L2)
        q_back = kin.ikine(X, L1, L2, elbow)
        assert_allclose(kin.fkine(q_back, L1, L2), X, atol=1e-12)
        assert math.copysign(1, q_back[1]) == (1 if elbow == "up" else -1)


def test_the_paper_path_is_inside_the_workspace_on_the_elbow_up_branch():
    path = Circle()
    for t in np.linspace(0, 2, 101):
        q = kin.ikine(path(t)[0], L1, L2, "up")
        assert q[1] > 0


def test_point_outside_the_workspace_is_a_clear_error():
    with pytest.raises(kin.WorkspaceError, match="outside the workspace"):
        kin.ikine([2.0, 0.5], L1, L2)


def test_jacobian_is_the_derivative_of_forward_kinematics():
    h = 1e-7
    for q in ([0.3, 0.9], [-1.2, 2.0], [2.5, -0.4]):
        q = np.array(q)
        num = np.column_stack([(kin.fkine(q + h * e, L1, L2) - kin.fkine(q - h * e, L1, L2))
                               / (2 * h) for e in np.eye(2)])
        assert_allclose(kin.jacob0(q, L1, L2), num, atol=1e-8)


def test_jacobian_time_derivative_matches_finite_difference():
    h = 1e-7
    q, qd = np.array([0.4, 1.3]), np.array([0.7, -1.9])
    num = (kin.jacob0(q + h * qd, L1, L2) - kin.jacob0(q - h * qd, L1, L2)) / (2 * h)
    assert_allclose(kin.jacob_dot(q, qd, L1, L2), num, atol=1e-7)


def test_singularity_measure_vanishes_when_the_arm_is_stretched():
    assert kin.manipulability([0.3, 0.0], L1, L2) == pytest.approx(0.0, abs=1e-15)
    assert kin.manipulability([0.3, math.pi / 2], L1, L2) == pytest.approx(L1 * L2)
    assert abs(np.linalg.det(kin.jacob0([0.3, 1.0], L1, L2))) == pytest.approx(
        kin.manipulability([0.3, 1.0], L1, L2))
