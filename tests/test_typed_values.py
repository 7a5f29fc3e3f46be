"""Every value a user types is parsed against the declared type of what it sets."""

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common.errors import RobocosimError
from robocosim.orchestrator.system.fitting import typed_value
from robocosim.orchestrator.system.scenario import CommandLineValue, load_scenario

SIM2 = SCENARIOS / "sim2_task_space.toml"


@pytest.mark.parametrize("vtype, text, expected", [
    ("Boolean", "false", False), ("Boolean", "False", False), ("Boolean", "TRUE", True),
    ("Boolean", "0", False), ("Boolean", "1", True),
    ("Integer", "4", 4), ("Integer", "-2", -2),
    ("Real", "2.5", 2.5), ("Real", "1e-3", 1e-3), ("Real", "3", 3.0),
    ("String", "hello", "hello"),
])
def test_command_line_text_is_parsed_by_the_declared_type(vtype, text, expected):
    value = typed_value(vtype, CommandLineValue(text), "x")
    assert value == expected and type(value) is type(expected)


@pytest.mark.parametrize("vtype, text, message", [
    ("Boolean", "no", "x is Boolean: 'no' is not true or false"),
    ("Boolean", "maybe", "x is Boolean: 'maybe' is not true or false"),
    ("Integer", "true", "x is Integer: 'true' is not a whole number"),
    ("Integer", "1.5", "x is Integer: '1.5' is not a whole number"),
    ("Real", "abc", "x is Real: 'abc' is not a number"),
    ("Integer", "99999999999999999999", "x is Integer: 99999999999999999999 is outside "
                                        "-2147483648 .. 2147483647"),
    ("Integer", "2147483648", "x is Integer: 2147483648 is outside"),
    ("Real", "1_0", "x is Real: '1_0' is not a number"),  # float() would take it as 10
    ("Real", "\u0661", "x is Real: '\u0661' is not a number"),  # an Arabic-Indic one
    ("Integer", "\u0661", "x is Integer: '\u0661' is not a whole number"),
    ("Real", "nan", "x is Real: nan is not finite"),
    ("Real", "inf", "x is Real: inf is not finite"),
])
def test_command_line_text_that_does_not_fit_the_type_is_refused(vtype, text, message):
    with pytest.raises(RobocosimError, match=message):
        typed_value(vtype, CommandLineValue(text), "x")


@pytest.mark.parametrize("vtype, value, message", [
    ("Real", True, "x is Real: got True"),
    ("Integer", True, "x is Integer: got True, expected a whole number"),
    ("Integer", 1.5, "x is Integer: got 1.5"),
    ("Boolean", 1, "x is Boolean: got 1, expected true or false"),
    ("Boolean", "false", "x is Boolean: got 'false', expected true or false"),
])
def test_scenario_values_must_already_have_the_type(vtype, value, message):
    with pytest.raises(RobocosimError, match=message):
        typed_value(vtype, value, "x")


def _run(tmp_path, *sets):
    args = ["run", str(SIM2), "--stop-time", "0.01", "--no-plots",
            "--output-dir", str(tmp_path / "o")]
    for s in sets:
        args += ["--set", s]
    return main(args)


def test_set_false_switches_a_boolean_off(fmus, tmp_path):
    import json

    assert _run(tmp_path, "arm.disturbance_enabled=False") == 0
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["start_values"]["arm.disturbance_enabled"] is False


@pytest.mark.parametrize("setting, message", [
    ("arm.disturbance_enabled=no", "start value 'arm.disturbance_enabled' \\(arm."
                                   "disturbance_enabled\\) is Boolean: 'no' is not true or "
                                   "false"),
    ("arm.substeps=true", "is Integer: 'true' is not a whole number"),
    ("arm.substeps=2.5", "is Integer: '2.5' is not a whole number"),
    ("arm.m2=heavy", "is Real: 'heavy' is not a number"),
    ("q1_start=nan", "start value 'q1_start' is Real: nan is not finite"),
    ("arm.q1=0.3", "start value 'arm.q1': arm.q1 is output and cannot be set"),
])
def test_set_values_that_do_not_fit_are_one_line_errors(fmus, tmp_path, capsys, setting,
                                                        message):
    import re

    assert _run(tmp_path, setting) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err
    assert not (tmp_path / "o" / "results.csv").exists()  # refused before the run


def test_a_true_for_a_real_in_the_scenario_is_refused(fmus, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SIM2.read_text().replace('system = "systems/motor_arm"',
                                          f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
                 + '\n[start_values]\n"arm.m2" = true\n')
    from robocosim.orchestrator.run.execution import run_scenario

    with pytest.raises(RobocosimError, match=r"start value 'arm.m2' \(arm.m2\) is Real: got "
                                             "True"):
        run_scenario(load_scenario(f))
