"""An FMU that is not what it says: a model description edited after the build (its code
starts a parameter elsewhere), a built FMU edited in fmus/build/, two connectors reading
one FMU output. Each is refused by name, or rebuilt, never run silently."""

import hashlib
import re
import shutil
import zipfile

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common.errors import FmuError
from robocosim.orchestrator.core.slave import open_slave

DISAGREE = "the FMU's model description and its code disagree"


def _copy_with_description(src, dst, edit):
    """A copy of the FMU `src` at `dst` whose modelDescription.xml is `edit(text)`."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                edited = edit(data.decode("utf-8"))
                assert edited != data.decode("utf-8"), "the edit changed nothing"
                data = edited.encode("utf-8")
            zout.writestr(item, data)
    return dst


def _set_start(name, start):
    """An edit giving variable `name` the start text `start` (the attribute as written)."""
    def edit(text):
        return re.sub(rf'(<ScalarVariable name="{name}"[^>]*>\s*<\w+[^>]*start=")[^"]*"',
                      rf'\g<1>{start}"', text, count=1)
    return edit


def _set_start3(name, start):
    def edit(text):
        return re.sub(rf'(<\w+ name="{name}"[^>]*start=")[^"]*"', rf'\g<1>{start}"', text,
                      count=1)
    return edit


def _initialized(path, name="m"):
    """Instantiate and enter initialization mode (where the check runs); free after."""
    s = open_slave(path, name)
    try:
        s.setup(0.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
    finally:
        s.free()


def _scenario(tmp_path, replace=None, ports=None, base="sim2_task_space.toml"):
    """A copy of a Simulation 2 scenario with its system and FMUs by absolute path."""
    text = (SCENARIOS / base).read_text()
    text = text.replace('system = "systems/motor_arm"',
                        f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
    text = re.sub(r'\n\[replace\]\n(.*\n)*?(?=\n|\[|$)', "\n", text)  # ours replace it
    text = re.sub(r'\n\[ports\]\n(.*\n)*', "\n", text)
    if replace:
        text += "\n[replace]\n" + "".join(f'{k} = "{v}"\n' for k, v in replace.items())
    if ports:
        text += "\n[ports]\n" + "".join(f'"{k}" = "{v}"\n' for k, v in ports.items())
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def _run(path, tmp_path, capsys):
    code = main(["run", str(path), "--stop-time", "0.002", "--no-plots",
                 "--output-dir", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines()


# -- 1. a model description that disagrees with the FMU's code ---------------------------
def test_an_edited_parameter_start_is_refused_by_file_variable_and_both_values(
        fmus, tmp_path, capsys):
    edited = _copy_with_description(fmus["Motor"], tmp_path / "Motor.fmu", _set_start("L1",
                                                                                       "0.05"))
    code, _, err = _run(_scenario(tmp_path, replace={"motor": edited}), tmp_path, capsys)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("robocosim: error: "), err
    line = err[0]
    assert str(edited) in line and DISAGREE in line
    assert "L1" in line and "0.05" in line and "0.025" in line  # declared, the code's
    assert not (tmp_path / "out" / "results.csv").exists() or \
        len((tmp_path / "out" / "results.csv").read_text().splitlines()) <= 1


def test_validate_instantiates_the_fmu_and_reports_the_disagreement(fmus, tmp_path, capsys):
    edited = _copy_with_description(fmus["Motor"], tmp_path / "Motor.fmu", _set_start("L1",
                                                                                       "0.05"))
    assert main(["validate", str(edited)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == f"{edited}: 1 problem(s)"
    assert lines[0].startswith(f"{edited}: {DISAGREE}") and 'L1 is declared start="0.05"' \
        in lines[0]
    assert main(["validate", str(fmus["Motor"])]) == 0
    assert capsys.readouterr().out == f"{fmus['Motor']}: 0 problem(s)\n"


def test_integer_and_boolean_parameters_are_compared_and_every_difference_named(
        fmus, tmp_path):
    def edit(text):
        return _set_start("disturbance_enabled", "false")(_set_start("substeps", "3")(text))

    edited = _copy_with_description(fmus["TwoLinkArm"], tmp_path / "Arm.fmu", edit)
    with pytest.raises(FmuError) as caught:
        _initialized(edited, "arm")
    text = str(caught.value)
    assert DISAGREE in text and str(edited) in text
    assert re.search(r"substeps\b.*\b3\b.*\b1\b", text), text
    assert re.search(r"disturbance_enabled\b.*false.*true", text), text


def test_a_float_start_is_compared_as_its_text_parses_exactly(fmus, tmp_path):
    # the same double written otherwise passes ...
    same = _copy_with_description(fmus["Motor"], tmp_path / "Same.fmu", _set_start("L1",
                                                                                   "2.5e-2"))
    _initialized(same)
    # ... one unit in the last place off does not (0.025 + 1 ulp)
    off = repr(0.025 + 2 ** -58)
    assert float(off) != 0.025
    edited = _copy_with_description(fmus["Motor"], tmp_path / "Ulp.fmu", _set_start("L1", off))
    with pytest.raises(FmuError, match=rf"L1.*{re.escape(off)}.*0\.025"):
        _initialized(edited)


def test_a_start_that_is_not_a_number_of_its_type_is_refused_by_name(fmus, tmp_path):
    edited = _copy_with_description(fmus["Motor"], tmp_path / "Bad.fmu", _set_start("R1",
                                                                                    "one"))
    with pytest.raises(FmuError, match=r"R1.*'one'.*not a Real"):
        _initialized(edited)


def test_a_vendor_c_fmu_is_checked_too(vendor_fmu, tmp_path):
    edited = _copy_with_description(vendor_fmu, tmp_path / "Vendor.fmu", _set_start("L_a1",
                                                                                    "0.03"))
    with pytest.raises(FmuError, match=rf"{DISAGREE}.*L_a1.*0\.03.*0\.025"):
        _initialized(edited)


def test_an_fmi3_fmu_is_checked_with_its_own_types(fmus, tmp_path):
    if "Motor3" not in fmus:
        pytest.skip("pythonfmu3 not installed: Motor3.fmu not built")
    edited = _copy_with_description(fmus["Motor3"], tmp_path / "Motor3.fmu",
                                    _set_start3("R2", "2"))
    with pytest.raises(FmuError, match=rf"{DISAGREE}.*R2.*2.*1"):
        _initialized(edited)


def test_every_fmu_robocosim_builds_agrees_with_its_description(fmus):
    for name, path in fmus.items():  # Motor, TwoLinkArm, Controller, VendorMotor, Motor3
        _initialized(path, name.lower())


def test_the_unedited_simulation_2_runs(fmus, tmp_path, capsys):
    code, out, err = _run(_scenario(tmp_path), tmp_path, capsys)
    assert code == 0, err
    assert "completed" in out


def test_start_values_the_scenario_sets_are_applied_after_the_check(fmus, tmp_path):
    """The check reads the FMU's own values; what robocosim sets afterwards is what runs."""
    s = open_slave(fmus["Motor"], "m")
    try:
        s.setup(0.0)
        s.enter_initialization_mode()
        s.set_value("L1", 0.05)
        assert s.get_real(["L1"]) == [0.05]
        s.exit_initialization_mode()
    finally:
        s.free()


def test_a_parameter_the_master_set_before_initialization_is_not_compared(fmus, tmp_path):
    """FMI 2.0 lets a master set an exact parameter before initialization mode: its value
    is then the master's, not the code's start; the other parameters are still compared."""
    def edit(text):
        return _set_start("R1", "3")(_set_start("L1", "0.05")(text))

    edited = _copy_with_description(fmus["Motor"], tmp_path / "Motor.fmu", edit)
    s = open_slave(edited, "m")
    try:
        s.setup(0.0)
        s.set_value("L1", 0.07)
        with pytest.raises(FmuError) as caught:
            s.enter_initialization_mode()
    finally:
        s.free()
    assert "R1 is declared start=\"3\" but the code has 1.0" in str(caught.value)
    assert "L1" not in str(caught.value)


# -- 2. a built FMU edited in the build folder --------------------------------------------
def _sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_build_records_the_sha256_of_what_it_wrote(fmus):
    for path in fmus.values():
        recorded = path.with_name(path.name + ".sha256").read_text().split()
        assert recorded == [_sha256(path), path.name]  # as sha256sum writes it


def test_an_fmu_edited_in_the_build_folder_is_rebuilt_not_up_to_date(fmus, tmp_path, capsys):
    out = tmp_path / "build"
    out.mkdir()
    for path in fmus.values():  # an up-to-date build folder ...
        for f in (path, path.with_name(path.name + ".sha256")):
            shutil.copy(f, out / f.name)
    motor = out / "Motor.fmu"
    edited = tmp_path / "edited.fmu"  # ... in which the user edits a unit of Motor.fmu
    _copy_with_description(motor, edited, lambda t: t.replace('unit="A"', 'unit="mA"', 1))
    shutil.copy(edited, motor)
    code = main(["build", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert f"{motor}: edited or replaced since the build wrote it (sha256 differs): rebuilt " \
        "and validated" in text
    assert f"{out / 'TwoLinkArm.fmu'}: up to date" in text  # the others untouched
    with zipfile.ZipFile(motor) as z:
        assert 'unit="mA"' not in z.read("modelDescription.xml").decode()
    assert motor.read_bytes() != edited.read_bytes()
    assert (out / "Motor.fmu.sha256").read_text().split()[0] == _sha256(motor)
    code = main(["build", "--out", str(out)])  # and now it is up to date
    assert code == 0 and f"{motor}: up to date" in capsys.readouterr().out


def test_a_built_fmu_without_its_recorded_sha256_is_rebuilt(fmus, tmp_path, capsys):
    from robocosim.fmus.build import build_fmu

    out = tmp_path / "build"
    out.mkdir()
    shutil.copy(fmus["VendorMotor" if "VendorMotor" in fmus else "Motor"], out)
    name = next(out.glob("*.fmu")).stem
    lines = []
    build_fmu(name, out, log=lines.append)
    assert lines == [f"{out / (name + '.fmu')}: not confirmed as the build's (no "
                     f"{name}.fmu.sha256 beside it): rebuilt and validated"]
    assert (out / f"{name}.fmu.sha256").is_file()


# -- 3. two connectors reading one FMU output -----------------------------------------------
VENDOR_PORTS = {"motor.u1": "V_a1", "motor.u2": "V_a2", "motor.qd1": "n_1", "motor.qd2": "n_2",
                "motor.i1": "I_a1", "motor.i2": "I_a2", "motor.tau1": "T_m1",
                "motor.tau2": "T_m2"}


def test_two_ports_onto_one_output_are_refused_by_check_and_run(vendor_fmu, tmp_path, capsys):
    path = _scenario(tmp_path, replace={"motor": vendor_fmu},
                     ports={**VENDOR_PORTS, "motor.i2": "I_a1"}, base="sim2_vendor_motor.toml")
    code = main(["check", str(path)])
    out = capsys.readouterr().out
    problems = [ln for ln in out.splitlines() if ln.startswith("problem:")]
    assert code == 1 and len(problems) == 1, out
    want = "connectors motor.i1 and motor.i2 both read I_a1 of VendorMotor.fmu"
    assert want in problems[0] and "[ports] 'motor.i2'" in problems[0]
    code, _, err = _run(path, tmp_path, capsys)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("robocosim: error: ") and want in err[0]


def test_the_vendor_scenario_as_shipped_still_fits(vendor_fmu, tmp_path, capsys):
    path = _scenario(tmp_path, replace={"motor": vendor_fmu}, ports=VENDOR_PORTS,
                     base="sim2_vendor_motor.toml")
    assert main(["check", str(path)]) == 0, capsys.readouterr().out


def test_two_connectors_onto_aliases_of_one_output_are_refused(vendor_fmu, tmp_path, capsys):
    """An FMU's alias (another name, the same valueReference) is the same variable."""
    def alias(text):
        m = re.search(r'<ScalarVariable name="I_a1".*?</ScalarVariable>', text, re.S)
        twin = m.group(0).replace('name="I_a1"', 'name="I_a1_alias"')
        return text.replace("</ModelVariables>", twin + "\n</ModelVariables>", 1)  # last:
        # the ModelStructure's indices stay right

    fmu = _copy_with_description(vendor_fmu, tmp_path / "Aliased.fmu", alias)
    path = _scenario(tmp_path, replace={"motor": fmu},
                     ports={**VENDOR_PORTS, "motor.i2": "I_a1_alias"},
                     base="sim2_vendor_motor.toml")
    code = main(["check", str(path)])
    out = capsys.readouterr().out
    assert code == 1, out
    assert re.search(r"connectors motor.i1 and motor.i2 both read I_a1 of Aliased.fmu "
                     r"\(I_a1_alias is an alias of it, valueReference \d+\)", out), out


def test_an_ssd_connecting_two_aliases_of_one_output_is_refused(fmus, tmp_path, capsys):
    """No [ports]: the SSD itself names two variables the FMU declares as one."""
    from conftest import write_ssd

    def alias(text):
        m = re.search(r'<ScalarVariable name="tau1".*?</ScalarVariable>', text, re.S)
        twin = m.group(0).replace('name="tau1"', 'name="torque1"')
        return text.replace("</ModelVariables>", twin + "\n</ModelVariables>", 1)

    motor = _copy_with_description(fmus["Motor"], tmp_path / "Motor.fmu", alias)
    ssd = write_ssd(tmp_path / "s.ssd", {"motor": motor, "arm": fmus["TwoLinkArm"]},
                    [("motor.tau1", "arm.tau1"), ("motor.torque1", "arm.tau2")])
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'name = "s"\nsystem = "{ssd}"\n\n[simulation]\nstop_time = 0.01\n'
                        'step_size = 1e-3\n')
    code = main(["check", str(scenario)])
    out = capsys.readouterr().out
    assert code == 1, out
    assert re.search(rf"{re.escape(str(ssd))}: connectors motor.tau1 and motor.torque1 both "
                     r"read tau1 of Motor.fmu \(torque1 is an alias of it, valueReference \d+\)",
                     out), out
    code, _, err = _run(scenario, tmp_path, capsys)
    assert code == 2 and len(err) == 1 and "motor.torque1" in err[0], err
