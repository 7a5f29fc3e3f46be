"""Inputs an independent tester tried (two rounds, about 400 commands) that once gave a
plausible wrong answer, a traceback or a misleading line; each is now refused by name."""

import re
import zipfile

import pytest
from conftest import ROOT, SCENARIOS
from robocosim.orchestrator.cli.main import main

SIM2 = SCENARIOS / "sim2_task_space.toml"
VENDOR_FMU = ROOT / "fmus" / "build" / "VendorMotor.fmu"


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def scenario(tmp_path, edit):
    text = SIM2.read_text().replace('system = "systems/motor_arm"',
                                    f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
    f = tmp_path / "s.toml"
    f.write_text(edit(text))
    return f


def run(tmp_path, *args):
    return main(["run", *map(str, args), "--stop-time", "0.01", "--no-plots",
                 "--output-dir", str(tmp_path / "o")])


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace('name = "task_space"', 'name = ""'), r"\[controller\] needs a name"),
    (lambda t: t.replace('name = "sim2_task_space"', 'name = "../../../tmp/x"'),
     r"name = '../../../tmp/x' must be a plain file name"),
    (lambda t: t.replace('name = "sim2_task_space"', 'name = "/tmp/abs"'),
     r"name = '/tmp/abs' must be a plain file name"),
])
def test_scenario_values_that_would_mislead_are_refused(fmus, tmp_path, capsys, edit, words):
    f = scenario(tmp_path, edit)
    assert f.read_text() != SIM2.read_text()
    assert run(tmp_path, f) == 2
    assert re.search(words, one_line(capsys))


def test_a_byte_order_mark_is_read_as_utf8(fmus, tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + scenario(tmp_path, lambda t: t).read_bytes())
    assert run(tmp_path, f) == 0


@pytest.mark.parametrize("args, words", [
    (["--set", "arm.m2=1", "--set", "arm.m2=2"], "--set arm.m2: given twice ('1' and '2')"),
    (["--output-dir", ""], "--output-dir '.': give a folder of its own for the files (not "
                            "the current one)"),
    (["--output-dir", "/"], "--output-dir '/': give a folder of its own for the files (not "
                            "the filesystem's root)"),
    (["--step-size", "1_0e-5"], "argument --step-size: invalid number: '1_0e-5'"),
    (["--set", "controller.beta=1_00"], "parameter beta = '1_00': expected a finite number"),
])
def test_command_line_values_are_honoured_exactly_or_refused(fmus, tmp_path, capsys, args,
                                                             words):
    argv = ["run", str(SIM2), "--stop-time", "0.01", "--no-plots", *args,
            *(["--output-dir", str(tmp_path / "o")] if "--output-dir" not in args else [])]
    try:
        code = main(argv)
    except SystemExit as usage:  # argparse's own refusal
        code = usage.code
    assert code == 2
    assert words in one_line(capsys)


def test_an_fmu_given_to_run_is_named(fmus, tmp_path, capsys):
    assert run(tmp_path, VENDOR_FMU) == 2
    assert "VendorMotor.fmu: an FMU; run and check take a scenario" in one_line(capsys)


def test_a_refused_run_leaves_no_folder_behind(fmus, tmp_path, capsys):
    assert run(tmp_path, SIM2, "--set", "arm.m2=heavy") == 2
    assert not (tmp_path / "o").exists()


def _edited_vendor(tmp_path, name, edit):
    from test_foreign_conventions import vendor_variant

    return vendor_variant(tmp_path, name, edit)


def _swap(tmp_path, fmu):
    text = (SCENARIOS / "sim2_vendor_motor.toml").read_text()
    text = text.replace('system = "systems/motor_arm"',
                        f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
    f = tmp_path / "swap.toml"
    f.write_text(text.replace('motor = "../fmus/build/VendorMotor.fmu"', f'motor = "{fmu}"'))
    return f


@pytest.mark.usefixtures("vendor_fmu")
def test_an_fmu_unit_unlike_its_usual_meaning_is_noted(fmus, tmp_path, capsys):
    fmu = _edited_vendor(tmp_path, "Odd", lambda t: t.replace(
        '<Unit name="mA"><BaseUnit A="1" factor="0.001"/>',
        '<Unit name="mA"><BaseUnit A="1" factor="0.01"/>'))
    assert main(["check", str(_swap(tmp_path, fmu))]) == 0
    assert "note: motor: VendorMotor defines 'mA' as A=1 factor=0.01, not the usual A=1 " \
           "factor=0.001; its own definition is used" in capsys.readouterr().out


@pytest.mark.usefixtures("vendor_fmu")
def test_inputs_sharing_a_value_reference_are_refused(fmus, tmp_path, capsys):
    fmu = _edited_vendor(tmp_path, "Alias", lambda t: t.replace(
        'name="V_a2" valueReference="1"', 'name="V_a2" valueReference="0"'))
    assert main(["check", str(_swap(tmp_path, fmu))]) == 1
    assert "inputs V_a1 and V_a2 of Alias.fmu share valueReference 0: setting one sets the " \
           "other" in capsys.readouterr().out


@pytest.mark.usefixtures("vendor_fmu")
def test_a_library_named_unlike_the_model_identifier_is_named(fmus, tmp_path, capsys):
    fmu = _edited_vendor(tmp_path, "Ident", lambda t: t.replace(
        'modelIdentifier="VendorMotor"', 'modelIdentifier="Acme"'))
    assert main(["validate", str(fmu)]) == 1
    assert "no binaries/linux64/Acme.* for modelIdentifier 'Acme'; binaries/linux64/ holds: " \
           "VendorMotor.so" in capsys.readouterr().out


def test_sweep_values_are_numbers_as_typed(fmus, tmp_path, capsys):
    code = main(["sweep", str(SIM2), "--step-sizes", "1e-4", "--param", "arm.m2=1_0",
                 "--output-dir", str(tmp_path / "sw")])
    assert code == 2
    assert "--param arm.m2: '1_0' is not a number as typed" in one_line(capsys)


def test_reference_runs_the_plant_the_cosimulation_ran(fmus, tmp_path):
    import json

    out = tmp_path / "r"
    assert main(["run", str(SIM2), "--stop-time", "0.2", "--no-plots", "--reference",
                 "--set", "arm.disturbance_scale=3", "--set", "motor.i1_start=1",
                 "--output-dir", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["cosim_error_mm"] < 0.05  # the same plant: only the coupling differs


def test_reference_refuses_a_plant_whose_connections_are_transformed(fmus, tmp_path):
    from robocosim.orchestrator.common.errors import ScenarioError
    from robocosim.orchestrator.studies.reference import run_reference
    from robocosim.orchestrator.system.scenario import Scenario
    from test_ssp_standard import TAU1, system_copy

    folder = system_copy(tmp_path, lambda t: t.replace(
        TAU1, TAU1[:-2] + '><ssc:LinearTransformation factor="2"/></ssd:Connection>'))
    with pytest.raises(ScenarioError, match=r"reference: connection motor.tau1 -> arm.tau1 is "
                                            r"transformed \(x 2 \+ 0\)"):
        run_reference(Scenario(path=None, system=folder, stop_time=0.01, step_size=1e-4))


def test_an_ssp_source_that_climbs_out_of_the_archive_is_refused(fmus, tmp_path):
    from robocosim.orchestrator.common.errors import SystemError_
    from robocosim.orchestrator.system.ssd import read_system
    from test_ssp_standard import SHIPPED

    ssp = tmp_path / "out.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", SHIPPED.read_text().replace(
            "../../../fmus/build/Motor.fmu", "../elsewhere/Motor.fmu"))
    with pytest.raises(SystemError_, match="source '../elsewhere/Motor.fmu' escapes the .ssp"):
        read_system(ssp)


@pytest.mark.parametrize("extra, words", [
    ('algorithm = "gauss-seidel"\norder = ["arm", "arm"]',
     r"Gauss-Seidel order \['arm', 'arm'\] must list each instance once"),
    ('algorithm = "jacobi"\norder = ["arm", "motor"]',
     "is for gauss-seidel; the jacobi algorithm steps every"),
])
def test_an_order_run_refuses_is_found_by_check(fmus, tmp_path, capsys, extra, words):
    f = scenario(tmp_path, lambda t: t.replace('algorithm = "jacobi"', extra))
    assert main(["check", str(f)]) == 1
    assert re.search(words, capsys.readouterr().out)
    assert run(tmp_path, f) == 2
    assert re.search(words, one_line(capsys))


def test_two_names_setting_one_variable_to_different_values_are_refused(fmus, tmp_path,
                                                                        capsys):
    assert run(tmp_path, SIM2, "--set", "q1_start=0.1", "--set", "arm.q1_start=0.3") == 2
    assert "start values 'q1_start' and 'arm.q1_start' both set arm.q1_start, to 0.1 and " \
           "0.3" in one_line(capsys)


def test_an_unused_ssd_connector_still_names_its_fmu_variable(fmus, tmp_path):
    from robocosim.orchestrator.system.fitting import fit_system
    from robocosim.orchestrator.system.ssd import read_system
    from test_ssp_standard import system_copy

    folder = system_copy(tmp_path, lambda t: t.replace(
        '<ssd:Connector name="u2" kind="input"><ssc:Real unit="V"/></ssd:Connector>\n'
        '            <ssd:Connector name="qd1"',
        '<ssd:Connector name="u2" kind="input"><ssc:Real unit="V"/></ssd:Connector>\n'
        '            <ssd:Connector name="L1" kind="calculatedParameter"><ssc:Real/>'
        '</ssd:Connector>\n            <ssd:Connector name="qd1"', 1))
    problems = fit_system(read_system(folder), {}, {}).problems
    assert len(problems) == 1 and "the SSD declares it calculatedParameter Real, but " \
        "Motor.fmu has L1 as parameter Real" in problems[0]


def test_build_sources_with_their_own_units_table_is_refused(tmp_path, capsys):
    import shutil

    src = tmp_path / "src"
    shutil.copytree(ROOT / "fmus", src, ignore=shutil.ignore_patterns("build", "__pycache__"))
    (src / "units.py").write_text((src / "units.py").read_text().replace('"A": {"A": 1}',
                                                                         '"A": {"A": 2}'))
    assert main(["build", "--sources", str(src), "--out", str(tmp_path / "b")]) == 2
    assert "units.py: differs from robocosim's fmus/units.py" in one_line(capsys)


@pytest.mark.parametrize("edit, words", [
    (lambda t: t + '\n[output]\nvariables = [1]\n', r"variables must be a list of names "
                                                    r"\(strings\), got \[1\]"),
    (lambda t: t.replace("[controller]", "[initial_state]\nlink_lengths = [true, 1]\n\n"
                                         "[controller]"), r"link_lengths must be two numbers"),
])
def test_scenario_lists_of_the_wrong_kind_are_one_line(fmus, tmp_path, capsys, edit, words):
    assert run(tmp_path, scenario(tmp_path, edit)) == 2
    assert re.search(words, one_line(capsys))


def test_a_controller_period_longer_than_the_run_is_refused(fmus, tmp_path, capsys):
    assert run(tmp_path, SIM2, "--controller-period", "0.02") == 2
    assert "controller period 0.02 s is longer than the run" in one_line(capsys)


@pytest.mark.usefixtures("vendor_fmu")
@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace('name="R_a2"', 'name="R_a1"'), "declares variable 'R_a1' twice"),
    (lambda t: t.replace('name="V_a1" valueReference="0"', 'name="V_a1" valueReference="-1"'),
     "variable 'V_a1' has valueReference -1, outside 0 .. 4294967295"),
])
def test_variables_a_master_cannot_address_are_refused(fmus, tmp_path, capsys, edit, words):
    fmu = _edited_vendor(tmp_path, "Bad", edit)
    assert main(["check", str(_swap(tmp_path, fmu))]) >= 1
    assert words in capsys.readouterr().out


def test_a_start_value_overriding_the_controller_s_initial_state_is_warned(fmus, tmp_path,
                                                                          caplog):
    assert run(tmp_path, SIM2, "--set", "arm.q1_start=0.4") == 0
    assert any("start value arm.q1_start overrides the controller's initial state" in
               r.getMessage() for r in caplog.records)


@pytest.mark.usefixtures("vendor_fmu")
def test_a_start_value_on_a_renamed_connector_is_converted_to_the_variable_s_unit(fmus):
    from robocosim.orchestrator.system.fitting import fit_system
    from robocosim.orchestrator.system.scenario import CommandLineValue, load_scenario
    from robocosim.orchestrator.system.ssd import read_system

    sc = load_scenario(SCENARIOS / "sim2_vendor_motor.toml")
    sc.start_values["motor.qd1"] = CommandLineValue("1.0")  # rad/s at the SSD's connector
    fit = fit_system(read_system(sc.system), sc.replace, sc.ports, sc)
    assert fit.problems == []
    assert fit.start_values["motor.n_1"] == pytest.approx(60 / (2 * 3.141592653589793))


def test_a_scenario_file_name_that_is_no_plain_name_still_loads(fmus, tmp_path):
    from robocosim.orchestrator.system.scenario import load_scenario

    f = tmp_path / "run (copy).toml"
    f.write_text(scenario(tmp_path, lambda t: t.replace('name = "sim2_task_space"\n', ""))
                 .read_text())
    assert load_scenario(f).name == "run _copy_"


@pytest.mark.parametrize("setting, source", [("motor.qd1=5", "arm.qd1"),
                                             ("arm.tau1=100", "motor.tau1")])
def test_a_start_value_for_an_input_a_connection_feeds_is_refused(fmus, tmp_path, capsys,
                                                                  setting, source):
    """Once accepted, recorded in run.json and without effect (the connection sets the
    input at initialisation and every step): now refused, naming the source."""
    assert run(tmp_path, SIM2, "--set", setting) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    name = setting.split("=")[0]
    assert f"start value(s) {name} (fed by {source})" in line, line
    assert "would not be used" in line


def test_a_declared_input_left_out_of_the_connections_is_warned_of(fmus, tmp_path, capsys,
                                                                    caplog):
    """motor.qd2 declared as a connector but its connection deleted: the back EMF of
    motor 2 stays 0 for the whole run. Allowed by SSP, so a warning, in check and run."""
    ssd = (SCENARIOS / "systems" / "motor_arm" / "SystemStructure.ssd").read_text()
    ssd = ssd.replace("../../../fmus/build/", f"{ROOT / 'fmus' / 'build'}/")
    line = '<ssd:Connection startElement="arm" startConnector="qd2" endElement="motor" ' \
           'endConnector="qd2"/>'
    assert line in ssd
    (tmp_path / "SystemStructure.ssd").write_text(ssd.replace(line, ""))
    bonds = 'power_bonds = [["motor.tau1", "arm.qd1"], ["motor.tau2", "arm.qd2"]]\n'
    f = scenario(tmp_path, lambda t: t.replace(
        f'system = "{SCENARIOS / "systems" / "motor_arm"}"', f'system = "{tmp_path}"')
        .replace(bonds, ""))  # the bond of motor 2 is broken with its connection
    said = "motor.qd2: an input the SSD declares, in no connection and set by no value"
    assert main(["check", str(f)]) == 0
    assert said in capsys.readouterr().out
    with caplog.at_level("WARNING", logger="robocosim"):
        assert run(tmp_path, f) == 0
    assert said in caplog.text


def test_an_empty_folder_as_the_scenario_says_what_a_system_folder_holds(tmp_path, capsys):
    folder = tmp_path / "adir"
    folder.mkdir()
    assert main(["run", str(folder)]) == 2
    assert one_line(capsys) == (f"robocosim: error: {folder}: a folder without "
                                "SystemStructure.ssd (an SSP system folder holds one)")


def test_rejection_max_change_without_step_rejection_is_refused(fmus, tmp_path, capsys):
    """Once recorded in run.json and used by nothing (no step is ever rejected)."""
    f = scenario(tmp_path, lambda t: t.replace("[simulation]",
                                               "[simulation]\nrejection_max_change = 3.0"))
    assert run(tmp_path, f) == 2
    assert "rejection_max_change = 3 is used by step rejection only, which is off" in \
        one_line(capsys)


def test_check_finds_what_only_the_runs_set_up_refuses(fmus, tmp_path, capsys):
    """A power bond over a deleted connection: `run` refuses it when it sets the run up;
    `check` said 0 problems. It now sets the run up too (and undoes it)."""
    ssd = (SCENARIOS / "systems" / "motor_arm" / "SystemStructure.ssd").read_text()
    ssd = ssd.replace("../../../fmus/build/", f"{ROOT / 'fmus' / 'build'}/")
    line = '<ssd:Connection startElement="arm" startConnector="qd2" endElement="motor" ' \
           'endConnector="qd2"/>'
    (tmp_path / "SystemStructure.ssd").write_text(ssd.replace(line, ""))
    f = scenario(tmp_path, lambda t: t.replace(
        f'system = "{SCENARIOS / "systems" / "motor_arm"}"', f'system = "{tmp_path}"'))
    assert main(["check", str(f)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == "1 problem(s)"
    assert "arm.qd2 is connected to no input of 'motor'" in out[-2]
    assert run(tmp_path, f) == 2
    assert "arm.qd2 is connected to no input of 'motor'" in capsys.readouterr().err


def test_a_system_connector_in_another_unit_than_the_controller_uses_is_refused(
        fmus, tmp_path, capsys):
    """u1 declared in mV (defined, factor 0.001): the law's volts reached the motor
    divided by 1000 and the run was silently UNSTABLE. Now refused by check and run."""
    ssd = (SCENARIOS / "systems" / "motor_arm" / "SystemStructure.ssd").read_text()
    ssd = ssd.replace("../../../fmus/build/", f"{ROOT / 'fmus' / 'build'}/")
    line = '<ssd:Connector name="u1" kind="input"><ssc:Real unit="V"/></ssd:Connector>'
    assert ssd.count(line) == 2  # the system's and the motor's
    ssd = ssd.replace(line, line.replace('"V"', '"mV"'), 1).replace(
        "</ssd:Units>", '<ssc:Unit name="mV"><ssc:BaseUnit kg="1" m="2" s="-3" A="-1" '
                        'factor="0.001"/></ssc:Unit></ssd:Units>')
    (tmp_path / "SystemStructure.ssd").write_text(ssd)
    f = scenario(tmp_path, lambda t: t.replace(
        f'system = "{SCENARIOS / "systems" / "motor_arm"}"', f'system = "{tmp_path}"'))
    said = ("system connector u1 is declared in 'mV' and controller 'task_space' commands "
            "it in 'V': its values would pass unconverted (1 mV = 0.001 V)")
    assert main(["check", str(f)]) >= 1
    assert said in capsys.readouterr().out
    assert run(tmp_path, f) == 2
    assert said in capsys.readouterr().err


def test_info_marks_a_component_that_is_not_an_fmu(tmp_path, capsys):
    import zipfile as zf

    bad = tmp_path / "bad.fmu"
    with zf.ZipFile(bad, "w") as z:
        z.writestr("a.txt", "hi")
    ssd = (SCENARIOS / "systems" / "motor_arm" / "SystemStructure.ssd").read_text()
    ssd = ssd.replace("../../../fmus/build/Motor.fmu", str(bad))
    (tmp_path / "SystemStructure.ssd").write_text(ssd)
    assert main(["info", str(tmp_path)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.strip().startswith("motor"))
    assert "(NOT USABLE: no modelDescription.xml in the FMU)" in line


def test_check_refuses_a_stop_time_that_is_no_whole_number_of_steps_as_run_does(
        fmus, tmp_path, capsys):
    f = scenario(tmp_path, lambda t: t.replace("stop_time = 2.0", "stop_time = 0.05005"))
    assert main(["check", str(f)]) == 1
    assert "stop time 0.05005 s is not a whole number of 0.0001 s steps" in \
        capsys.readouterr().out
    assert main(["run", str(f), "--no-plots", "--output-dir", str(tmp_path / "o")]) == 2
