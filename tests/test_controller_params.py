"""Controller parameters have declared types: a value that does not fit is refused by name."""

import math

import pytest
from conftest import SCENARIOS
from robocosim.controllers import (
    CONTROLLERS,
    make_controller,
    parameter_spec,
    parse_parameter,
    registry,
)
from robocosim.controllers.laws import TaskSpaceVoltageLaw
from robocosim.controllers.params import Int
from robocosim.orchestrator.cli.main import main


class _WithAnInteger(TaskSpaceVoltageLaw):
    """The task-space law with an integer parameter (no shipped law has one yet)."""

    name = "with_an_integer"
    PARAMETERS = {**TaskSpaceVoltageLaw.PARAMETERS, "samples": Int(1, "test", minimum=1)}


@pytest.fixture
def with_an_integer(monkeypatch):
    monkeypatch.setitem(registry.CONTROLLERS, _WithAnInteger.name, _WithAnInteger)
    return _WithAnInteger.name


@pytest.mark.parametrize("params, message", [
    ({"lambda": True}, r"lambda = true: expected a finite number > 0$"),
    ({"robust": "maybe"}, r"robust = 'maybe': expected true or false"),
    ({"robust": 1}, r"robust = 1: expected true or false$"),
    ({"robust": "false"}, r"robust = 'false': expected true or false \(a quoted string .*"
                          r"without quotes\)"),
    ({"dynamics": "nominl"}, r"dynamics = 'nominl': expected one of 'none', 'nominal'; "
                             r"did you mean 'nominal'\?"),
    ({"robust_form": "boundry"}, r"robust_form = 'boundry': expected one of 'discontinuous', "
                                 r"'boundary', 'eq31'; did you mean 'boundary'\?"),
    ({"elbow": "dwn"}, r"elbow = 'dwn': expected one of 'up', 'down'; did you mean 'down'\?"),
    ({"elbow": 1}, r"elbow = 1: expected one of 'up', 'down'$"),
    ({"lambda": math.nan}, r"lambda = nan: expected a finite number > 0"),
    ({"beta": math.inf}, r"beta = inf: expected a finite number > 0"),
    ({"command_limit": math.nan}, r"command_limit = nan: expected a number > 0 \(inf allowed\)"),
    ({"command_limit": 0.0}, r"command_limit = 0.0: expected a number > 0"),
    ({"lambda": 0}, r"lambda = 0: expected a finite number > 0"),
    ({"path_centre": [0.8]}, r"path_centre = \[0.8\]: expected two finite numbers"),
    ({"path_centre": [0.8, math.inf]}, r"path_centre = \[0.8, inf\]: expected two finite"),
    ({"path_centre": ["a", 1.0]}, r"path_centre = \['a', 1.0\]: expected two finite"),
    ({"eps_n": 0.0}, r"eps_n = 0 with robust_form = 'boundary' divides by zero"),
    ({"lamda": 3.0}, r"has no parameter\(s\) lamda \(close: lambda.*\); it takes: beta, "),
])
def test_a_value_that_does_not_fit_its_declared_type_is_refused_by_name(params, message):
    prefix = "" if message.startswith("has no") else "parameter "
    with pytest.raises(ValueError, match=r"^controller 'task_space' " + prefix + message):
        make_controller("task_space", 1e-4, params)


@pytest.mark.parametrize("value", [1.5, True, "2", 0])
def test_an_integer_parameter_refuses_a_float_a_bool_a_string_and_a_value_below_its_minimum(
        with_an_integer, value):
    with pytest.raises(ValueError, match=r"parameter samples = .*: expected an integer >= 1"):
        make_controller(with_an_integer, 1e-4, {"samples": value})
    assert make_controller(with_an_integer, 1e-4, {"samples": 3}).params["samples"] == 3


def test_pair_of_the_torque_law_on_motors_is_two_positive_numbers():
    for bad in ([10.0, 0.0], [1.0, 2.0, 3.0], 10.0):
        with pytest.raises(ValueError, match=r"k_tau = .*: expected two finite numbers "
                                             r"\[a, b\], each > 0"):
            make_controller("torque_on_motors", 1e-4, {"k_tau": bad})
    assert make_controller("torque_on_motors", 1e-4, {"k_tau": [9, 11]}).k_tau == [9.0, 11.0]


def test_accepted_values_are_kept_exactly_and_ints_become_floats():
    c = make_controller("task_space", 1e-4, {"lambda": 5, "robust": False,
                                             "command_limit": math.inf, "eps_m": 0.25,
                                             "robust_form": "eq31", "nu": 0})
    assert c.params["lambda"] == 5.0 and isinstance(c.params["lambda"], float)
    assert c.params["robust"] is False and c.delta_n == 0.0  # False is false, not truthy
    assert c.limit == math.inf and c.params["eps_m"] == 0.25
    assert c.params["nu"] == 0.0 and isinstance(c.params["nu"], float)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_law_declares_every_parameter_it_takes_and_its_defaults_fit(name):
    spec = parameter_spec(name)
    c = make_controller(name, 1e-4)
    assert set(c.params) == set(spec)
    for param, s in spec.items():
        assert s.check(param, s.default) == c.params[param]
        assert s.expected()
    assert spec["robust"].kind == "bool" and spec["dynamics"].choices == ("none", "nominal")
    assert spec["path_centre"].kind == "pair" and spec["command_limit"].allow_inf


@pytest.mark.parametrize("text, value", [("true", True), ("TRUE", True), ("1", True),
                                         ("false", False), ("False", False), (" 0 ", False)])
def test_parse_parameter_reads_a_boolean_only_from_true_false_1_0(text, value):
    assert parse_parameter("task_space", "robust", text) is value


@pytest.mark.parametrize("text", ["no", "maybe", "yes", "", "2", "truee"])
def test_parse_parameter_refuses_any_other_text_for_a_boolean_by_name(text):
    with pytest.raises(ValueError, match=rf"^controller 'task_space' parameter robust = "
                                         rf"'{text}': expected true or false \(or 1 or 0\)$"):
        parse_parameter("task_space", "robust", text)


@pytest.mark.parametrize("param, text, value", [
    ("lambda", "6", 6.0), ("lambda", "1e-3", 1e-3), ("command_limit", "inf", math.inf),
    ("command_limit", " 24 ", 24.0), ("dynamics", "nominal", "nominal"),
    ("dynamics", '"nominal"', "nominal"), ("path_centre", "0.7,0.9", (0.7, 0.9)),
    ("path_centre", "[0.7, 0.9]", (0.7, 0.9)), ("path_centre", "(0.7, 0.9)", (0.7, 0.9)),
])
def test_parse_parameter_reads_numbers_choices_and_pairs(param, text, value):
    assert parse_parameter("task_space", param, text) == value


@pytest.mark.parametrize("param, text, expected", [
    ("lambda", "true", "a finite number > 0"), ("lambda", "nan", "a finite number > 0"),
    ("lambda", "inf", "a finite number > 0"), ("lambda", "-1", "a finite number > 0"),
    ("lambda", "four", "a finite number > 0"), ("command_limit", "nan", "a number > 0"),
    ("dynamics", "Nominal", "one of 'none', 'nominal'; did you mean 'nominal'"),
    ("path_centre", "0.7", "two finite numbers"), ("path_centre", "1,2,3", "two finite"),
    ("path_centre", "1,nan", "two finite numbers"),
])
def test_parse_parameter_refuses_text_that_is_not_of_the_declared_type(param, text, expected):
    with pytest.raises(ValueError, match=rf"^controller 'task_space' parameter {param} = "
                                         rf"'?{text}'?: expected {expected}"):
        parse_parameter("task_space", param, text)


def test_parse_parameter_reads_an_integer_in_base_10_only(with_an_integer):
    assert parse_parameter(with_an_integer, "samples", "12") == 12
    for text in ("1.5", "true", "1e3", "0"):
        with pytest.raises(ValueError, match=rf"samples = '{text}': expected an integer >= 1"):
            parse_parameter(with_an_integer, "samples", text)


def test_parse_parameter_names_an_unknown_parameter_or_controller_with_close_names():
    with pytest.raises(ValueError, match=r"controller 'task_space' has no parameter\(s\) gama "
                                         r"\(close: gamma"):
        parse_parameter("task_space", "gama", "6")
    with pytest.raises(ValueError, match=r"unknown controller 'task_spac' \(close: task_space"):
        parse_parameter("task_spac", "gamma", "6")


def test_a_misspelt_choice_in_a_scenario_is_one_line_and_exit_2(fmus, tmp_path, capsys):
    text = (SCENARIOS / "sim2_task_space.toml").read_text()
    assert "parameters = { beta = 100.0" in text
    scenario = tmp_path / "s.toml"
    scenario.write_text(text.replace('system = "systems/motor_arm"',
                                     f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
                        .replace("parameters = { beta = 100.0",
                                 'parameters = { dynamics = "nominl", beta = 100.0'))
    code = main(["run", str(scenario), "--stop-time", "0.01", "--no-plots",
                 "--output-dir", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("robocosim: error: ")
    assert "dynamics = 'nominl': expected one of 'none', 'nominal'; did you mean 'nominal'?" \
        in err[0]


def test_description_is_strict_json_and_reads_back_through_parse_parameter():
    import json

    c = make_controller("torque_on_motors", 1e-4, {"k_tau": [9.0, 11.0]})
    described = json.loads(json.dumps(c.describe(), allow_nan=False))
    assert described["command_limit"] == "inf" and described["k_tau"] == [9.0, 11.0]
    assert parse_parameter("torque_on_motors", "command_limit", described["command_limit"]) \
        == math.inf


def test_defaults_are_derived_from_the_declarations_for_callers_that_read_them():
    for cls in CONTROLLERS.values():
        assert cls.DEFAULTS == {k: s.default for k, s in cls.PARAMETERS.items()}
    assert CONTROLLERS["task_space"].DEFAULTS["robust"] is True
    assert CONTROLLERS["torque_on_motors"].DEFAULTS["k_tau"] == (10.0, 10.0)
