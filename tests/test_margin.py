"""The stability margin: its stepping is the run's, its branches are exact, its fit recovers a
known rate, it tends to the monolithic reference's, and its root is where long runs turn
unstable; the controller period as an axis of the sweep."""

import csv
import math

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.studies import margin as M
from robocosim.orchestrator.studies.reference import cosim_plant, run_reference
from robocosim.orchestrator.studies.sweep import SweepPlan, run_one
from robocosim.orchestrator.system.scenario import load_scenario

SIM2 = SCENARIOS / "sim2_task_space.toml"


def _sim2(h, stop, algorithm="jacobi", coupling="zoh", period=None):
    sc = load_scenario(SIM2)
    sc.step_size, sc.controller_period = h, period or h
    sc.stop_time, sc.algorithm, sc.coupling = stop, algorithm, coupling
    return sc


def _measurements_of_run(sc):
    """The controller's inputs at every point of a real run (Execution.run)."""
    results = run_scenario(sc, logging_on=False).results
    names = ("q1", "q2", "qd1", "qd2", "x", "y", "vx", "vy", "i1", "i2")
    return np.column_stack([results[n] for n in names])


@pytest.mark.parametrize("period_steps", [1, 3])
def test_the_margin_loop_steps_exactly_as_a_run(fmus, period_steps):
    sc = _sim2(1e-4, 0.03, period=period_steps * 1e-4)
    expected = _measurements_of_run(sc)
    loop = M.CosimLoop(sc)
    try:
        got = [loop.outputs()]
        while loop.k < len(expected) - 1:
            loop.step()
            got.append(loop.outputs())
    finally:
        loop.close()
    assert np.array_equal(np.array(got), expected)  # bit for bit, every point


@pytest.mark.parametrize("algorithm, coupling", [("jacobi", "zoh"), ("gauss-seidel", "zoh"),
                                                 ("jacobi", "extrapolate")])
def test_a_restored_branch_repeats_the_run_bit_for_bit(fmus, algorithm, coupling):
    """FMU states, the bus, the controller and the algorithm's own state (extrapolation's
    previous exchange) are all saved: the second pass is the first, to the last bit."""
    loop = M.CosimLoop(_sim2(1e-4, 0.05, algorithm, coupling))
    try:
        for _ in range(100):
            loop.step()
        saved = loop.save()
        first = M._window(loop, 50)
        loop.restore(saved)
        second = M._window(loop, 50)
        loop.restore(saved)
        loop.perturb(1e-8, np.maximum(np.abs(loop.outputs()), 1.0))
        kicked = M._window(loop, 50)
        loop.release(saved)
    finally:
        loop.close()
    assert np.array_equal(first, second)
    assert not np.array_equal(first, kicked)  # the kick reached the loop


def test_the_fit_recovers_a_known_growth_rate_through_oscillation_floor_and_ceiling():
    t = np.arange(1, 1001) * 1e-5  # 10 ms
    for g in (-300.0, -20.0, 0.0, 50.0, 400.0):
        # an oscillation faster than a block (1 ms): its envelope is followed
        d = 1e-8 * np.exp(g * t) * (1.0 + 0.9 * np.cos(2 * math.pi * 3000 * t)) ** 2
        m = M.growth_rate(t, d, M.FLOOR_COSIM)
        assert m.margin == pytest.approx(-g, abs=0.03 * abs(g) + 3.0), g
    steep = 1e-8 * np.exp(3000.0 * t)  # reaches the ceiling at ~4.6 ms: fitted before it
    m = M.growth_rate(t, steep, M.FLOOR_COSIM)
    assert m.margin == pytest.approx(-3000.0, rel=0.02) and m.fitted_to < 4.7e-3


def test_the_cosim_margin_tends_to_the_monolithic_margin_at_a_short_step(fmus):
    """At 50 us the co-simulation is the monolithic loop to within its coupling error: the
    margins (same kick, same windows) agree to 3 %; at 0.2 ms Jacobi oscillates (no margin:
    unstable) where the monolithic loop at that period is still stable."""
    settings = M.MarginSettings(at=0.05, window=0.01)
    near = [M.cosim_margin(_sim2(5e-5, 0.08), settings).margin,
            M.reference_margin(cosim_plant(_sim2(5e-5, 0.08)), settings).margin]
    assert near[0] > 0 and near[0] == pytest.approx(near[1], rel=0.03)
    with pytest.raises(M.MarginUnavailable, match="oscillates"):
        M.cosim_margin(_sim2(2e-4, 0.08), settings)
    assert M.reference_margin(cosim_plant(_sim2(2e-4, 0.08)), settings).margin > 0


def test_a_loop_already_oscillating_is_not_called_stable(fmus):
    """The monolithic loop sampled at 0.5 ms oscillates from the start (its current error
    after 50 ms is over 1 A: the thresholds say unstable too); around that oscillation a kick
    decays, which would read as a positive margin. It is refused: no margin, so unstable."""
    from robocosim.orchestrator.outputs.metrics import compute_metrics
    from robocosim.orchestrator.studies.sweep import _reference_metrics

    sc = _sim2(5e-4, 0.1)
    assert _reference_metrics(sc, compute_metrics)["max_current_error_after_50ms_A"] > 1.0
    with pytest.raises(M.MarginUnavailable, match="swing from sample to sample"):
        M.reference_margin(cosim_plant(sc), M.MarginSettings(at=0.05, window=0.02))
    spec, = SweepPlan(SIM2, [5e-4], algorithms=[], stop_time=0.1, reference=True,
                      margin=M.MarginSettings(at=0.05, window=0.02)).specs()
    row = run_one(spec)
    assert row["stability_margin"] is None and "oscillates" in row["margin_error"]


#: Jacobi/ZOH on Simulation 2, margin over the windows of 0.4 to 0.5 s (the path's least
#: stable stretch, about 0.46 s): positive at 0.11 ms, negative at 0.125 ms
BRACKET_SETTINGS = M.MarginSettings(at=0.4, window=0.01)
STABLE_H, UNSTABLE_H, HORIZON = 1.1e-4, 1.25e-4, 0.5


@pytest.fixture(scope="module")
def jacobi_bracket(fmus):
    stable = M.cosim_margin(_sim2(STABLE_H, HORIZON), BRACKET_SETTINGS)
    unstable = M.cosim_margin(_sim2(UNSTABLE_H, HORIZON), BRACKET_SETTINGS)
    return {"lo": STABLE_H, "m_lo": stable.margin, "hi": UNSTABLE_H,
            "m_hi": unstable.margin, "at": unstable.at}


def test_the_monolithic_limit_lies_above_jacobis(jacobi_bracket):
    """At a step where Jacobi's margin is negative (and positive at a shorter one), the
    monolithic loop sampled at that period still has a positive margin: the co-simulation,
    not the controller's sampling, sets Jacobi's limit."""
    assert jacobi_bracket["m_lo"] > 0 > jacobi_bracket["m_hi"]
    mono = M.reference_margin(cosim_plant(_sim2(UNSTABLE_H, HORIZON)), BRACKET_SETTINGS)
    assert mono.margin > 0


def _long_run(h, stop, kick_at, window):
    """A run to `stop` driven step by step: the thresholds' quantities after 50 ms, and the
    growth of a kick given at `kick_at` over `window` (the end's difference over the
    start's, block maxima of 5 ms)."""
    sc = _sim2(h, stop)
    loop = M.CosimLoop(sc)
    worst_current, worst_voltage, growth = 0.0, 0.0, None
    names = loop.ex.controller.inputs
    i1, i2 = names.index("i1"), names.index("i2")
    try:
        while loop.k * h < stop - 1e-12:
            if growth is None and loop.t >= kick_at and loop.k % loop.decimation == 0:
                n = int(round(window / h))
                scale = np.maximum(np.abs(loop.outputs()), 1.0)
                saved = loop.save()
                loop.perturb(1e-8, scale)
                kicked = M._window(loop, n)
                loop.restore(saved)
                loop.release(saved)
                nominal = M._window(loop, n)
                d = M._difference(nominal, kicked, scale)
                block = int(round(0.005 / h))
                growth = d[-block:].max() / d[:block].max()
                continue
            loop.step()
            y, sig = loop.outputs(), loop.ex.signals
            if loop.t > 0.05:
                worst_current = max(worst_current, abs(y[i1] - sig[4]), abs(y[i2] - sig[5]))
            worst_voltage = max(worst_voltage, *map(abs, loop.ex.commands))
    finally:
        loop.close()
    return worst_current, worst_voltage, growth


@pytest.mark.timeout(900)
def test_the_margin_root_agrees_with_10_s_runs_on_both_sides(jacobi_bracket):
    """Jacobi/ZOH on Simulation 2: the margin's root r, refined from the bracket by the
    margin alone; then runs at 0.95 r and 1.05 r to the fifth period of the 2 s path. At
    0.95 r the 10 s run keeps the thresholds (|i - i_d| <= 1 A after 50 ms, |u| <= 200 V)
    and a kick at the least stable window's fifth recurrence (t + 8 s) dies out; at 1.05 r
    the same kick grows. (About 1.5 min on a loaded 2-core machine: 2 x 9 s of
    simulated time, which is what a 10 s horizon costs.)"""
    b = dict(jacobi_bracket)
    while b["hi"] / b["lo"] - 1 > 0.02:
        h = M.next_point(b)
        M.narrow(b, h, M.cosim_margin(_sim2(h, HORIZON), BRACKET_SETTINGS).margin)
    root = M.root_of(b)
    assert STABLE_H < root < UNSTABLE_H
    kick_at, window = jacobi_bracket["at"] + 8.0, 0.03
    current, voltage, growth = _long_run(0.95 * root, 10.0, kick_at, window)
    assert current <= 1.0 and voltage <= 200.0
    assert growth < 1.0
    _, _, growth = _long_run(1.05 * root, kick_at + window + 1e-3, kick_at, window)
    assert growth > 1.0


# -- the sweep's controller-period axis and reference ---------------------------------

def test_a_controller_period_equal_to_the_step_is_the_single_rate_run(fmus):
    """Given by --controller-periods or by default, the period h at step h is one run: one
    key, the same row bit for bit."""
    single = SweepPlan(SIM2, [1e-4], stop_time=0.08, margin=M.MarginSettings(0.05, 0.01))
    multi = SweepPlan(SIM2, [1e-4], stop_time=0.08, controller_periods=[1e-4],
                      margin=M.MarginSettings(0.05, 0.01))
    (a,), (b,) = single.specs(), multi.specs()
    assert a["run_key"] == b["run_key"]
    ra, rb = run_one(a), run_one(b)
    same = [k for k in ra if k not in ("wall_time_s", "worker")]
    assert ra["status"] == "ok" and {k: ra[k] for k in same} == {k: rb[k] for k in same}
    # a period of two steps is another run: the commands held over two steps
    other, = SweepPlan(SIM2, [5e-5], stop_time=0.08, controller_periods=[1e-4],
                       margin=M.MarginSettings(0.05, 0.01)).specs()
    assert other["controller_period"] == 1e-4 and other["run_key"] != a["run_key"]
    ro = run_one(other)
    assert ro["status"] == "ok" and ro["steps"] == 1600
    assert ro["max_task_error_mm"] == pytest.approx(ra["max_task_error_mm"], rel=0.01)


def test_the_reference_row_is_the_monolithic_loop_at_its_period(fmus):
    plan = SweepPlan(SIM2, [1e-4], stop_time=0.08, reference=True,
                     margin=M.MarginSettings(0.05, 0.01))
    ref, = [s for s in plan.specs() if s["algorithm"] == "monolithic"]
    assert ref["step_size"] == ref["controller_period"] == 1e-4
    row = run_one(ref)
    assert row["status"] == "ok" and row["stability_margin"] > 0
    results = run_reference(cosim_plant(_sim2(1e-4, 0.08)))
    task = 1e3 * np.hypot(results["x_d"] - results["x"], results["y_d"] - results["y"])
    assert row["max_task_error_mm"] == pytest.approx(float(task.max()), rel=1e-12)


def _rows(out):
    with (out / "runs.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_sweep_cli_with_controller_periods_and_reference(fmus, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["sweep", str(SIM2), "--step-sizes", "5e-5,1e-4,1.5e-4", "--controller-periods",
                 "1e-4", "--reference", "--stop-time", "0.08", "--margin-at", "0.05",
                 "--margin-window", "0.01", "--workers", "2", "--no-bisect",
                 "--output-dir", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "left out of the grid: step 0.00015 s with period 0.0001 s" in captured.err
    rows = _rows(out)
    grid = [r for r in rows if r["phase"] == "grid"]
    assert sorted((r["algorithm"], float(r["step_size"])) for r in grid) == [
        ("jacobi", 5e-5), ("jacobi", 1e-4), ("monolithic", 1e-4)]
    assert all(float(r["controller_period"]) == 1e-4 for r in rows)
    assert all(r["stability_margin"] and r["iterations"] == "" for r in grid)
    with (out / "max_stable_step.csv").open(newline="") as f:
        table = {r["configuration"]: r for r in csv.DictReader(f)}
    assert set(table) == {"jacobi/zoh, controller period 0.0001 s",
                          "monolithic/controller-period"}
    for r in table.values():
        assert {"max_stable_step", "threshold_max_stable_step"} <= set(r)
    assert (out / "margin_vs_step.png").stat().st_size > 5000
    # one controller period is no period axis: a figure against it would be one point
    assert not (out / "max_stable_step_vs_period.png").exists()


def test_reference_on_a_plant_the_reference_cannot_model_is_refused_before_any_run(
        fmus, tmp_path, capsys, monkeypatch):
    from robocosim.orchestrator.studies import sweep
    from test_ssp_standard import TAU1, system_copy

    monkeypatch.setattr(sweep, "make_client", lambda *a, **k: pytest.fail("cluster started"))
    geared = system_copy(tmp_path, lambda t: t.replace(
        TAU1, TAU1[:-2] + '><ssc:LinearTransformation factor="0.5"/></ssd:Connection>'))
    scenario = tmp_path / "geared.toml"
    scenario.write_text(SIM2.read_text().replace('"systems/motor_arm"', f'"{geared}"'))
    code = main(["sweep", str(scenario), "--step-sizes", "2e-4", "--stop-time", "0.1",
                 "--reference", "--output-dir", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "--reference: connection motor.tau1 -> arm.tau1" in err and "transformed" in err
    # without --reference the same sweep is fine: the co-simulation honours the gear
    assert sweep.check_plan(SweepPlan(scenario, [2e-4], stop_time=0.1),
                            load_scenario(scenario)) == []


def test_with_a_fixed_controller_period_only_its_divisors_are_steps(fmus):
    """Between a stable and an unstable step, a configuration with controller period T can
    only take T/m: the root and the bisection pick among those, never a step T refuses."""
    from robocosim.orchestrator.studies.sweep import _midpoint

    plan = SweepPlan(SIM2, [2e-5, 1e-4], controller_periods=[1e-4], stop_time=0.1)
    cfg = ("jacobi", "zoh", "", 1e-4, "{}")
    steps = plan.candidates(cfg, 2e-5, 1e-4)
    assert steps == pytest.approx([1e-4 / 4, 1e-4 / 3, 1e-4 / 2])
    assert _midpoint(plan, cfg, 2e-5, 1e-4) == pytest.approx(1e-4 / 2)  # nearest to 4.5e-5
    assert plan.candidates(cfg, 1e-4 / 3, 1e-4 / 2) == []  # adjacent: nothing between
    every_step = ("jacobi", "zoh", "", "", "{}")
    assert plan.candidates(every_step, 2e-5, 1e-4) is None  # any step: continuous
    spec = plan.spec_for(cfg, 1e-4 / 3, "root")
    assert spec["controller_period"] == 1e-4 and spec["step_size"] == pytest.approx(1e-4 / 3)


def test_ecco_kicked_branch_takes_the_unkicked_branchs_micro_steps(fmus):
    """ECCO adapts its micro steps to the power residual: a kick would change them, and the
    difference between the branches would then be the two step sequences', not the kick's
    growth. The margin records the unkicked branch's steps and replays them on the kicked one."""
    loop = M.CosimLoop(_sim2(2e-4, 0.05, "ecco", "zoh"))
    alg = loop.ex.algorithm
    try:
        for _ in range(50):
            loop.step()
        saved = loop.save()
        alg.record_steps()
        first = M._window(loop, 25)
        steps = alg.stop_steps()
        loop.restore(saved)
        alg.replay_steps(steps)
        loop.perturb(1e-8, np.maximum(np.abs(loop.outputs()), 1.0))
        kicked = M._window(loop, 25)
        left = list(alg.replaying)
        alg.stop_steps()
        loop.restore(saved)
        alg.record_steps()
        loop.perturb(1e-8, np.maximum(np.abs(loop.outputs()), 1.0))
        free = M._window(loop, 25)
        free_steps = alg.stop_steps()
        loop.release(saved)
    finally:
        loop.close()
    assert len(steps) > 25 and left == []  # several micro steps a period, every one replayed
    assert not np.array_equal(first, kicked)
    scale = np.maximum(np.abs(first), 1.0)
    replayed, unreplayed = (np.max(np.abs(b - first) / scale) for b in (kicked, free))
    assert free_steps != steps  # left to itself, the kicked branch steps otherwise ...
    assert replayed < 0.75 * unreplayed, (replayed, unreplayed)  # ... and drifts for that


def test_no_margin_leaves_the_threshold_verdict_alone(fmus, tmp_path, capsys):
    """--no-margin: no margin per run (the rows say why); the table's max_stable_step is
    then the verdict's (the thresholds'): the largest stable run below the unstable one,
    and limited_by names that run."""
    out = tmp_path / "out"
    code = main(["sweep", str(SIM2), "--step-sizes", "1e-4,3e-4", "--stop-time", "0.08",
                 "--no-margin", "--workers", "1", "--no-bisect", "--output-dir", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    rows = _rows(out)
    assert len(rows) == 2 and all(r["stability_margin"] == "" for r in rows)
    assert all(r["margin_error"].startswith("no margin asked for") for r in rows)
    with (out / "max_stable_step.csv").open(newline="") as f:
        (row,) = csv.DictReader(f)
    assert float(row["max_stable_step"]) == float(row["threshold_max_stable_step"]) == 1e-4
    assert row["limited_by"].startswith("the run at 0.0003 s: ")
