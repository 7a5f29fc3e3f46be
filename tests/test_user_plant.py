"""A plant and a controller of one's own, from outside robocosim (examples/pendulum/): a
DC motor driving a pendulum link built here with pythonfmu, its own SSD, a user's law in
its own file named `pendulum_law.py:PendulumLaw`; run, checked and swept through the CLI
and run through the Python API, without touching robocosim's code (issue 17)."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, build_pythonfmu
from robocosim.orchestrator.cli.main import main

EXAMPLE = ROOT / "examples" / "pendulum"


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The example copied to a folder of its own, its FMU built there (as its README)."""
    folder = tmp_path_factory.mktemp("pendulum") / "pendulum"
    shutil.copytree(EXAMPLE, folder)
    build_pythonfmu(folder / "MotorPendulum.py", folder)
    return folder


def _law_module(folder: Path):
    spec = importlib.util.spec_from_file_location("pendulum_law_for_the_test",
                                                  folder / "pendulum_law.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _monolithic(law, t_stop, h):
    """The same equations (MotorPendulum.py's docstring) as one ODE, integrated to 1e-12
    with scipy, the law sampled every h and its voltage held: the independent truth."""
    from scipy.integrate import solve_ivp

    R, L, Kb, H, m, l, g, b = 2.0, 0.05, 0.5, 0.5, 1.0, 0.5, 9.81, 0.02
    J = m * l * l / 3.0

    def rhs(t, x, u):
        q, w, i = x
        return [w, (H * i - m * g * 0.5 * l * math.sin(q) - b * w) / J,
                (u - R * i - Kb * w) / L]

    x, rows = [0.0, 0.0, 0.0], []
    for k in range(int(round(t_stop / h))):
        t = k * h
        (u,), _ = law.step(t, tuple(x))
        rows.append((t, *x, u))
        x = solve_ivp(rhs, (t, t + h), x, args=(u,), method="DOP853", rtol=1e-12,
                      atol=1e-14).y[:, -1].tolist()
    return np.array(rows)


def test_a_users_plant_and_law_run_from_the_cli_as_the_equations_say(example, tmp_path):
    assert main(["check", str(example / "pendulum.toml")]) == 0
    out = tmp_path / "run"
    assert main(["run", str(example / "pendulum.toml"), "--stop-time", "0.5", "--no-plots",
                 "--output-dir", str(out)]) == 0
    r = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    meta = json.loads((out / "run.json").read_text())
    # the FMU's length, declared in mm, reached the law in m
    assert meta["plant"]["length"]["values"] == [0.5]
    assert "mm = 0.5 m" in meta["plant"]["length"]["from"]
    law = _law_module(example).PendulumLaw(1e-3, plant={"length": (0.5,), "mass": (1.0,)})
    ref = _monolithic(law, 0.5, 1e-3)
    n = len(ref)
    for j, name in enumerate(("q", "w", "i", "u"), start=1):
        assert np.allclose(r[name][:n], ref[:, j], rtol=0, atol=1e-6), name
    # and the law does its job: the link follows its reference after the start-up
    assert np.max(np.abs(r["q"] - r["q_d"])[200:]) < 0.02
    # its own figures of merit (its METRICS), computed from the recording as it says
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["max_angle_error_mrad"] == pytest.approx(
        1e3 * np.max(np.abs(r["q_d"] - r["q"])), rel=1e-12)
    assert metrics["rms_angle_error_mrad"] == pytest.approx(
        1e3 * np.sqrt(np.mean((r["q_d"] - r["q"]) ** 2)), rel=1e-9)
    assert metrics["max_drive_voltage_V"] == pytest.approx(np.max(np.abs(r["u"])), rel=1e-12)
    assert "max_task_error_mm" not in metrics  # the paper's metrics are the paper's laws'


def test_a_users_law_with_a_mistaken_parameter_is_refused_by_name(example, tmp_path, capsys):
    code = main(["run", str(example / "pendulum.toml"), "--set", "controller.kq=1",
                 "--output-dir", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "kq" in err and "kp" in err


def test_a_users_law_file_that_is_not_there_is_refused_by_name(example, tmp_path, capsys):
    scenario = tmp_path / "p.toml"
    scenario.write_text((example / "pendulum.toml").read_text()
                        .replace('system = "SystemStructure.ssd"',
                                 f'system = "{(example / "SystemStructure.ssd").as_posix()}"')
                        .replace("pendulum_law.py:PendulumLaw", "no_such_law.py:Law"))
    assert main(["run", str(scenario), "--output-dir", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "no_such_law.py" in err and "not found" in err


def test_a_users_plant_and_law_are_swept(example, tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", str(example / "pendulum.toml"), "--step-sizes", "1e-3,2e-3",
                 "--no-margin", "--workers", "1", "--stop-time", "0.2",
                 "--output-dir", str(out)]) in (0, 1)
    import csv

    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert sorted(float(r["step_size"]) for r in rows) == [1e-3, 2e-3]
    assert all(r["status"] == "ok" and r["completed"] == "True" for r in rows)
    # the verdict reads task error, voltages, currents or a margin: this system has none of
    # them (its FMU cannot save its state for a margin), so no step is called (un)stable
    assert all(r["stable"] == "" for r in rows)
    head = json.loads((out / "max_stable_step.json").read_text())["configurations"][0]
    assert head["threshold_verdict"] == "not judged" and head["max_stable_step"] is None
    assert head["limited_by"].startswith("not judged: none of the signals the verdict reads")


def test_a_users_plant_and_law_run_from_python(example, tmp_path):
    import robocosim

    result = robocosim.run(example / "pendulum.toml", stop_time=0.2)
    out = tmp_path / "cli"
    assert main(["run", str(example / "pendulum.toml"), "--stop-time", "0.2", "--no-plots",
                 "--output-dir", str(out)]) == 0
    cli = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    for name in ("q", "u"):  # results.csv holds 16 significant digits (fmpy's %.16g)
        assert len(result[name]) == len(cli[name])
        assert np.allclose(result[name], cli[name], rtol=1e-15, atol=1e-300), name


def test_a_users_law_file_imports_a_module_beside_it(example, tmp_path):
    """As a script would: the law's folder is on sys.path while it loads (else the run
    is refused: `my_law.py fails to load: ModuleNotFoundError: No module named 'gains'`)."""
    folder = tmp_path / "laws"
    folder.mkdir()
    (folder / "gains.py").write_text("KP = 25.0\n")
    (folder / "my_law.py").write_text(
        f"import sys\nsys.path.insert(0, {str(example)!r})\n"
        "from pendulum_law import PendulumLaw\n"
        "sys.path.pop(0)\nfrom gains import KP\n\n\nclass MyLaw(PendulumLaw):\n"
        "    name = 'my_law'\n")
    scenario = tmp_path / "p.toml"
    scenario.write_text((example / "pendulum.toml").read_text()
                        .replace('system = "SystemStructure.ssd"',
                                 f'system = "{(example / "SystemStructure.ssd").as_posix()}"')
                        .replace("pendulum_law.py:PendulumLaw", "laws/my_law.py:MyLaw"))
    assert main(["run", str(scenario), "--stop-time", "0.05", "--no-plots",
                 "--output-dir", str(tmp_path / "x")]) == 0


def test_a_users_law_that_hangs_is_named_not_the_fmu_before_it(example, tmp_path):
    """A law stuck in its step: the supervisor's timeout names the controller (it named
    the FMU call before the sample, `pendulum: fmi2GetReal`)."""
    import subprocess
    import sys

    (tmp_path / "slow_law.py").write_text(
        f"import sys, time\nsys.path.insert(0, {str(example)!r})\n"
        "from pendulum_law import PendulumLaw\n\n\nclass SlowLaw(PendulumLaw):\n"
        "    name = 'slow_law'\n\n    def step(self, t, y):\n"
        "        if t >= 0.05:\n            time.sleep(30)\n"
        "        return super().step(t, y)\n")
    scenario = tmp_path / "p.toml"
    scenario.write_text((example / "pendulum.toml").read_text()
                        .replace('system = "SystemStructure.ssd"',
                                 f'system = "{(example / "SystemStructure.ssd").as_posix()}"')
                        .replace("pendulum_law.py:PendulumLaw", "slow_law.py:SlowLaw"))
    done = subprocess.run([sys.executable, "-m", "robocosim", "run", str(scenario),
                           "--stop-time", "0.2", "--no-plots", "--step-timeout", "1",
                           "--output-dir", str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert "controller 'slow_law': its step (Python code) at t = 0.05 s" in last, last
    assert "made no progress for 1 s" in last and "fmi2" not in last, last


def test_an_edited_law_file_is_a_new_run_of_a_study(example, tmp_path):
    """A study's run key digests a law of one's own (file.py:Class) and the modules beside
    it: after an edit the study runs again instead of answering from the old rows; a
    process that loaded the old file loads the new one."""
    import shutil

    from robocosim.controllers.registry import controller_class
    from robocosim.orchestrator.studies.sweep import input_digest

    folder = tmp_path / "copy"
    shutil.copytree(example, folder)
    scenario = folder / "pendulum.toml"
    before = input_digest(scenario)
    assert input_digest(scenario) == before  # stable when nothing changed
    old = controller_class("pendulum_law.py:PendulumLaw", folder)
    law = folder / "pendulum_law.py"
    law.write_text(law.read_text().replace('"kp": Float(400.0', '"kp": Float(40.0'))
    assert '"kp": Float(40.0' in law.read_text()
    edited = input_digest(scenario)
    assert edited != before
    new = controller_class("pendulum_law.py:PendulumLaw", folder)
    assert new is not old and new.PARAMETERS["kp"].default == 40.0
    (folder / "helpers.py").write_text("X = 1\n")  # a module beside it, which it may import
    assert input_digest(scenario) != edited
