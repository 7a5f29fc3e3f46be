"""An arm written elsewhere, with other parameter names and units (tests/fmu_sources/
ForeignArm.py: link lengths `upper_arm`, `forearm` in mm), swapped in by configuration:
its own lengths reach the controller through [plant], or the run is refused naming what
is missing; never the paper's defaults in silence (issue 17)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS, build_pythonfmu
from robocosim.orchestrator.cli.main import main

SIM2 = SCENARIOS / "sim2_task_space.toml"


@pytest.fixture(scope="module")
def foreign_arm(tmp_path_factory):
    out = tmp_path_factory.mktemp("foreign")
    return build_pythonfmu(ROOT / "tests" / "fmu_sources" / "ForeignArm.py", out)


def _scenario(tmp_path, fmu, plant=""):
    text = SIM2.read_text().replace('system = "systems/motor_arm"',
                                    f'system = "{(SCENARIOS / "systems/motor_arm").as_posix()}"')
    text += f'\n[replace]\narm = "{Path(fmu).as_posix()}"\n' + plant
    path = tmp_path / "foreign.toml"
    path.write_text(text)
    return path


def _run(path, out, *extra):
    return main(["run", str(path), "--stop-time", "0.05", "--no-plots", "--output-dir",
                 str(out), *extra])


def test_an_arm_without_the_laws_parameter_names_is_refused_naming_them(foreign_arm,
                                                                        tmp_path, capsys):
    assert _run(_scenario(tmp_path, foreign_arm), tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "controller 'task_space' needs link_lengths" in err
    assert "component 'arm' has no parameter 'l1'" in err and "upper_arm, forearm" in err
    assert "[plant] link_lengths" in err


def test_the_arms_own_lengths_in_mm_reach_the_controller_in_m(fmus, foreign_arm, tmp_path):
    plant = '\n[plant]\nlink_lengths = ["arm.upper_arm", "arm.forearm"]\n'
    out = tmp_path / "foreign"
    assert _run(_scenario(tmp_path, foreign_arm, plant), out, "--set",
                "arm.upper_arm=800") == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["plant"]["link_lengths"]["values"] == [0.8, 0.75]
    assert "arm.upper_arm = 800 as set mm = 0.8 m" in meta["plant"]["link_lengths"]["from"]
    # the nominal model is length_factor (1.1) times the true arm, not 1.1 x 0.75 m
    assert meta["controller"]["true_link_lengths_m"] == [0.8, 0.75]
    assert meta["controller"]["nominal_link_lengths_m"] == pytest.approx([0.88, 0.825])
    foreign = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    # the arm starts on the path (zero initial error) for ITS lengths: X(0) = X_d(0)
    assert foreign["x"][0] == pytest.approx(1.0, abs=1e-12)
    assert foreign["y"][0] == pytest.approx(1.0, abs=1e-12)
    # and the run is the one robocosim's own arm gives with the same lengths
    own = tmp_path / "own"
    assert main(["run", str(SIM2), "--stop-time", "0.05", "--no-plots", "--output-dir",
                 str(own), "--set", "arm.l1=0.8"]) == 0
    ref = np.genfromtxt(own / "results.csv", delimiter=",", names=True)
    for name in ("q1", "q2", "x", "y", "u1", "u2", "i1", "i2"):
        assert np.allclose(foreign[name], ref[name], rtol=0, atol=1e-9), name


def test_a_plant_source_that_is_not_there_is_refused_by_name(fmus, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SIM2.read_text().replace('system = "systems/motor_arm"', 'system = "'
                    + (SCENARIOS / "systems/motor_arm").as_posix() + '"')
                    + '\n[plant]\nlink_lengths = ["arm.l1", "elbow_length"]\n')
    assert _run(path, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert "from elbow_length: 'elbow_length' is neither a system parameter connector" in err


def test_plant_numbers_are_honoured_and_recorded(fmus, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SIM2.read_text().replace('system = "systems/motor_arm"', 'system = "'
                    + (SCENARIOS / "systems/motor_arm").as_posix() + '"')
                    + '\n[plant]\nlink_lengths = [0.75, 0.75]\n')
    out = tmp_path / "out"
    assert _run(path, out) == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["plant"]["link_lengths"] == {"values": [0.75, 0.75],
                                             "from": "0.75 m as stated, 0.75 m as stated"}
