"""The shipped SSD runs unchanged in libcosim, and gives our master's trajectories.

Open loop, constant voltages, the same Jacobi scheme (libcosim's fixed_step
steps every slave, then transfers): the two agree to 1e-9.
"""

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.execution import run_scenario
from robocosim.orchestrator.scenario import Scenario

libcosim = pytest.importorskip("libcosimpy.CosimExecution")

SYSTEM = SCENARIOS / "systems" / "motor_arm"
H, N = 1e-4, 1000
START = {"u1": 2.0, "u2": -1.0, "q1_start": 0.2, "q2_start": 1.0}
SIGNALS = {"q1": ("arm", "q1"), "q2": ("arm", "q2"), "qd1": ("arm", "qd1"),
           "i1": ("motor", "i1"), "i2": ("motor", "i2")}


def _libcosim_run():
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


def _ecos_simulation():
    import stat
    from pathlib import Path

    try:
        import ecospy
    except ImportError:
        pytest.skip("ecospy not installed")
    for f in (Path(ecospy.__file__).parent / "binaries").iterdir():
        f.chmod(f.stat().st_mode | stat.S_IXUSR)  # the wheel ships them without the x bit
    try:
        from ecospy.EcosSimulation import EcosSimulation
    except OSError as err:  # libecosc needs Debian's libtbb12
        pytest.skip(f"ecospy cannot load its library: {err}")
    return EcosSimulation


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
