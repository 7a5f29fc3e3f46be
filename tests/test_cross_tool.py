"""The shipped SSD runs unchanged in libcosim, and gives our master's trajectories.

Open loop, constant voltages, the same Jacobi scheme (libcosim's fixed_step
steps every slave, then transfers): the two agree to 1e-9. Each tool is
optional: a test skips, saying what is missing and how to install it, when
its Python package or the system library its native part needs is absent.
"""

import importlib.util
import stat
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS, import_optional
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import Scenario

#: what ecospy's libecosc needs beyond the wheel
ECOS_NEEDS = "it needs Debian's libtbb12 (apt-get install libtbb12)"

SYSTEM = SCENARIOS / "systems" / "motor_arm"
H, N = 1e-4, 1000
START = {"u1": 2.0, "u2": -1.0, "q1_start": 0.2, "q2_start": 1.0}
SIGNALS = {"q1": ("arm", "q1"), "q2": ("arm", "q2"), "qd1": ("arm", "qd1"),
           "i1": ("motor", "i1"), "i2": ("motor", "i2")}


def _libcosim_run():
    libcosim = import_optional("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = libcosim.CosimExecution.from_ssp_file(str(SYSTEM), step_size=int(round(H * 1e9)))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for name, i in index.items()}
    for key, target in {"u1": ("motor", "u1"), "u2": ("motor", "u2"),
                        "q1_start": ("arm", "q1_start"), "q2_start": ("arm", "q2_start")}.items():
        ex.real_initial_value(index[target[0]], refs[target[0]][target[1]], START[key])
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    rows = []
    for _ in range(N):
        ex.step(1)
        rows.append([obs.last_real_values(index[i], [refs[i][v]])[0]
                     for i, v in SIGNALS.values()])
    ex.stop()
    return np.array(rows)


def test_shipped_ssd_runs_unchanged_in_libcosim_with_the_same_trajectories(fmus):
    ours = run_scenario(Scenario(path=None, system=SYSTEM, stop_time=N * H, step_size=H,
                                 start_values=dict(START))).results
    theirs = _libcosim_run()
    assert len(ours) == N + 1
    for j, name in enumerate(SIGNALS):
        a, b = ours[name][1:], theirs[:, j]
        assert np.max(np.abs(a - b)) <= 1e-9 * max(1.0, np.max(np.abs(a))), name
    assert np.ptp(ours["q1"]) > 0.01  # the arm really moved


def _ecos_package() -> Path:
    """ecospy's folder, its binaries made executable, found without importing it (the
    import itself loads libecosc, which fails without libtbb12)."""
    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        pytest.skip("ecospy not installed (pip install ecospy)")
    package = Path(spec.origin).parent
    for f in (package / "binaries").iterdir():
        f.chmod(f.stat().st_mode | stat.S_IXUSR)  # the wheel ships them without the x bit
    return package


def _ecos_simulation():
    _ecos_package()
    return import_optional("ecospy.EcosSimulation", ECOS_NEEDS).EcosSimulation


def test_shipped_ssd_runs_unchanged_in_ecos_with_the_same_trajectories(fmus):
    EcosSimulation = _ecos_simulation()
    ours = run_scenario(Scenario(path=None, system=SYSTEM, stop_time=N * H, step_size=H,
                                 start_values=dict(START))).results
    targets = {"u1": "motor::u1", "u2": "motor::u2", "q1_start": "arm::q1_start",
               "q2_start": "arm::q2_start"}
    with EcosSimulation(step_size=H, ssp_path=str(SYSTEM)) as sim:
        for key, name in targets.items():
            sim.set_real(name, START[key])
        sim.init()
        rows = []
        for _ in range(N):
            sim.step(1)
            rows.append([sim.get_real(f"{i}::{v}") for i, v in SIGNALS.values()])
        sim.terminate()
    theirs = np.array(rows)
    for j, name in enumerate(SIGNALS):
        a = ours[name][1:]
        assert np.max(np.abs(a - theirs[:, j])) <= 1e-9 * max(1.0, np.max(np.abs(a))), name


def test_fmus_run_in_a_non_python_host_with_libpython_preloaded(fmus, tmp_path):
    """The ecos command-line tool (C++) runs the shipped SSD; robocosim is not importable."""
    import os
    import subprocess
    import sysconfig

    _ecos_simulation()  # skips without ecospy or libtbb12 (the ecos tool needs it too)
    ecos = _ecos_package() / "binaries" / "ecos"
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    if not libpython.exists():
        pytest.skip(f"no shared libpython at {libpython}")
    numpy_only = tmp_path / "pythonpath"
    numpy_only.mkdir()
    (numpy_only / "numpy").symlink_to(Path(np.__file__).parent)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env.update(LD_PRELOAD=str(libpython), PYTHONPATH=str(numpy_only), PYTHONNOUSERSITE="1")
    done = subprocess.run([str(ecos), "simulate", "--path", str(SYSTEM), "--stopTime", "0.05",
                           "--stepSize", "0.001", "--noParallel"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    lines = (tmp_path / "motor_arm.csv").read_text().splitlines()
    header = [h.strip() for h in lines[0].split(",")]
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    t, ecos_q2 = rows[:, header.index("time")], rows[:, header.index("arm::q2[REAL]")]
    ours = run_scenario(Scenario(path=None, system=SYSTEM, stop_time=0.05, step_size=1e-3))
    r = ours.results
    assert len(t) >= 40 and np.max(np.abs(r["q2"])) > 1e-3  # the arm moved under g and Td
    ours_q2 = np.interp(t, r["time"], r["q2"])  # on ecos's time points
    assert np.max(np.abs(ecos_q2 - ours_q2)) <= 2e-6  # the CSV has 6 decimals
