"""Bad input and faults: a clear one-line error, nothing recorded is lost."""

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS, STEPPERS, write_ssd
from robocosim.controllers import registry
from robocosim.controllers.laws import TaskSpaceVoltageLaw
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common.errors import FmuError, ScenarioError, SystemError_
from robocosim.orchestrator.core.fmu_check import check_fmu
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import Scenario, load_scenario
from robocosim.orchestrator.system.ssd import check_connections, read_system


def _rewrite_fmu(src: Path, dst: Path, edit_xml=None, drop=(), add=()):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if any(item.filename.startswith(d) for d in drop):
                continue
            data = zin.read(item)
            if item.filename == "modelDescription.xml" and edit_xml:
                data = edit_xml(data.decode()).encode()
            zout.writestr(item, data)
        for name, data in add:
            zout.writestr(name, data)
    return dst


# -- FMU files ------------------------------------------------------------------------

def test_missing_fmu_is_named(tmp_path):
    with pytest.raises(FmuError, match="nope.fmu: FMU file not found"):
        check_fmu(tmp_path / "nope.fmu")


def test_corrupt_fmu_is_refused(tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"this is not a zip")
    with pytest.raises(FmuError, match="bad.fmu: not a valid FMU"):
        check_fmu(bad)


def test_zip_entry_escaping_the_extraction_folder_is_refused(motor_fmu, tmp_path):
    evil = _rewrite_fmu(motor_fmu, tmp_path / "evil.fmu", add=[("../../evil.sh", b"rm -rf")])
    with pytest.raises(FmuError, match="'../../evil.sh' would escape"):
        check_fmu(evil)


def test_model_exchange_only_fmu_is_refused(motor_fmu, tmp_path):
    def to_me(xml):
        return xml.replace("<CoSimulation", "<ModelExchange")

    me = _rewrite_fmu(motor_fmu, tmp_path / "me.fmu", edit_xml=to_me)
    with pytest.raises(FmuError, match="Model Exchange interface but no Co-Simulation"):
        check_fmu(me)


def test_fmu_without_a_binary_for_this_platform_is_refused(motor_fmu, tmp_path):
    nobin = _rewrite_fmu(motor_fmu, tmp_path / "nobin.fmu", drop=("binaries/linux64",))
    with pytest.raises(FmuError, match=r"no binary for this platform \(linux64\); the FMU has: "
                                       r"win64"):
        check_fmu(nobin)


def test_fmi_version_other_than_2_is_refused(motor_fmu, tmp_path):
    v1 = _rewrite_fmu(motor_fmu, tmp_path / "v1.fmu",
                      edit_xml=lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))
    with pytest.raises(FmuError, match="FMI 1.0 is not supported"):
        check_fmu(v1)


# -- system structure -----------------------------------------------------------------

def _variables(motor_fmu, arm_fmu):
    from fmpy import read_model_description

    return {n: {v.name: v for v in read_model_description(str(p)).modelVariables}
            for n, p in (("motor", motor_fmu), ("arm", arm_fmu))}


@pytest.mark.parametrize("connections, message", [
    ([("motor.tau1", "gripper.tau1")], r"s.ssd, line 8: connection names unknown component "
                                        "'gripper'"),
    ([("motor.tau9", "arm.tau1")], "instance 'motor' has no variable 'tau9' \\(close: .*tau1"),
    ([("motor.tau1", "arm.tau1"), ("motor.tau2", "arm.tau1")], "input arm.tau1 is connected twice"),
    ([("motor.tau1", "arm.q1")], "output to output"),
    ([("arm.tau1", "motor.u1")], "starts at arm.tau1, which is input"),
    ([("arm.substeps", "motor.u1")], "starts at arm.substeps, which is parameter"),
])
def test_inconsistent_connections_are_refused(tmp_path, motor_fmu, arm_fmu, connections,
                                              message):
    ssd = write_ssd(tmp_path / "s.ssd", {"motor": motor_fmu, "arm": arm_fmu}, connections)
    with pytest.raises(SystemError_, match=message):
        check_connections(read_system(ssd), _variables(motor_fmu, arm_fmu))


def test_type_mismatch_is_refused(tmp_path, motor_fmu, arm_fmu):
    from robocosim.orchestrator.system.ssd import Connection, Endpoint

    system = read_system(write_ssd(tmp_path / "s.ssd", {"motor": motor_fmu, "arm": arm_fmu},
                                   [("motor.tau1", "arm.tau1")]))
    system.connections.append(Connection(Endpoint("motor", "i1"), Endpoint("arm", "substeps")))
    variables = _variables(motor_fmu, arm_fmu)
    variables["arm"]["substeps"].causality = "input"  # make only the type wrong
    with pytest.raises(SystemError_, match="joins Real to Integer"):
        check_connections(system, variables)


def test_invalid_ssd_is_refused_with_the_schema_message(tmp_path):
    bad = tmp_path / "bad.ssd"
    bad.write_text("<ssd:SystemStructureDescription xmlns:ssd='http://ssp-standard.org/SSP1/"
                   "SystemStructureDescription' version='1.0' name='x'/>")
    with pytest.raises(SystemError_, match="bad.ssd: not a valid SSP system structure"):
        read_system(bad)


# -- scenario -----------------------------------------------------------------------------

def _scenario_file(tmp_path, text):
    f = tmp_path / "s.toml"
    f.write_text(text)
    return f


def test_unknown_scenario_key_names_file_and_line(tmp_path):
    f = _scenario_file(tmp_path, 'system = "x"\n[simulation]\nstop_time = 1.0\nstep_sise = 1e-3\n')
    with pytest.raises(ScenarioError, match=r"s.toml, line 4: unknown key 'simulation.step_sise'"
                                            r" \(close: step_size"):
        load_scenario(f)


def test_wrong_type_names_file_line_and_value(tmp_path):
    f = _scenario_file(tmp_path, 'system = "x"\n[simulation]\nstop_time = "soon"\n')
    with pytest.raises(ScenarioError, match=r"line 3: 'simulation.stop_time' must be int or "
                                            r"float, got str 'soon'"):
        load_scenario(f)


def test_malformed_toml_says_where(tmp_path):
    f = _scenario_file(tmp_path, 'system = "x"\n[simulation\n')
    with pytest.raises(ScenarioError, match=r"s.toml: malformed TOML: .*line 2"):
        load_scenario(f)


@pytest.mark.parametrize("changes, message", [
    ({"step_size": 0.0}, "step_size = 0.0 must be > 0"),
    ({"step_size": -1e-3}, "step_size = -0.001 must be > 0"),
    ({"stop_time": -1.0}, "stop_time = -1.0 must be after start_time = 0.0"),
    ({"controller": "task_space", "controller_period": 2.5e-4},
     "controller period 0.00025 s is not a whole multiple of the communication step 0.0001 s"),
    ({"algorithm": "jacoby"}, "algorithm 'jacoby' is not one of jacobi, gauss-seidel"),
])
def test_impossible_settings_are_refused(changes, message):
    sc = Scenario(path=None, system=SCENARIOS / "systems" / "motor_arm")
    for k, v in changes.items():
        setattr(sc, k, v)
    with pytest.raises(ScenarioError, match=message):
        sc.check()


def test_unknown_start_variable_lists_close_names(fmus):
    sc = load_scenario(SCENARIOS / "sim2_task_space.toml").copy(stop_time=0.01)
    sc.start_values["arm.disturbance_scal"] = 0.5
    with pytest.raises(ScenarioError, match="start value 'arm.disturbance_scal': arm has no "
                                            "variable 'disturbance_scal'.*close: "
                                            "disturbance_scale"):
        run_scenario(sc)


# -- faults during a run ----------------------------------------------------------------

def _faulty_system(tmp_path, faulty_fmu):
    return write_ssd(tmp_path / "faulty.ssd", {"f": faulty_fmu}, [("u", "f.u"), ("f.y", "y")],
                     connectors=[("u", "input"), ("y", "output")])


@pytest.mark.parametrize("stepper", STEPPERS)
@pytest.mark.parametrize("mode, message", [
    (1, r"f: fmi2DoStep returned discard \(refusing the step on purpose\) at t = 0.05"),
    (2, r"f: non-finite output y at t = 0.051"),
    (3, r"f: fmi2DoStep returned fatal .*crash on purpose.* at t = 0.05"),
])
def test_fmu_failure_stops_the_run_and_keeps_the_results(tmp_path, faulty_fmu, mode, message,
                                                         stepper):
    sc = Scenario(path=None, system=_faulty_system(tmp_path, faulty_fmu), stop_time=0.1,
                  step_size=1e-3, start_values={"u": 2.0, "f.fail_time": 0.0505,
                                                "f.fail_mode": mode})
    r = run_scenario(sc, stepper=stepper)
    assert not r.completed
    import re

    assert re.search(message, r.stop_reason), r.stop_reason
    # every point before the failure is recorded, and is right: y = 2 t
    t = r.results["time"]
    assert t[-1] == pytest.approx(0.05)
    finite = np.isfinite(r.results["y"])
    assert np.allclose(r.results["y"][finite], 2.0 * t[finite])
    assert len(t) == 51


class _RaisingController(TaskSpaceVoltageLaw):
    name = "raises_at_10ms"

    def step(self, t, y):
        if t >= 0.01:
            raise ZeroDivisionError("singular Jacobian (test)")
        return super().step(t, y)


class _InterruptedController(TaskSpaceVoltageLaw):
    name = "ctrl_c_at_10ms"

    def step(self, t, y):
        if t >= 0.01:
            raise KeyboardInterrupt
        return super().step(t, y)


@pytest.mark.parametrize("cls, message, exit_code", [
    (_RaisingController, "controller 'raises_at_10ms' raised ZeroDivisionError: singular "
                         "Jacobian \\(test\\) at t = 0.01 s", 1),
    (_InterruptedController, "interrupted \\(Ctrl-C\\) at t = 0.01 s", 130),
])
def test_controller_fault_or_ctrl_c_keeps_everything_recorded(fmus, tmp_path, monkeypatch, cls,
                                                              message, exit_code):
    monkeypatch.setitem(registry.CONTROLLERS, cls.name, cls)
    scenario = tmp_path / "s.toml"
    scenario.write_text((SCENARIOS / "sim2_task_space.toml").read_text()
                        .replace('name = "task_space"', f'name = "{cls.name}"')
                        .replace('system = "systems/motor_arm"',
                                 f'system = "{SCENARIOS / "systems" / "motor_arm"}"'))
    out = tmp_path / "out"
    code = main(["run", str(scenario), "--stop-time", "0.05", "--output-dir", str(out),
                 "--no-plots"])
    assert code == exit_code
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False
    import re

    assert re.search(message, metrics["stop_reason"])
    assert metrics["stop_time_reached_s"] == pytest.approx(0.01)
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0].startswith('"time",')
    assert len(rows) == 1 + 100  # t = 0 .. 9.9 ms, all kept


# -- the CLI: one line, non-zero exit, no traceback --------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["run", "nowhere.toml"], "nowhere.toml: scenario file not found"),
    (["run", str(SCENARIOS / "sim2_task_space.toml"), "--step-size", "-1"],
     "--step-size -1: must be a finite number > 0"),
    (["run", str(SCENARIOS / "sim2_task_space.toml"), "--stop-time", "0.01",
      "--set", "controller.betta=3"], "controller 'task_space' has no parameter\\(s\\) betta"),
    (["info", "missing.fmu"], "missing.fmu: FMU file not found"),
])
def test_cli_user_mistakes_are_one_line_errors(fmus, capsys, argv, message, tmp_path):
    code = main(argv + (["--output-dir", str(tmp_path)] if argv[0] == "run" else []))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("robocosim: error: ")
    import re

    assert re.search(message, err[0]), err[0]
    assert "Traceback" not in err[0]


def test_validate_exit_code_counts_problems(fmus, tmp_path, capsys, motor_fmu):
    assert main(["validate", str(motor_fmu)]) == 0
    shutil.copy(motor_fmu, tmp_path / "m.fmu")
    broken = _rewrite_fmu(motor_fmu, tmp_path / "broken.fmu",
                          edit_xml=lambda x: x.replace('unit="V"', 'unit="Volt"'))
    assert main(["validate", str(broken)]) >= 1
