"""The native stepper is the Python stepper, faster: identical results, failures included."""

import io

import numpy as np
import pytest
from conftest import SCENARIOS, requires_native_stepper
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario

pytestmark = requires_native_stepper  # skips, saying why (no C compiler, ...)


@pytest.mark.parametrize("case", ["sim2_task_space", "torque_rigid_arm"])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_native_and_python_steppers_give_identical_results(fmus, case, algorithm):
    sc = load_scenario(SCENARIOS / f"{case}.toml").copy(stop_time=0.3, algorithm=algorithm)
    a = run_scenario(sc, stepper="python")
    b = run_scenario(sc, stepper="native")
    assert a.results.dtype.names == b.results.dtype.names
    for name in a.results.dtype.names:
        assert np.array_equal(a.results[name], b.results[name]), name


def test_controller_period_longer_than_the_step_is_held_between_samples(fmus):
    sc = load_scenario(SCENARIOS / "sim2_task_space.toml").copy(stop_time=0.05,
                                                                controller_period=4e-4)
    a = run_scenario(sc, stepper="python").results
    b = run_scenario(sc, stepper="native").results
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name
    u = a["u1"]
    assert np.all(u[1:4] == u[0]) and u[4] != u[0]  # zero-order hold over 4 steps


@pytest.mark.parametrize("record_every", [1, 7])
def test_recording_decimation_is_the_same_in_both(fmus, record_every):
    sc = load_scenario(SCENARIOS / "torque_rigid_arm.toml").copy(stop_time=0.1,
                                                                 record_every=record_every)
    a = run_scenario(sc, stepper="python").results
    b = run_scenario(sc, stepper="native").results
    assert len(a) == len(b) and np.array_equal(a["time"], b["time"])
    assert np.array_equal(a["x"], b["x"])


class _Points:
    """An observer of a script's own: the points it is shown."""

    def __init__(self, every_step=True):
        self.every_step = every_step
        self.ks = []

    def simulation_initialized(self, execution, n_steps):
        pass

    def step_complete(self, k, t):
        self.ks.append(k)

    def simulation_ended(self, result):
        pass


def test_an_observer_of_every_step_sees_every_point_with_the_native_stepper(fmus):
    """Open loop, the native stepper runs stretches of CHUNK steps in C: an observer that
    must see every point (Observer.every_step, the default) is shown each one (before,
    only every 250th, silently), with the Python stepper's results."""
    from robocosim.orchestrator.system.scenario import scenario_from_system

    sc = scenario_from_system(SCENARIOS / "systems" / "motor_arm")
    sc.stop_time, sc.step_size = 0.1, 1e-4
    seen = {s: _Points() for s in ("python", "native")}
    runs = {s: run_scenario(sc, [seen[s]], stepper=s) for s in seen}
    assert runs["native"].stepper == "native"
    assert seen["native"].ks == seen["python"].ks == list(range(1001))
    for name in runs["python"].results.dtype.names:
        assert np.array_equal(runs["python"].results[name], runs["native"].results[name])


def test_a_progress_bar_keeps_the_compiled_loop(fmus):
    """A coarse observer (every_step False: the progress bar a terminal gets by default) is
    shown a point every COARSE_EVERY steps or so, the compiled controller loop running in
    between; the results are those of a run without it, bit for bit."""
    from robocosim.orchestrator.core.observers import ProgressBar, TimeSeriesRecorder
    from robocosim.orchestrator.run.execution import Execution

    sc = load_scenario(SCENARIOS / "sim2_task_space.toml").copy(stop_time=0.5)
    coarse = _Points(every_step=False)
    bar = ProgressBar(stream=io.StringIO())
    plain, shown = TimeSeriesRecorder(), TimeSeriesRecorder()
    Execution(sc, [plain]).run()
    Execution(sc, [shown, coarse, bar]).run()
    n = 5000
    assert coarse.ks[-1] == n and len(coarse.ks) <= n // Execution.COARSE_EVERY + 2
    assert max(b - a for a, b in zip(coarse.ks, coarse.ks[1:])) <= Execution.COARSE_EVERY + 1
    assert "100.0%" in bar.stream.getvalue()
    a, b = plain.results(), shown.results()
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name
