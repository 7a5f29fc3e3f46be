"""A vendor's FMU swapped in by configuration alone: the C motor with mA, rpm, V_a1."""

import re
import zipfile

import numpy as np
import pytest
from conftest import SCENARIOS, STEPPERS
from robocosim.fmus.build import validate
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common.errors import FmuError, ScenarioError
from robocosim.orchestrator.core.slave import Fmi2Slave
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario

VENDOR = SCENARIOS / "sim2_vendor_motor.toml"
pytestmark = pytest.mark.usefixtures("vendor_fmu")  # skips without a C compiler


def _edited(src, dst, edit):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst


def _scenario_with(tmp_path, text_edit=lambda t: t, fmu=None):
    text = VENDOR.read_text().replace('system = "systems/motor_arm"',
                                      f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
    fmu = fmu or (SCENARIOS.parent / "fmus" / "build" / "VendorMotor.fmu")
    text = text.replace('motor = "../fmus/build/VendorMotor.fmu"', f'motor = "{fmu}"')
    f = tmp_path / "s.toml"
    f.write_text(text_edit(text))
    return f


def test_vendor_fmu_passes_fmpy_validate(vendor_fmu):
    assert validate(vendor_fmu) == []


def test_swapped_vendor_motor_matches_the_pythonfmu_motor_run(fmus):
    ours = run_scenario(load_scenario(SCENARIOS / "sim2_task_space.toml")).results
    theirs = run_scenario(load_scenario(VENDOR)).results
    e_ours = np.hypot(ours["x_d"] - ours["x"], ours["y_d"] - ours["y"])
    e_theirs = np.hypot(theirs["x_d"] - theirs["x"], theirs["y_d"] - theirs["y"])
    assert np.max(np.abs(e_ours - e_theirs)) <= 1e-6 * np.max(e_ours)
    # the system outputs are in the SSD's units again: A, not mA
    assert np.allclose(theirs["i1"], ours["i1"], rtol=1e-6, atol=1e-9)


def test_check_reports_ports_units_conversions_and_flags(fmus, capsys):
    assert main(["check", str(VENDOR)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"motor.i1\s+I_a1\s+output\s+Real\s+mA\s+A\s+x 0.001", out)
    assert re.search(r"motor.qd1\s+n_1\s+input\s+Real\s+rpm\s+rad/s\s+x 9.5492965", out)
    assert "canGetAndSetFMUstate" in out and "0 problem(s)" in out


def test_renamed_port_that_is_not_mapped_is_named_with_close_names(fmus, tmp_path):
    f = _scenario_with(tmp_path, lambda t: t.replace('"motor.u1" = "V_a1"\n', ""))
    with pytest.raises(ScenarioError, match=r"motor.u1: VendorMotor.fmu has no variable 'u1' "
                                            r"\(map it in \[ports\]\) "
                                            r"\(its inputs: V_a1, V_a2, n_1, n_2\)"):
        run_scenario(load_scenario(f))
    assert main(["check", str(f)]) == 1


def test_unit_that_cannot_be_converted_names_both_units(fmus, vendor_fmu, tmp_path):
    bad = _edited(vendor_fmu, tmp_path / "BadUnits.fmu", lambda x: x.replace(
        '<Real unit="mA" start="0"/></ScalarVariable>\n    <ScalarVariable name="I_a2"',
        '<Real unit="rpm" start="0"/></ScalarVariable>\n    <ScalarVariable name="I_a2"', 1))
    f = _scenario_with(tmp_path, fmu=bad)
    with pytest.raises(ScenarioError, match=r"s.toml, line \d+: \[ports\] 'motor.i1' \(I_a1\): "
                                            r"unit 'rpm' \(s=-1 rad=1 factor=0.104719755\d+\) "
                                            r"cannot be converted to 'A' \(A=1\): different "
                                            r"dimensions"):
        run_scenario(load_scenario(f))
    assert main(["check", str(f)]) == 1


def test_capability_flags_that_forbid_what_the_scenario_asks_are_refused(fmus, tmp_path):
    f = _scenario_with(tmp_path, lambda t: t.replace('algorithm = "jacobi"',
                                                     'algorithm = "jacobi"\nstep_rejection = true'))
    with pytest.raises(ScenarioError, match=r"VendorMotor: canGetAndSetFMUstate is false, but "
                                            r"the scenario asks for step rejection"):
        run_scenario(load_scenario(f))


def test_fmu_instantiable_once_per_process_is_refused_a_second_time(vendor_fmu, tmp_path):
    flag = "canBeInstantiatedOnlyOncePerProcess"
    once = _edited(vendor_fmu, tmp_path / "Once.fmu",
                   lambda x: x.replace(f'{flag}="false"', f'{flag}="true"'))
    first = Fmi2Slave(once, "m1")
    try:
        with pytest.raises(FmuError, match="can be instantiated only once per process, and "
                                           "instance 'm1' is alive"):
            Fmi2Slave(once, "m2")
    finally:
        first.free()
    Fmi2Slave(once, "m3").free()  # after the first is freed, a new one is fine


@pytest.mark.parametrize("stepper", STEPPERS)
def test_vendor_fmu_error_in_do_step_stops_cleanly_and_keeps_results(fmus, tmp_path, stepper):
    f = _scenario_with(tmp_path, lambda t: t + '\n[start_values]\n"motor.fault_time" = 0.05\n')
    r = run_scenario(load_scenario(f), stepper=stepper)
    assert not r.completed
    assert re.search(r"motor: fmi2DoStep returned error \(winding temperature sensor fault at "
                     r"t = 0.0501 s\) at t = 0.05 s", r.stop_reason), r.stop_reason
    assert r.results["time"][-1] == pytest.approx(0.05)
    assert len(r.results) == 501 and np.all(np.isfinite(r.results["x"]))
