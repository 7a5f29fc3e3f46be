"""The motor and arm FMUs: validity, agreement with the models, state, bad input."""

import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from robocosim.fmus.build import build_fmu, built_digest, source_digest, validate
from robocosim.models import arm
from robocosim.models.arm import ArmParameters
from robocosim.models.disturbance import disturbance
from robocosim.orchestrator.common.errors import FmuError
from scipy.integrate import solve_ivp

P = ArmParameters()


def test_both_fmus_pass_fmpy_validate_with_zero_problems(motor_fmu, arm_fmu):
    assert validate(motor_fmu) == []
    assert validate(arm_fmu) == []


def test_model_descriptions_carry_units_and_initial_unknowns(arm_fmu):
    from fmpy import read_model_description

    md = read_model_description(str(arm_fmu))
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.unit in units, v.name
        assert v.description, v.name
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in outputs}


def test_motor_voltage_step_with_held_shaft_is_the_analytic_response(motor_fmu, slave_factory):
    m = slave_factory(motor_fmu, "motor")
    m.set_value("u1", 12.0)
    h = 1e-3
    for k in range(50):
        assert m.do_step(k * h, h) == 0
    t = 50 * h
    expected = 12.0 * (1.0 - math.exp(-t / 0.025))  # R = 1, L = 0.025
    i1, tau1, i2 = m.get_real(["i1", "tau1", "i2"])
    assert i1 == pytest.approx(expected, rel=1e-12)
    assert tau1 == pytest.approx(10.0 * i1)
    assert i2 == 0.0


def _arm_reference(x0, tau, t0, t1, p=P, disturbance_on=True):
    def rhs(t, x):
        td = disturbance(t, enabled=disturbance_on)
        return np.concatenate([x[2:], arm.accel(x[:2], x[2:], tau, p, td)])

    return solve_ivp(rhs, (t0, t1), x0, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]


@pytest.mark.parametrize("h", [1e-3, 1e-2])
def test_arm_step_with_held_torque_matches_a_tight_integration(arm_fmu, slave_factory, h):
    x0 = [0.3, 1.2, 0.8, -0.5]
    a = slave_factory(arm_fmu, "arm", q1_start=x0[0], q2_start=x0[1], qd1_start=x0[2],
                      qd2_start=x0[3], substeps=4 if h > 1e-3 else 1)
    a.set_value("tau1", 3.0)
    a.set_value("tau2", -1.0)
    assert a.do_step(0.1, h) == 0
    got = np.array(a.get_real(["q1", "q2", "qd1", "qd2"]))
    want = _arm_reference(x0, (3.0, -1.0), 0.1, 0.1 + h)
    assert np.allclose(got, want, rtol=1e-6, atol=1e-9)


def test_arm_trajectory_under_given_torques_equals_scipy(arm_fmu, slave_factory):
    # a wild motion (|qd1| reaches 24 rad/s): 4 Runge-Kutta substeps per 1 ms step
    a = slave_factory(arm_fmu, "arm", q2_start=1.0, substeps=4)
    h, n = 1e-3, 500
    a.set_value("tau1", 8.0)
    a.set_value("tau2", 2.0)
    for k in range(n):
        assert a.do_step(k * h, h) == 0
    got = np.array(a.get_real(["q1", "q2", "qd1", "qd2"]))
    want = _arm_reference([0.0, 1.0, 0.0, 0.0], (8.0, 2.0), 0.0, n * h)
    assert np.allclose(got, want, rtol=1e-6, atol=1e-8)
    x, y = a.get_real(["x", "y"])
    assert (x, y) == pytest.approx((0.75 * math.cos(got[0]) + 0.75 * math.cos(got[0] + got[1]),
                                    0.75 * math.sin(got[0]) + 0.75 * math.sin(got[0] + got[1])))


def test_arm_outputs_are_the_kinematics_functions_to_the_bit(arm_fmu, slave_factory):
    """The FMU's x, y (eq. 47) and vx, vy = J(q) qd (eq. 48), written out in the FMU, equal
    kinematics.fkine_xy and jacobian_entries bit for bit along a motion, and its state the
    plain RK4 step over the qdd kernel (tests/test_arm_model.py's)."""
    from robocosim.models.kinematics import fkine_xy, jacobian_entries
    from test_arm_model import _rk4_from_kernel

    a = slave_factory(arm_fmu, "arm", q1_start=0.3, q2_start=1.2, qd1_start=0.8,
                      qd2_start=-0.5)
    a.set_value("tau1", 3.0)
    a.set_value("tau2", -1.0)
    qdd, h = arm.make_accel_kernel(ArmParameters()), 1e-4
    state = (0.3, 1.2, 0.8, -0.5)
    for k in range(200):
        assert a.do_step(k * h, h) == 0
        state = _rk4_from_kernel(qdd, *state, 3.0, 40.0, -1.0 - 10.0, k * h, h)
        q1, q2, qd1, qd2, x, y, vx, vy = a.get_real(["q1", "q2", "qd1", "qd2", "x", "y",
                                                     "vx", "vy"])
        assert (q1, q2, qd1, qd2) == state
        j11, j12, j21, j22 = jacobian_entries(q1, q2, 0.75, 0.75)
        assert (x, y) == fkine_xy(q1, q2, 0.75, 0.75)
        assert (vx, vy) == (j11 * qd1 + j12 * qd2, j21 * qd1 + j22 * qd2)


@pytest.mark.parametrize("gravity", [0.0, 9.81])
def test_unforced_arm_keeps_its_energy(arm_fmu, slave_factory, gravity):
    a = slave_factory(arm_fmu, "arm", q1_start=0.4, q2_start=1.1, qd1_start=2.0,
                      qd2_start=-1.0, g=gravity, disturbance_enabled=False)
    (e0,) = a.get_real(["energy"])
    h, energies = 1e-3, []
    for k in range(3000):
        a.do_step(k * h, h)
        if k % 100 == 0:
            energies.append(a.get_real(["energy"])[0])
    assert np.ptp([e0, *energies]) < 1e-8 * abs(e0)


def test_state_get_set_restores_the_trajectory(arm_fmu, slave_factory):
    a = slave_factory(arm_fmu, "arm", q2_start=1.0)
    a.do_step(0.0, 0.01)
    state = a.get_state()
    a.do_step(0.01, 0.01)
    after = a.get_real(["q1", "q2", "qd1", "qd2"])
    a.do_step(0.02, 0.01)
    a.set_state(state)
    a.do_step(0.01, 0.01)
    assert a.get_real(["q1", "q2", "qd1", "qd2"]) == after
    a.free_state(state)


def test_reset_returns_to_the_default_start(motor_fmu, slave_factory):
    m = slave_factory(motor_fmu, "motor")
    m.set_value("u1", 5.0)
    m.do_step(0.0, 0.01)
    assert m.get_real(["i1"])[0] > 0
    assert m._fmu.fmi2Reset(m.component) == 0
    assert m.get_real(["i1"])[0] == 0.0


def test_two_instances_of_each_fmu_run_in_one_process(motor_fmu, arm_fmu, slave_factory):
    m1, m2 = slave_factory(motor_fmu, "m1"), slave_factory(motor_fmu, "m2")
    a1, a2 = slave_factory(arm_fmu, "a1"), slave_factory(arm_fmu, "a2", q2_start=0.5)
    m1.set_value("u1", 1.0)
    m2.set_value("u1", 2.0)
    for s in (m1, m2, a1, a2):
        s.do_step(0.0, 0.01)
    assert m2.get_real(["i1"])[0] == pytest.approx(2 * m1.get_real(["i1"])[0])
    assert a1.get_real(["q2"]) != a2.get_real(["q2"])


def test_non_physical_parameter_is_refused_at_initialization(motor_fmu, caplog):
    from robocosim.orchestrator.core.slave import Fmi2Slave

    s = Fmi2Slave(motor_fmu, "bad_motor")
    try:
        s.setup(0.0)
        s.enter_initialization_mode()
        s.set_value("L1", -0.1)
        with pytest.raises(FmuError, match=r"L1 \(motor 1.s L\) = -0.1 must be finite and > 0"):
            s.exit_initialization_mode()
    finally:
        s.free()


def test_non_finite_input_is_an_error_not_a_travelling_nan(motor_fmu):
    from robocosim.orchestrator.core.slave import Fmi2Slave

    s = Fmi2Slave(motor_fmu, "nan_motor")
    try:
        s.setup(0.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        with pytest.raises(FmuError, match="non-finite value nan for 'u1'"):
            s.set_value("u1", float("nan"))
    finally:
        s.free()


def test_fmus_run_without_robocosim_importable(arm_fmu, tmp_path):
    """Self-contained: the FMU imports only what it bundles."""
    script = f"""
import ctypes, os, sys
sys.modules['robocosim'] = None  # any import of robocosim now fails
from fmpy import extract, platform, simulate_fmu
folder = extract({str(arm_fmu)!r})
r = simulate_fmu(folder, stop_time=0.1, step_size=1e-3, start_values={{'q2_start': 1.0}})
assert abs(r['q2'][0] - 1.0) < 1e-12 and len(r) > 10
print('ok', r['q1'][-1], flush=True)
# pythonfmu <= 0.7 corrupts the heap at exit while its library is loaded (docs/fmus.md, "Process
# exit"); robocosim calls its finaliser itself, as this plain-fmpy process must too
lib = ctypes.CDLL(os.path.join(folder, 'binaries', platform, 'TwoLinkArm.so'))
lib.finalizePythonInterpreter()
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok")
    with zipfile.ZipFile(arm_fmu) as z:
        assert "resources/_robocosim_fmu/models/arm.py" in z.namelist()


def test_build_is_skipped_when_up_to_date_and_redone_when_sources_change(tmp_path):
    logs = []
    first = build_fmu("Motor", tmp_path, log=logs.append)
    assert built_digest(first) == source_digest("Motor")
    build_fmu("Motor", tmp_path, log=logs.append)
    assert logs[-1].endswith("up to date")
    # an FMU built from other sources (simulated by a stale digest) is rebuilt
    stale = tmp_path / "stale.fmu"
    with zipfile.ZipFile(first) as src, zipfile.ZipFile(stale, "w") as dst:
        for item in src.infolist():
            data = b"0" * 64 if item.filename.endswith("digest.txt") else src.read(item)
            dst.writestr(item, data)
    stale.replace(first)
    build_fmu("Motor", tmp_path, log=logs.append)
    assert logs[-1].endswith("built and validated")
    assert built_digest(first) == source_digest("Motor")
