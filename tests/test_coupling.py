"""Better coupling for the step study: extrapolation, input derivatives, step rejection."""

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS, write_ssd
from robocosim.orchestrator.common.errors import ScenarioError
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.studies.reference import cosim_error_mm, run_reference
from robocosim.orchestrator.system.scenario import Scenario

OPEN_LOOP = {"u1": 3.0, "u2": 1.0, "q2_start": 1.0}
VENDOR = {"motor": str(ROOT / "fmus" / "build" / "VendorMotor.fmu")}
PORTS = {"motor.u1": "V_a1", "motor.u2": "V_a2", "motor.qd1": "n_1", "motor.qd2": "n_2",
         "motor.i1": "I_a1", "motor.i2": "I_a2", "motor.tau1": "T_m1", "motor.tau2": "T_m2"}


def _error(coupling, **kw):
    sc = Scenario(path=None, system=Path(SCENARIOS / "systems" / "motor_arm"), stop_time=0.4,
                  step_size=1e-3, coupling=coupling, start_values=dict(OPEN_LOOP), **kw)
    return cosim_error_mm(run_scenario(sc).results, run_reference(sc))


def test_linear_extrapolation_cuts_the_open_loop_coupling_error(fmus):
    assert _error("extrapolate") < 0.05 * _error("zoh")


def test_input_derivatives_reach_the_fmu_that_can_interpolate(fmus, vendor_fmu):
    # only the vendor motor interpolates (pythonfmu cannot): its qd input gets slopes
    assert _error("input-derivatives", replace=VENDOR, ports=PORTS) < 0.9 * _error(
        "zoh", replace=VENDOR, ports=PORTS)


def test_input_derivatives_are_refused_when_no_fmu_can_interpolate(fmus):
    with pytest.raises(ScenarioError, match="no FMU of the system can interpolate inputs"):
        _error("input-derivatives")


def _refusing_system(tmp_path, faulty_fmu):
    return write_ssd(tmp_path / "f.ssd", {"f": faulty_fmu}, [("u", "f.u"), ("f.y", "y")],
                     connectors=[("u", "input"), ("y", "output")])


def test_step_rejection_halves_a_refused_step_and_finishes(faulty_fmu, tmp_path):
    sc = Scenario(path=None, system=_refusing_system(tmp_path, faulty_fmu), stop_time=0.05,
                  step_size=1e-3, step_rejection=True,
                  start_values={"u": 2.0, "f.max_step": 3e-4})
    r = run_scenario(sc)
    assert r.completed, r.stop_reason
    assert r.rejected_steps == 50 * 3  # 1 ms -> 2 x 0.5 ms -> 4 x 0.25 ms: 3 rejections a step
    assert np.allclose(r.results["y"], 2.0 * r.results["time"])  # the state was restored


def test_without_step_rejection_the_refused_step_stops_the_run(faulty_fmu, tmp_path):
    sc = Scenario(path=None, system=_refusing_system(tmp_path, faulty_fmu), stop_time=0.05,
                  step_size=1e-3, start_values={"u": 2.0, "f.max_step": 3e-4})
    r = run_scenario(sc)
    assert not r.completed and "longer than 0.0003 s" in r.stop_reason
