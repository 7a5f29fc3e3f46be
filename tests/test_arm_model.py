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


def _rk4_from_kernel(qdd, q1, q2, w1, w2, tau1, amp, r2, t, h):
    """Classic RK4 written plainly over the qdd kernel (the arm FMU's step before it was
    written out), eq. (49)'s sine on joint 1."""
    two_pi = 2.0 * math.pi
    r1a = tau1 - amp * math.sin(two_pi * t)
    r1b = tau1 - amp * math.sin(two_pi * (t + 0.5 * h))
    r1c = tau1 - amp * math.sin(two_pi * (t + h))
    a1, b1 = qdd(q1, q2, w1, w2, r1a, r2)
    hh = 0.5 * h
    k2q1, k2q2 = w1 + hh * a1, w2 + hh * b1
    a2, b2 = qdd(q1 + hh * w1, q2 + hh * w2, k2q1, k2q2, r1b, r2)
    k3q1, k3q2 = w1 + hh * a2, w2 + hh * b2
    a3, b3 = qdd(q1 + hh * k2q1, q2 + hh * k2q2, k3q1, k3q2, r1b, r2)
    k4q1, k4q2 = w1 + h * a3, w2 + h * b3
    a4, b4 = qdd(q1 + h * k3q1, q2 + h * k3q2, k4q1, k4q2, r1c, r2)
    h6 = h / 6.0
    return (q1 + h6 * (w1 + 2.0 * (k2q1 + k3q1) + k4q1),
            q2 + h6 * (w2 + 2.0 * (k2q2 + k3q2) + k4q2),
            w1 + h6 * (a1 + 2.0 * (a2 + a3) + a4),
            w2 + h6 * (b1 + 2.0 * (b2 + b3) + b4))


def test_the_written_out_rk4_step_is_the_kernels_to_the_bit():
    """make_rk4_step (the arm FMU's step) against RK4 over make_accel_kernel: equal bits
    along a 2000-step trajectory, with and without the disturbance, printed d12 too."""
    for p in (P, P.replace(d12_as_printed=True)):
        fused, qdd = arm.make_rk4_step(p), arm.make_accel_kernel(p)
        for amp, r2 in ((0.0, 0.3), (40.0, 0.3 - 10.0)):
            a = b = (0.4, 1.1, 2.0, -1.0)
            for k in range(2000):
                t = 0.25 + k * 1e-4
                a = fused(*a, 1.5, amp, r2, t, 1e-4)
                b = _rk4_from_kernel(qdd, *b, 1.5, amp, r2, t, 1e-4)
                assert a == b, (k, a, b)
            assert a != (0.4, 1.1, 2.0, -1.0)  # it moved
