"""What an algorithm needs of an FMU is refused by name when the FMU does not declare it,
by `check` and `run` alike (fitting.NEEDS, one table): here ECCO, which varies the
communication step, on an FMU with canHandleVariableCommunicationStepSize="false"
(before: the step was varied from 1e-6 to 1e-4 s and `check` said 0 problems)."""

from __future__ import annotations

import pytest
from conftest import ROOT, write_ssd
from robocosim.orchestrator.cli.main import main
from test_supervisor import MD


@pytest.fixture(scope="module")
def fixed_step_system(tmp_path_factory):
    from robocosim.fmus.cfmu import CompileError, build_c_fmu

    folder = tmp_path_factory.mktemp("fixed_step")
    try:
        build_c_fmu(ROOT / "tests" / "fmu_sources" / "misbehave.h",
                    MD.replace('canHandleVariableCommunicationStepSize="true"',
                               'canHandleVariableCommunicationStepSize="false"'),
                    "Misbehave", folder / "Misbehave.fmu")
    except CompileError as err:
        if err.missing_compiler:
            pytest.skip(f"the C FMU needs a C compiler: {err}")
        raise
    write_ssd(folder / "SystemStructure.ssd",
              {"a": folder / "Misbehave.fmu", "b": folder / "Misbehave.fmu"},
              [("a.y", "b.u"), ("b.y", "a.u")])
    scenario = folder / "ecco.toml"
    scenario.write_text(f"""name = "ecco"
system = "{folder}"
[simulation]
stop_time = 0.01
step_size = 1e-3
algorithm = "ecco"
power_bonds = [["a.y", "b.y"]]
""")
    return scenario


WORDS = ("Misbehave: canHandleVariableCommunicationStepSize is false, but algorithm 'ecco' "
         "varies the communication step")


def test_ecco_on_an_fmu_without_variable_steps_is_refused_by_run(fixed_step_system, tmp_path,
                                                                  capsys):
    code = main(["run", str(fixed_step_system), "--no-plots",
                 "--output-dir", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert WORDS in err and err.count("\n") == 1, err


def test_and_by_check_in_the_same_words(fixed_step_system, capsys):
    code = main(["check", str(fixed_step_system)])
    out = capsys.readouterr().out
    assert code != 0
    assert f"problem: {WORDS}" in out, out


def test_reference_refuses_a_replaced_component_that_is_not_its_model(tmp_path, capsys):
    """--reference integrates robocosim's motor and arm; a run whose motor is another FMU
    (here any other model: robocosim's controller FMU) would report the models' mismatch
    as cosim_error_mm (before: 1.07 mm "co-simulation error" for a motor of other physics).
    The vendor motor (eq. 1 in other units) is the same model and stays accepted."""
    from conftest import SCENARIOS

    text = (SCENARIOS / "sim2_task_space.toml").read_text()
    scenario = tmp_path / "other_motor.toml"
    other = ROOT / "fmus" / "build" / "Controller.fmu"
    scenario.write_text(text.replace('system = "systems/motor_arm"',
                                     f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
                        + f'\n[replace]\nmotor = "{other}"\n')
    code = main(["run", str(scenario), "--reference", "--stop-time", "0.01", "--no-plots",
                 "--output-dir", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "reference: component 'motor' runs Controller.fmu (modelName 'Controller'), not a " \
           "model the monolithic reference integrates" in err, err


def test_reference_accepts_the_vendor_motor_as_the_model_it_is(vendor_fmu):
    from conftest import SCENARIOS
    from robocosim.orchestrator.studies.reference import check_reference
    from robocosim.orchestrator.system.scenario import load_scenario

    check_reference(load_scenario(SCENARIOS / "sim2_vendor_motor.toml"))  # no refusal
