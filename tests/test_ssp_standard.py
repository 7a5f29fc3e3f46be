"""SSP as the standard writes it: transformations, connector units, parameter bindings,
the default experiment; and what cannot be honoured is refused by element and line."""

import json
import math
import re
import shutil

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common.errors import RobocosimError, SystemError_
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import Scenario, load_scenario
from robocosim.orchestrator.system.ssd import read_system

SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SHIPPED = SCENARIOS / "systems" / "motor_arm" / "SystemStructure.ssd"
START = {"u1": 2.0, "u2": -1.0, "q1_start": 0.2, "q2_start": 1.0}
TAU1 = ('<ssd:Connection startElement="motor" startConnector="tau1" endElement="arm" '
        'endConnector="tau1"/>')


def system_copy(tmp_path, edit=lambda t: t, name="sys"):
    """The shipped motor-arm SSD in a folder of its own, with the FMUs beside it, edited."""
    folder = tmp_path / name
    folder.mkdir()
    for fmu in ("Motor.fmu", "TwoLinkArm.fmu"):
        shutil.copy(ROOT / "fmus" / "build" / fmu, folder / fmu)
    text = SHIPPED.read_text().replace("../../../fmus/build/", "")
    (folder / "SystemStructure.ssd").write_text(edit(text))
    return folder


def open_loop(system, stop=0.05, **start):
    return run_scenario(Scenario(path=None, system=system, stop_time=stop, step_size=1e-4,
                                 start_values={**START, **start})).results


def test_linear_transformation_is_honoured(fmus, tmp_path):
    plain = open_loop(system_copy(tmp_path, name="plain"))
    geared = system_copy(tmp_path, lambda t: t.replace(TAU1, TAU1[:-2] + '><ssc:Linear'
                                                       'Transformation factor="0.5" offset='
                                                       '"0.25"/></ssd:Connection>'))
    assert read_system(geared).connections[0].factor == 0.5
    r = open_loop(geared)
    # the arm sees half the motor torque plus 0.25 N m: the trajectories differ
    assert np.max(np.abs(r["q1"] - plain["q1"])) > 1e-4


def test_the_other_spelling_ssd_linear_transformation_is_read_with_a_note(fmus, tmp_path):
    standard = system_copy(tmp_path, lambda t: t.replace(TAU1, TAU1[:-2] + '><ssc:Linear'
                           'Transformation factor="0.5"/></ssd:Connection>'), name="ssc")
    wild = system_copy(tmp_path, lambda t: t.replace(TAU1, TAU1[:-2] + '><ssd:Linear'
                       'Transformation factor="0.5"/></ssd:Connection>'), name="ssd")
    s = read_system(wild)
    assert s.connections[0].factor == 0.5
    assert any("ssd:LinearTransformation read as the standard" in n for n in s.notes)
    np.testing.assert_array_equal(open_loop(standard)["q1"], open_loop(wild)["q1"])


@pytest.mark.parametrize("element", ["BooleanMappingTransformation",
                                     "IntegerMappingTransformation"])
def test_a_map_transformation_is_refused_by_element_and_line(tmp_path, element):
    entry = ('<ssc:MapEntry source="true" target="false"/>' if element.startswith("Boolean")
             else '<ssc:MapEntry source="1" target="2"/>')
    folder = system_copy(tmp_path, lambda t: t.replace(
        TAU1, TAU1[:-2] + f"><ssc:{element}>{entry}</ssc:{element}></ssd:Connection>"))
    line = next(i for i, x in enumerate((folder / "SystemStructure.ssd").read_text()
                                        .splitlines(), 1) if element in x)
    with pytest.raises(SystemError_, match=rf"SystemStructure.ssd, line {line}: ssc:{element} "
                                           r"on connection motor.tau1 -> arm.tau1 is not "
                                           "supported"):
        read_system(folder)


def test_a_duplicate_connector_is_refused_with_both_lines(tmp_path):
    arm_q1 = '<ssd:Connector name="q1" kind="output"><ssc:Real unit="rad"/></ssd:Connector>'
    folder = system_copy(tmp_path, lambda t: t.replace(
        "            " + arm_q1, "            " + arm_q1 + "\n            "
        + arm_q1.replace('unit="rad"', 'unit="deg"'), 1))
    text = (folder / "SystemStructure.ssd").read_text().splitlines()
    first = next(i for i, x in enumerate(text, 1) if 'name="q1" kind="output"' in x
                 and i > 20)
    with pytest.raises(SystemError_, match=rf"line {first + 1}: connector 'arm.q1' is declared "
                                           rf"twice \(first on line {first}, as output Real rad; "
                                           r"here as output Real deg\)"):
        read_system(folder)


def test_shipped_ssds_have_no_duplicate_connectors():
    for ssd in (SCENARIOS / "systems").glob("*/SystemStructure.ssd"):
        s = read_system(ssd)  # refuses duplicates
        assert s.declarations and s.default_experiment["step"] == 1e-4


def test_connector_units_that_differ_are_converted_on_the_connection(fmus, tmp_path):
    """motor.tau1 declared in mN.m: the port converts N.m -> mN.m, the connection mN.m ->
    N.m; the arm gets the same torque, so the trajectories agree to rounding."""
    plain = open_loop(system_copy(tmp_path, name="plain"))
    milli = system_copy(tmp_path, lambda t: t.replace(
        '<ssd:Connector name="tau1" kind="output"><ssc:Real unit="N.m"/>',
        '<ssd:Connector name="tau1" kind="output"><ssc:Real unit="mN.m"/>'))
    r = open_loop(milli)
    np.testing.assert_allclose(r["q1"], plain["q1"], rtol=1e-12, atol=1e-14)


def test_connector_units_of_different_dimensions_are_refused(fmus, tmp_path):
    at_port = system_copy(tmp_path, lambda t: t.replace(
        '<ssd:Connector name="tau1" kind="input"><ssc:Real unit="N.m"/>',
        '<ssd:Connector name="tau1" kind="input"><ssc:Real unit="A"/>'), name="port")
    with pytest.raises(RobocosimError, match=r"SystemStructure.ssd, line \d+: connector "
                                             r"arm.tau1 \(tau1\): unit 'N.m' \(kg=1 m=2 s=-2\) "
                                             r"cannot be converted to 'A' \(A=1\)"):
        open_loop(at_port)
    on_link = system_copy(tmp_path, lambda t: t.replace(
        '<ssd:Connector name="i1" kind="output"><ssc:Real unit="A"/>',
        '<ssd:Connector name="i1" kind="output"><ssc:Real unit="V"/>', 1), name="link")
    with pytest.raises(RobocosimError, match=r"line \d+: connection motor.i1 -> i1: unit 'A' "
                                             r"\(A=1\) cannot be converted to 'V' "
                                             r"\(kg=1 m=2 s=-3 A=-1\): different dimensions"):
        open_loop(on_link)


def test_a_transformation_between_connectors_of_different_units_is_refused(fmus, tmp_path):
    folder = system_copy(tmp_path, lambda t: t.replace(
        '<ssd:Connector name="tau1" kind="output"><ssc:Real unit="N.m"/>',
        '<ssd:Connector name="tau1" kind="output"><ssc:Real unit="mN.m"/>').replace(
        TAU1, TAU1[:-2] + '><ssc:LinearTransformation factor="2"/></ssd:Connection>'))
    with pytest.raises(RobocosimError, match=r"LinearTransformation between connectors of "
                                             r"different units \('mN.m', 'N.m'\)"):
        open_loop(folder)


def test_parameter_bindings_inline_and_from_ssv_with_mapping_and_units(fmus, tmp_path):
    """Inline values on the arm (disturbance off), a .ssv with a joint angle in degrees
    mapped by an .ssm onto q2_start: both are start values; the scenario's own win."""
    def edit(t):
        binding = f"""
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name="inline">
                <ssv:Parameters>
                  <ssv:Parameter name="disturbance_scale"><ssv:Real value="0"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
          <ssd:ParameterBinding source="arm.ssv">
            <ssd:ParameterMapping source="arm.ssm"/>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>"""
        return t.replace("""
      </ssd:Component>
    </ssd:Elements>""", binding)
    folder = system_copy(tmp_path, edit)
    (folder / "arm.ssv").write_text("""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="arm">
  <ssv:Parameters>
    <ssv:Parameter name="elbow_start"><ssv:Real value="45" unit="deg"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
""")
    (folder / "arm.ssm").write_text("""<?xml version="1.0" encoding="UTF-8"?>
<ssm:ParameterMapping xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0">
  <ssm:MappingEntry source="elbow_start" target="q2_start"/>
</ssm:ParameterMapping>
""")
    s = read_system(folder)
    assert {p.target for p in s.parameter_values} == {"arm.disturbance_scale", "arm.q2_start"}
    start = {"u1": 2.0, "u2": -1.0}
    bound = run_scenario(Scenario(path=None, system=folder, stop_time=0.05, step_size=1e-4,
                                  start_values=dict(start)))
    assert bound.results["q2"][0] == pytest.approx(math.pi / 4, rel=1e-15)
    assert bound.start_values["arm.disturbance_scale"] == 0.0
    by_hand = run_scenario(Scenario(path=None, system=system_copy(tmp_path, name="plain"),
                                    stop_time=0.05, step_size=1e-4, start_values={
                                        **start, "arm.disturbance_scale": 0.0,
                                        "arm.q2_start": math.pi / 4}))
    np.testing.assert_array_equal(bound.results["q1"], by_hand.results["q1"])
    # the scenario's start value comes after the binding
    over = run_scenario(Scenario(path=None, system=folder, stop_time=0.01, step_size=1e-4,
                                 start_values={**start, "arm.q2_start": 0.5}))
    assert over.results["q2"][0] == 0.5


def test_a_binding_to_an_unknown_parameter_is_refused(fmus, tmp_path):
    folder = system_copy(tmp_path, lambda t: t.replace("""
      </ssd:Component>
    </ssd:Elements>""", f"""
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name="p">
            <ssv:Parameters><ssv:Parameter name="mass2"><ssv:Real value="1"/></ssv:Parameter>
            </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>"""))
    with pytest.raises(RobocosimError, match=r"SystemStructure.ssd, line \d+: parameter "
                                             r"'arm.mass2': arm has no variable 'mass2'"):
        open_loop(folder)
    assert main(["validate", str(folder)]) == 1


def test_default_experiment_fills_what_the_scenario_leaves_out(fmus, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(f'system = "{SCENARIOS / "systems" / "motor_arm"}"\n[simulation]\n'
                 'algorithm = "jacobi"\n')
    sc = load_scenario(f)
    assert (sc.start_time, sc.stop_time, sc.step_size) == (0.0, 2.0, 1e-4)
    no_step = system_copy(tmp_path, lambda t: t.replace('baseStepSize="1e-4"', 'baseStepSize="'
                                                        '2e-4"').replace('stopTime="2"', ''))
    f.write_text(f'system = "{no_step}"\n[simulation]\nstep_size = 1e-4\n')
    sc = load_scenario(f)  # the command line may still give it
    assert sc.stop_time is None
    with pytest.raises(RobocosimError, match=r"no stop_time: set \[simulation\] stop_time \(or "
                                             r"the SSD's DefaultExperiment stopTime\), or give "
                                             "--stop-time"):
        sc.check()
    assert main(["run", str(f), "--stop-time", "0.01", "--no-plots",
                 "--output-dir", str(tmp_path / "o")]) == 0


@pytest.mark.parametrize("kind", ["folder", "ssp"])
def test_run_takes_a_system_directly(fmus, tmp_path, kind, capsys):
    folder = system_copy(tmp_path)
    target = folder
    if kind == "ssp":
        import zipfile

        target = tmp_path / "motor_arm.ssp"
        with zipfile.ZipFile(target, "w") as z:
            for p in folder.iterdir():
                z.write(p, p.name)
    out = tmp_path / "out"
    assert main(["run", str(target), "--stop-time", "0.01", "--set", "u1=1.5", "--no-plots",
                 "--output-dir", str(out)]) == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["step_size_s"] == 1e-4  # the SSD's OSP baseStepSize
    header = (out / "results.csv").read_text().splitlines()[0]
    assert '"u1"' in header and '"q1"' in header


def test_run_of_a_system_without_a_step_says_which_option_to_give(fmus, tmp_path, capsys):
    folder = system_copy(tmp_path, lambda t: re.sub(r"<ssd:DefaultExperiment.*"
                                                    r"</ssd:DefaultExperiment>", "", t,
                                                    flags=re.S))
    assert main(["run", str(folder), "--stop-time", "0.01", "--no-plots",
                 "--output-dir", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "no step_size: set [simulation] step_size (or the SSD's DefaultExperiment OSP " \
           "baseStepSize), or give --step-size" in err


def test_a_transformed_ssd_gives_the_same_trajectories_in_libcosim(fmus, tmp_path):
    """The same SSD, with a gear on both sides of the power bond (torque x 0.5 + 0.25 N m
    into the arm, speed x 2 back into the motor), in libcosim and in robocosim (Jacobi)."""
    pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy is not installed")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    qd1 = ('<ssd:Connection startElement="arm" startConnector="qd1" endElement="motor" '
           'endConnector="qd1"/>')
    folder = system_copy(tmp_path, lambda t: t.replace(
        TAU1, TAU1[:-2] + '><ssc:LinearTransformation factor="0.5" offset="0.25"/>'
        '</ssd:Connection>').replace(qd1, qd1[:-2] + '><ssc:LinearTransformation factor="2"/>'
                                     '</ssd:Connection>'))
    h, n = 1e-4, 500
    ours = run_scenario(Scenario(path=None, system=folder, stop_time=n * h, step_size=h,
                                 start_values=dict(START))).results
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(folder), step_size=int(round(h * 1e9)))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for name, i in index.items()}
    for key, (inst, var) in {"u1": ("motor", "u1"), "u2": ("motor", "u2"),
                             "q1_start": ("arm", "q1_start"),
                             "q2_start": ("arm", "q2_start")}.items():
        ex.real_initial_value(index[inst], refs[inst][var], START[key])
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    signals = {"q1": ("arm", "q1"), "qd2": ("arm", "qd2"), "i1": ("motor", "i1")}
    rows = []
    for _ in range(n):
        ex.step(1)
        rows.append([obs.last_real_values(index[i], [refs[i][v]])[0] for i, v in
                     signals.values()])
    ex.stop()
    theirs = np.array(rows)
    plain = open_loop(system_copy(tmp_path, name="plain"), stop=n * h)
    for j, name in enumerate(signals):
        a = ours[name][1:]
        assert np.max(np.abs(a - theirs[:, j])) <= 1e-9 * max(1.0, np.max(np.abs(a))), name
    assert np.max(np.abs(ours["q1"] - plain["q1"])) > 1e-4  # the transformation mattered


def test_annotated_connections_take_only_what_a_connection_may_have(fmus, tmp_path):
    old = '<rc:Connection startElement="motor" startConnector="i1" endConnector="i1"/>'
    assert old in SHIPPED.read_text()
    bad = system_copy(tmp_path, lambda t: t.replace(old, old[:-2] + ' factor="1000"/>'),
                      name="bad")
    with pytest.raises(SystemError_, match=r"line \d+: rc:Connection attribute\(s\) factor not "
                                           "understood"):
        read_system(bad)
    milli = system_copy(tmp_path, lambda t: t.replace(old, old[:-2] + '><ssc:Linear'
                        'Transformation factor="1000"/></rc:Connection>'), name="milli")
    r = open_loop(milli, stop=0.01)
    plain = open_loop(system_copy(tmp_path, name="plain"), stop=0.01)
    np.testing.assert_allclose(r["i1"], 1000 * plain["i1"], rtol=1e-14)


def test_a_connector_that_contradicts_its_fmu_is_refused(fmus, tmp_path):
    folder = system_copy(tmp_path, lambda t: t.replace(
        '<ssd:Connector name="i1" kind="output"><ssc:Real unit="A"/></ssd:Connector>\n'
        '            <ssd:Connector name="i2"',
        '<ssd:Connector name="i1" kind="input"><ssc:Real unit="A"/></ssd:Connector>\n'
        '            <ssd:Connector name="i2"', 1))
    assert 'name="i1" kind="input"' in (folder / "SystemStructure.ssd").read_text()
    with pytest.raises(RobocosimError, match=r"SystemStructure.ssd, line \d+: connector "
                                             r"motor.i1: the SSD declares motor.i1 as "
                                             r"input Real, but Motor.fmu has i1 as output Real"):
        open_loop(folder)


def test_a_system_connector_of_an_unsupported_kind_is_refused(tmp_path):
    folder = system_copy(tmp_path, lambda t: t.replace(
        '<ssd:Connector name="x" kind="output">', '<ssd:Connector name="x" kind="inout">', 1))
    with pytest.raises(SystemError_, match=r"line \d+: connector 'x' of kind 'inout' is not "
                                           "supported here"):
        read_system(folder)


BINDING = """
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="../shared.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>"""
END_OF_ARM = """
      </ssd:Component>
    </ssd:Elements>"""


def _ssv(path, m2, name="m2"):
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name="shared"><ssv:Parameters>
<ssv:Parameter name="{name}"><ssv:Real value="{m2}"/></ssv:Parameter>
</ssv:Parameters></ssv:ParameterSet>
""")


def test_a_sweep_key_follows_a_parameter_file_outside_the_system_folder(fmus, tmp_path):
    from robocosim.orchestrator.studies.sweep import input_digest

    folder = system_copy(tmp_path, lambda t: t.replace(END_OF_ARM, BINDING))
    _ssv(tmp_path / "shared.ssv", 1.0)
    f = tmp_path / "s.toml"
    f.write_text(f'system = "{folder}"\n[simulation]\nstop_time = 0.01\n')
    before = input_digest(f)
    assert input_digest(f) == before  # stable while nothing changes
    _ssv(tmp_path / "shared.ssv", 3.0)
    assert input_digest(f) != before


def test_a_prefix_is_prepended_to_the_names_of_a_system_level_binding(fmus, tmp_path):
    """SSP 1.0: "the specified prefix is prepended to all names in the parameter source"."""
    from robocosim.orchestrator.system.fitting import fit_system

    folder = system_copy(tmp_path, lambda t: t.replace("""
    </ssd:Connectors>
    <ssd:Elements>""", """
    </ssd:Connectors>
    <ssd:ParameterBindings>
      <ssd:ParameterBinding source="../shared.ssv" prefix="arm."/>
    </ssd:ParameterBindings>
    <ssd:Elements>""", 1))
    assert 'prefix="arm."' in (folder / "SystemStructure.ssd").read_text()
    _ssv(tmp_path / "shared.ssv", 0.8)
    fit = fit_system(read_system(folder), {}, {})
    assert fit.problems == [] and fit.binding_values == {"arm.m2": 0.8}
    _ssv(tmp_path / "shared.ssv", 0.8, name="nosuch")
    assert "arm has no variable 'nosuch'" in fit_system(read_system(folder), {}, {}).problems[0]


def test_a_parameter_given_twice_in_one_set_is_refused(tmp_path):
    folder = system_copy(tmp_path, lambda t: t.replace(END_OF_ARM, BINDING))
    (tmp_path / "shared.ssv").write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name="s"><ssv:Parameters>
<ssv:Parameter name="m2"><ssv:Real value="1"/></ssv:Parameter>
<ssv:Parameter name="m2"><ssv:Real value="2"/></ssv:Parameter>
</ssv:Parameters></ssv:ParameterSet>
""")
    with pytest.raises(SystemError_, match=r"shared.ssv, line 4: parameter 'm2' is given twice"):
        read_system(folder)


def test_a_parameter_set_s_own_units_are_honoured(fmus, tmp_path):
    from robocosim.orchestrator.system.fitting import fit_system

    folder = system_copy(tmp_path, lambda t: t.replace(END_OF_ARM, BINDING))
    (tmp_path / "shared.ssv").write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{SSV}" xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    version="1.0" name="s"><ssv:Parameters>
<ssv:Parameter name="m2"><ssv:Real value="800" unit="grams"/></ssv:Parameter>
</ssv:Parameters>
<ssv:Units><ssc:Unit name="grams"><ssc:BaseUnit kg="1" factor="0.001"/></ssc:Unit></ssv:Units>
</ssv:ParameterSet>
""")
    fit = fit_system(read_system(folder), {}, {})
    assert fit.problems == [] and fit.binding_values["arm.m2"] == pytest.approx(0.8)


def test_a_misspelt_robocosim_annotation_is_refused(tmp_path):
    folder = system_copy(tmp_path, lambda t: t.replace(
        'type="org.robocosim.system-connections"', 'type="org.robocosim.system-connection"'))
    with pytest.raises(SystemError_, match=r"annotation type 'org.robocosim.system-connection' "
                                           r"is not one robocosim knows .*close: "
                                           "org.robocosim.system-connections"):
        read_system(folder)


U1 = '<rc:Connection startConnector="u1" endElement="motor" endConnector="u1"/>'


def test_a_controller_driving_an_unconnected_input_is_refused_by_check_and_run(
        fmus, tmp_path, capsys):
    assert U1 in SHIPPED.read_text()
    folder = system_copy(tmp_path, lambda t: t.replace(U1, ""))
    f = tmp_path / "s.toml"
    f.write_text(f'system = "{folder}"\n[simulation]\nstop_time = 0.01\n'
                 '[controller]\nname = "task_space"\n')
    words = (r"controller 'task_space' needs system input connector\(s\) u1, which .* does not "
             "have connected")
    assert main(["check", str(f)]) == 1
    out = capsys.readouterr().out
    assert re.search(words, out) and "note: system connector u1 (input) is in no connection" \
        in out
    assert main(["run", str(f), "--output-dir", str(tmp_path / "o"), "--no-plots"]) == 2
    assert re.search(words, capsys.readouterr().err)


def test_a_start_value_on_an_unconnected_system_connector_is_one_line(fmus, tmp_path, capsys):
    folder = system_copy(tmp_path, lambda t: t.replace(U1, ""))
    assert main(["run", str(folder), "--stop-time", "0.01", "--set", "u1=2", "--no-plots",
                 "--output-dir", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--set u1: start value 'u1': system connector u1 is connected to " \
        "nothing, so the value would go nowhere" in err[0], err


def test_an_fmu_given_as_the_system_and_a_scenario_given_to_info_are_named(fmus, capsys):
    with pytest.raises(SystemError_, match=r"Motor.fmu: a system is an .ssd or .ssp file or a "
                                           r"folder holding SystemStructure.ssd \(this is an "
                                           r"FMU\)"):
        read_system(ROOT / "fmus" / "build" / "Motor.fmu")
    assert main(["info", str(SCENARIOS / "sim2_task_space.toml")]) == 2
    assert "a scenario; info and validate take an FMU or an SSP system" in \
        capsys.readouterr().err
