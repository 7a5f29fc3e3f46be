"""The arm model of eqs. (2), (46) against properties 1, 2, 4 and first principles."""

import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from robocosim.models import arm
from robocosim.models.arm import ArmParameters
from scipy.integrate import solve_ivp

P = ArmParameters()
GRID = [np.array(q) for q in itertools.product(np.linspace(-math.pi, math.pi, 9), repeat=2)]
SPEEDS = [np.array(v) for v in ((1.0, 0.0), (0.0, 1.0), (2.0, -3.0), (-1.5, 0.7))]


def test_inertia_is_symmetric_positive_definite_over_the_grid():
    for q in GRID:
        D = arm.inertia(q, P)
        assert_allclose(D, D.T)
        assert np.linalg.eigvalsh(D).min() > 0.0


def test_inertia_is_bounded_property_1():
    eig = np.array([np.linalg.eigvalsh(arm.inertia(q, P)) for q in GRID])
    mu1, mu2 = eig.min(), eig.max()
    assert 0.0 < mu1 <= mu2 < 1.0  # kg m^2: finite, uniform bounds (eq. 4)


def test_dD_dt_minus_2C_is_skew_symmetric_property_2():
    h = 1e-6
    for q, qd in itertools.product(GRID[::5], SPEEDS):
        # dD/dt by central difference along the motion, independent of inertia_dot()
        dD = (arm.inertia(q + h * qd, P) - arm.inertia(q - h * qd, P)) / (2 * h)
        N = dD - 2.0 * arm.coriolis_matrix(q, qd, P)
        assert_allclose(N, -N.T, atol=1e-7)
        assert_allclose(dD, arm.inertia_dot(q, qd, P), atol=1e-7)


def test_coriolis_matrix_reproduces_the_vector_of_eq_46():
    for q, qd in itertools.product(GRID[::3], SPEEDS):
        assert_allclose(arm.coriolis_matrix(q, qd, P) @ qd, arm.coriolis(q, qd, P), atol=1e-12)


def test_bounds_of_property_4_hold_on_the_grid():
    a1, a2, a3, a12, g1, g2 = P.lumped()
    zeta_c = math.sqrt(3.0) * a2  # |C|_2 <= |C|_F <= sqrt(3) a2 |qd|
    zeta_g = math.hypot(g1 + g2, g2)
    for q, qd in itertools.product(GRID, SPEEDS):
        assert np.linalg.norm(arm.coriolis_matrix(q, qd, P), 2) <= zeta_c * np.linalg.norm(qd)
        assert np.linalg.norm(arm.gravload(q, P)) <= zeta_g + 1e-12


def test_kinetic_energy_of_D_equals_the_links_centre_of_mass_energy():
    for q, qd in itertools.product(GRID[::4], SPEEDS):
        assert arm.kinetic_energy(q, qd, P) == pytest.approx(
            arm.kinetic_energy_of_links(q, qd, P), rel=1e-12)


def test_d12_as_printed_is_not_the_physical_arm():
    printed = P.replace(d12_as_printed=True)
    q, qd = np.array([0.3, 0.8]), np.array([1.0, 1.0])
    assert arm.kinetic_energy(q, qd, printed) != pytest.approx(
        arm.kinetic_energy_of_links(q, qd, printed), rel=1e-3)


def test_gravity_is_the_gradient_of_the_potential_energy():
    h = 1e-6
    for q in GRID[::3]:
        grad = [(arm.potential_energy(q + h * e, P) - arm.potential_energy(q - h * e, P)) / (2 * h)
                for e in np.eye(2)]
        assert_allclose(grad, arm.gravload(q, P), atol=1e-7)


def test_plain_float_kernel_equals_the_matrix_form():
    qdd = arm.make_accel_kernel(P)
    for q, qd in itertools.product(GRID[::4], SPEEDS):
        tau = np.array([1.5, -0.5])
        assert_allclose(qdd(*q, *qd, *tau), arm.accel(q, qd, tau, P), rtol=1e-12, atol=1e-12)


def _energy_drift(p, t_end=5.0):
    def rhs(t, x):
        return np.concatenate([x[2:], arm.accel(x[:2], x[2:], (0.0, 0.0), p)])

    x0 = np.array([0.4, 1.1, 2.0, -1.0])
    sol = solve_ivp(rhs, (0.0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-12,
                    dense_output=False, t_eval=np.linspace(0, t_end, 51))
    E = [arm.kinetic_energy(x[:2], x[2:], p) + arm.potential_energy(x[:2], p) for x in sol.y.T]
    return np.ptp(E) / abs(E[0])


def test_free_motion_without_gravity_keeps_kinetic_energy():
    assert _energy_drift(P.replace(g=0.0)) < 1e-8


def test_free_motion_with_gravity_keeps_kinetic_plus_potential_energy():
    assert _energy_drift(P) < 1e-8


def test_non_physical_parameters_are_refused_naming_the_parameter():
    with pytest.raises(ValueError, match="m1"):
        ArmParameters(m1=0.0)
    with pytest.raises(ValueError, match="l2"):
        ArmParameters(l2=-1.0)
