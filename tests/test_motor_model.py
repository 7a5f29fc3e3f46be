"""The motor model of eq. (1) against its analytic solutions."""

import math

import numpy as np
import pytest
from robocosim.models.disturbance import disturbance
from robocosim.models.motor import (
    MotorParameters,
    current_after_held_step,
    current_after_ramp_step,
    current_derivative,
    torque,
)
from scipy.integrate import solve_ivp

P = MotorParameters()


def test_voltage_step_with_held_shaft_is_the_first_order_response():
    L, R = P.L[0], P.R[0]
    for t in (1e-4, 0.01, 0.025, 0.1):
        expected = 12.0 / R * (1.0 - math.exp(-R * t / L))
        assert current_after_held_step(0.0, 12.0, 0.0, t, L, R, P.Kb[0]) == pytest.approx(
            expected, rel=1e-13)


def test_held_step_solution_matches_a_tight_integration_with_back_emf():
    sol = solve_ivp(lambda t, i: current_derivative(i, [5.0, -3.0], [1.2, 0.4], P),
                    (0, 0.03), [0.5, -0.2], rtol=1e-12, atol=1e-14)
    exact = [current_after_held_step(i0, u, w, 0.03, P.L[k], P.R[k], P.Kb[k])
             for k, (i0, u, w) in enumerate(zip([0.5, -0.2], [5.0, -3.0], [1.2, 0.4]))]
    assert np.allclose(sol.y[:, -1], exact, rtol=1e-9)


def test_ramp_input_solution_matches_a_tight_integration():
    L, R, Kb = P.L[0], P.R[0], P.Kb[0]
    u0, du, w0, dw, h = 2.0, 40.0, 0.5, -3.0, 0.02
    sol = solve_ivp(lambda t, i: [(u0 + du * t - R * i[0] - Kb * (w0 + dw * t)) / L],
                    (0, h), [0.3], rtol=1e-12, atol=1e-14)
    assert current_after_ramp_step(0.3, u0, du, w0, dw, h, L, R, Kb) == pytest.approx(
        sol.y[0, -1], rel=1e-9)


def test_torque_is_H_times_current():
    assert list(torque([0.5, -2.0], P)) == [5.0, -20.0]


@pytest.mark.parametrize("name", ["L", "R", "H"])
def test_non_physical_motor_parameters_are_refused(name):
    with pytest.raises(ValueError, match=name):
        MotorParameters(**{name: (0.0, 1.0)})


def test_disturbance_of_eq_49_is_switchable_and_scalable():
    assert disturbance(0.25) == pytest.approx((40.0, 10.0))
    assert disturbance(0.25, scale=0.5) == pytest.approx((20.0, 5.0))
    assert disturbance(0.25, enabled=False) == (0.0, 0.0)
