"""A vendor FMU that follows other unit conventions than ours, swapped in by configuration:
`rpm` written without `rad`, `mA`, no unit definitions at all; `[ports]` stating units
or conversions; `check` and `run` refusing the same things with the same words."""

import re
import zipfile

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common.errors import RobocosimError
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario

VENDOR_FMU = ROOT / "fmus" / "build" / "VendorMotor.fmu"
pytestmark = pytest.mark.usefixtures("vendor_fmu")  # skips without a C compiler
RPM_WITH_RAD = '<Unit name="rpm"><BaseUnit rad="1" s="-1" factor="0.10471975511965977"/></Unit>'
RPM_NO_RAD = '<Unit name="rpm"><BaseUnit s="-1" factor="0.10471975511965977"/></Unit>'
PORTS = """[ports]
"motor.u1" = "V_a1"
"motor.u2" = "V_a2"
"motor.qd1" = "n_1"
"motor.qd2" = "n_2"
"motor.i1" = "I_a1"
"motor.i2" = "I_a2"
"motor.tau1" = "T_m1"
"motor.tau2" = "T_m2"
"""


def vendor_variant(tmp_path, name, edit):
    """The C vendor motor with its model description rewritten: another vendor's FMU."""
    out = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(VENDOR_FMU) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                new = edit(text)
                assert new != text, "the edit changed nothing"
                data = new.encode()
            zout.writestr(item, data)
    return out


def scenario(tmp_path, fmu, ports=PORTS, extra=""):
    f = tmp_path / "swap.toml"
    f.write_text(f'''name = "swap"
system = "{SCENARIOS / "systems" / "motor_arm"}"
[simulation]
stop_time = 0.3
step_size = 1e-4
[controller]
name = "task_space"
parameters = {{ beta = 100.0, lambda = 4.0, gamma = 6.0 }}
[replace]
motor = "{fmu}"
{ports}{extra}''')
    return f


def task_error(results):
    return np.hypot(results["x_d"] - results["x"], results["y_d"] - results["y"])


@pytest.fixture(scope="module")
def reference_error(fmus):
    """Simulation 2 on our own pythonfmu motor, 0.3 s."""
    sc = load_scenario(SCENARIOS / "sim2_task_space.toml").copy(stop_time=0.3)
    return task_error(run_scenario(sc).results)


def test_rpm_written_without_rad_converts_and_check_says_why(fmus, tmp_path, capsys,
                                                              reference_error):
    fmu = vendor_variant(tmp_path, "NoRad", lambda t: t.replace(RPM_WITH_RAD, RPM_NO_RAD))
    f = scenario(tmp_path, fmu)
    assert main(["check", str(f)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"motor.qd1\s+n_1\s+input\s+Real\s+rpm\s+rad/s\s+x 9.549296586\s+"
                     r"\('rpm' and 'rad/s' differ only in the rad exponent \(rad is a "
                     r"pseudo-unit in FMI\): converted\)", out), out
    e = task_error(run_scenario(load_scenario(f)).results)
    assert np.max(np.abs(e - reference_error)) <= 1e-6 * np.max(reference_error)


def test_an_fmu_without_unit_definitions_is_refused_naming_the_unit(fmus, tmp_path, capsys):
    fmu = vendor_variant(tmp_path, "NoDefs", lambda t: re.sub(
        r"<UnitDefinitions>.*</UnitDefinitions>", "", t, flags=re.S))
    f = scenario(tmp_path, fmu)
    words = (r"\[ports\] 'motor.i1' \(I_a1\): unit 'mA' has no definition on its side \(an "
             r"FMU's units are those of its own UnitDefinitions; .*\), so 'mA' -> 'A' cannot be "
             r"converted: state the conversion")
    with pytest.raises(RobocosimError, match=words):
        run_scenario(load_scenario(f))
    assert main(["check", str(f)]) >= 1  # the same finding, the same words
    assert re.search(words, capsys.readouterr().out)
    assert main(["run", str(f), "--output-dir", str(tmp_path / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(words, err[0]), err


def test_ports_state_the_units_of_an_fmu_that_defines_none(fmus, tmp_path, reference_error):
    fmu = vendor_variant(tmp_path, "NoDefs", lambda t: re.sub(
        r"<UnitDefinitions>.*</UnitDefinitions>", "", t, flags=re.S))
    ports = PORTS
    for conn, var, unit in (("qd1", "n_1", "rpm"), ("qd2", "n_2", "rpm"),
                            ("i1", "I_a1", "mA"), ("i2", "I_a2", "mA"),
                            ("u1", "V_a1", "V"), ("u2", "V_a2", "V"),
                            ("tau1", "T_m1", "N.m"), ("tau2", "T_m2", "N.m")):
        ports = ports.replace(f'"motor.{conn}" = "{var}"',
                              f'"motor.{conn}" = {{ variable = "{var}", unit = "{unit}" }}')
    e = task_error(run_scenario(load_scenario(scenario(tmp_path, fmu, ports))).results)
    assert np.max(np.abs(e - reference_error)) <= 1e-6 * np.max(reference_error)


def test_ports_state_a_conversion_by_factor(fmus, tmp_path, reference_error):
    """Current in mA stated as factor 1e-3 (connector A = 1e-3 * variable), speed as
    factor 60 / (2 pi) is the wrong way round on purpose first: a different answer."""
    fmu = vendor_variant(tmp_path, "NoDefs", lambda t: re.sub(
        r"<UnitDefinitions>.*</UnitDefinitions>", "", t, flags=re.S))
    rpm = 2 * np.pi / 60
    ports = (PORTS.replace('"motor.i1" = "I_a1"', '"motor.i1" = { variable = "I_a1", factor '
                           '= 1e-3 }').replace('"motor.i2" = "I_a2"', '"motor.i2" = { variable '
                                               '= "I_a2", factor = 1e-3 }')
             .replace('"motor.qd1" = "n_1"', f'"motor.qd1" = {{ variable = "n_1", factor = '
                      f'{rpm!r} }}').replace('"motor.qd2" = "n_2"', f'"motor.qd2" = {{ '
                                             f'variable = "n_2", factor = {rpm!r} }}'))
    for conn, var in (("u1", "V_a1"), ("u2", "V_a2"), ("tau1", "T_m1"), ("tau2", "T_m2")):
        ports = ports.replace(f'"motor.{conn}" = "{var}"',
                              f'"motor.{conn}" = {{ variable = "{var}", factor = 1.0 }}')
    e = task_error(run_scenario(load_scenario(scenario(tmp_path, fmu, ports))).results)
    assert np.max(np.abs(e - reference_error)) <= 1e-6 * np.max(reference_error)


def test_a_variable_without_any_unit_is_not_converted_by_one(fmus, tmp_path):
    fmu = vendor_variant(tmp_path, "Unitless", lambda t: t.replace(
        'initial="exact" description="armature current, motor 1"><Real unit="mA" start="0"/>',
        'initial="exact" description="armature current, motor 1"><Real start="0"/>'))
    with pytest.raises(RobocosimError, match=r"\[ports\] 'motor.i1' \(I_a1\): one side has no "
                                             r"unit while the other is in 'A'"):
        run_scenario(load_scenario(scenario(tmp_path, fmu)))


@pytest.mark.parametrize("entry, message", [
    ('"motor.i1" = { variable = "I_a1", unti = "mA" }',
     r"swap.toml, line 16: \[ports\] 'motor.i1': unknown key 'unti'.*close: unit"),
    ('"motor.i1" = { variable = "I_a1", unit = "mA", factor = 1.0 }',
     r"swap.toml, line 16: \[ports\] 'motor.i1': give unit or factor/offset, not both"),
    ('"motor.i1" = { unit = "mA" }', r"swap.toml, line 16: \[ports\] 'motor.i1' needs a "
                                     "variable"),
    ('"motor.i1" = 3', r"swap.toml, line 16: \[ports\] 'motor.i1' must be a variable name or a "
                       "table"),
    ('"motori1" = "I_a1"', r"swap.toml, line 16: \[ports\] 'motori1' must be "
                           r"'component.connector'"),
])
def test_every_ports_key_is_checked_with_its_line(tmp_path, entry, message):
    ports = PORTS.replace('"motor.i1" = "I_a1"', entry)
    with pytest.raises(RobocosimError, match=message):
        load_scenario(scenario(tmp_path, VENDOR_FMU, ports))


def _same_refusal_in_check_and_run(f, capsys, words):
    assert main(["check", str(f)]) >= 1
    out = capsys.readouterr().out
    assert re.search(words, out), out
    assert main(["run", str(f), "--output-dir", str(f.parent / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert re.search(words, err), err


def test_unknown_ports_connector_is_refused_by_check_and_run(fmus, tmp_path, capsys):
    f = scenario(tmp_path, VENDOR_FMU, PORTS + '"motor.qd3" = "n_3"\n')
    _same_refusal_in_check_and_run(f, capsys, r"swap.toml, line 20: \[ports\] 'motor.qd3': "
                                              r"component 'motor' has no connector 'qd3' "
                                              r"\(close: qd2, qd1")


def test_a_port_mapped_onto_an_output_is_refused_by_check_and_run(fmus, tmp_path, capsys):
    f = scenario(tmp_path, VENDOR_FMU, PORTS.replace('"motor.u1" = "V_a1"',
                                                     '"motor.u1" = "I_a2"'))
    _same_refusal_in_check_and_run(f, capsys, r"swap.toml, line 12: \[ports\] 'motor.u1': I_a2 "
                                              r"is output, but the connections use motor.u1 as "
                                              r"an input: output to output is not allowed")


def test_an_input_connected_twice_is_refused_by_check_and_run(fmus, tmp_path, capsys):
    """Two SSD connectors mapped onto one vendor input."""
    f = scenario(tmp_path, VENDOR_FMU, PORTS.replace('"motor.u2" = "V_a2"',
                                                     '"motor.u2" = "V_a1"'))
    _same_refusal_in_check_and_run(f, capsys, r"input motor.V_a1 is connected twice \(from u1 "
                                              r"and from u2\)")


@pytest.mark.parametrize("extra, words", [
    ('\n[output]\nvariables = ["arm.enrgy"]\n',
     r"swap.toml: output variable 'arm.enrgy': no such instance.variable \(close: arm.energy"),
    ('\n[start_values]\n"motor.R_a3" = 1.0\n',
     r"swap.toml, line 22: start value 'motor.R_a3': motor has no variable 'R_a3' \(close: "
     r"R_a2, R_a1"),
])
def test_scenario_mistakes_are_found_by_check_as_run_finds_them(fmus, tmp_path, capsys, extra,
                                                                 words):
    _same_refusal_in_check_and_run(scenario(tmp_path, VENDOR_FMU, extra=extra), capsys, words)


def test_a_controller_on_a_system_without_its_connectors_is_found_by_check(fmus, tmp_path,
                                                                           capsys):
    f = tmp_path / "rigid.toml"
    f.write_text(f'system = "{SCENARIOS / "systems" / "rigid_arm"}"\n[controller]\n'
                 'name = "task_space"\n')
    _same_refusal_in_check_and_run(f, capsys, r"controller 'task_space' needs system output "
                                              r"connector\(s\) i1, i2, which .* does not have")


def test_a_missing_replacement_fmu_is_one_problem_not_one_per_port(fmus, tmp_path, capsys):
    f = scenario(tmp_path, tmp_path / "NoSuch.fmu")
    assert main(["check", str(f)]) == 1
    out = capsys.readouterr().out
    assert "component 'motor': " in out and "NoSuch.fmu: FMU file not found" in out


def test_a_ports_unit_that_contradicts_the_fmu_is_noted(fmus, tmp_path, capsys):
    ports = PORTS.replace('"motor.i1" = "I_a1"', '"motor.i1" = { variable = "I_a1", unit = '
                                                 '"A" }')
    assert main(["check", str(scenario(tmp_path, VENDOR_FMU, ports))]) == 0
    out = capsys.readouterr().out
    assert "note: motor.i1: [ports] states 'A', but VendorMotor declares 'mA' for I_a1 (which " \
           "would convert by x 0.001)" in out


@pytest.mark.parametrize("extra, words", [
    ('\n[start_values]\n"u1" = 5.0\n', r"start value\(s\) u1: the controller drives these "
                                       "inputs from its first sample"),
    ("", r"initial_state.from_controller places the arm on the path at t = 0, but start_time "
         "= 0.5 s"),
])
def test_settings_the_controller_would_override_are_refused(fmus, tmp_path, capsys, extra,
                                                             words):
    f = scenario(tmp_path, VENDOR_FMU, extra=extra)
    if not extra:
        f.write_text(f.read_text().replace("stop_time = 0.3", "start_time = 0.5\n"
                                                              "stop_time = 0.6"))
    _same_refusal_in_check_and_run(f, capsys, words)
