"""Power bonds and ECCO (issue 10 §3): the energy residual of each exchange, and the
adaptive communication step between controller samples (orchestrator/energy.py).

Independent truths: the residual recomputed from the recorded trajectories with
each scheme's held values; its first order in the step; libcosim's own
ecco_algorithm on the same plant with the same parameters; the monolithic
reference (studies/reference.py); plain Jacobi when ECCO never shortens a step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import SCENARIOS, import_optional
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.core.energy import EccoAlgorithm, EccoParams, EnergyMeter
from robocosim.orchestrator.core.observers import TimeSeriesRecorder
from robocosim.orchestrator.run.execution import Execution, run_scenario
from robocosim.orchestrator.studies.reference import run_reference
from robocosim.orchestrator.system.scenario import Scenario, load_scenario

SYSTEM = SCENARIOS / "systems" / "motor_arm"
BONDS = [["motor.tau1", "arm.qd1"], ["motor.tau2", "arm.qd2"]]
START = {"u1": 2.0, "u2": -1.0, "q1_start": 0.2, "q2_start": 1.0}
#: libcosimpy's README example, with tolerances for this plant's watts
LIBCOSIM_PARAMS = dict(safety_factor=0.8, initial_step=1e-4, min_step=1e-5, max_step=1e-2,
                       min_change_rate=0.2, max_change_rate=1.5, abs_tolerance=1e-5,
                       rel_tolerance=1e-5, p_gain=0.2, i_gain=0.15)


def open_loop(stop=0.2, step=1e-4, **kw) -> Scenario:
    kw.setdefault("power_bonds", BONDS)
    return Scenario(path=None, system=SYSTEM, stop_time=stop, step_size=step,
                    start_values=dict(START), **kw)


def sim2(stop, period, **kw) -> Scenario:
    sc = load_scenario(SCENARIOS / "sim2_task_space.toml")
    return sc.copy(stop_time=stop, step_size=period, controller_period=period,
                   power_bonds=BONDS, **kw)


# -- the residual, for any algorithm -------------------------------------------------------
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_residual_equals_the_one_recomputed_from_the_recorded_trajectories(fmus, algorithm):
    """dE_k = (tau_held qd_arm(t_k+1) - tau_motor(t_k+1) qd_held) h, with Jacobi's held
    values (both from t_k) or Gauss-Seidel's (motor first: the arm holds tau(t_k+1))."""
    h = 1e-4
    sc = open_loop(step=h, algorithm=algorithm, output_variables=["motor.tau1", "motor.tau2"],
                   order=["motor", "arm"] if algorithm == "gauss-seidel" else None)
    result = run_scenario(sc, stepper="python")
    r, stats = result.results, result.algorithm_stats
    total = net = delivered = 0.0
    for k in (1, 2):
        tau, qd = r[f"motor.tau{k}"], r[f"qd{k}"]
        tau_held = tau[:-1] if algorithm == "jacobi" else tau[1:]
        received = tau_held * qd[1:]  # the arm: the torque it held, its own speed
        sent = tau[1:] * qd[:-1]  # the motor: its own torque, the speed it held
        total += np.sum(np.abs(received - sent)) * h
        net += np.sum(received - sent) * h
        delivered += np.sum(np.abs(sent)) * h
    assert stats["energy_exchanges"] == len(r) - 1 == 2000
    assert stats["energy_residual_J"] == pytest.approx(total, rel=1e-12)
    assert stats["energy_residual_net_J"] == pytest.approx(net, rel=1e-9)
    assert stats["energy_transferred_J"] == pytest.approx(delivered, rel=1e-12)
    assert stats["energy_residual_relative"] == pytest.approx(total / delivered, rel=1e-12)
    assert total > 1e-4 and delivered > 0.1  # the bond really carried power


def test_residual_is_first_order_in_the_step(fmus):
    """Zero-order hold: the power residual of a step is O(h), its energy O(h^2), the run's
    sum O(h): halving the step halves it (observed order 1 within 0.1)."""
    totals = [run_scenario(open_loop(stop=0.2, step=h)).algorithm_stats["energy_residual_J"]
              for h in (4e-4, 2e-4, 1e-4)]
    orders = [math.log2(a / b) for a, b in zip(totals, totals[1:])]
    assert all(abs(p - 1.0) < 0.1 for p in orders), (totals, orders)


def test_native_and_python_steppers_meter_the_same_residual(fmus):
    """Simulation 2 samples every step: the compiled controller loop (rcloop.c) meters the
    steps it runs itself, the Python loop those around its hand-overs (the recorder's
    flushes every 1000 steps); the totals equal the Python stepper's to the last bit, and
    every step is metered once."""
    from conftest import _missing_native_stepper

    if _missing_native_stepper():
        pytest.skip(_missing_native_stepper())
    runs = {s: run_scenario(sim2(0.25, 1e-4), stepper=s) for s in ("python", "native")}
    assert runs["native"].stepper == "native"
    a, b = (runs[s].algorithm_stats for s in ("python", "native"))
    assert a == b and a["energy_residual_J"] > 0 and a["energy_exchanges"] == 2500


def test_the_native_stepper_meters_every_step_between_samples(fmus):
    """Open loop, where the native stepper would run stretches in C: the meter sees every
    step (it comes back after each one), the same residual as the Python stepper's."""
    from conftest import _missing_native_stepper

    if _missing_native_stepper():
        pytest.skip(_missing_native_stepper())
    native = run_scenario(open_loop(stop=0.01), stepper="native")
    python = run_scenario(open_loop(stop=0.01), stepper="python")
    assert native.stepper == "native" and run_scenario(open_loop(stop=0.01)).stepper == "native"
    assert native.algorithm_stats == python.algorithm_stats
    assert native.algorithm_stats["energy_exchanges"] == 100


def test_without_power_bonds_no_residual_is_claimed(fmus):
    stats = run_scenario(open_loop(stop=0.01, power_bonds=[])).algorithm_stats
    assert "energy_residual_J" not in stats


# -- ECCO ----------------------------------------------------------------------------------
def test_ecco_that_never_shortens_a_step_is_jacobi_to_the_last_bit(fmus):
    """Micro steps of at most the step, a tolerance no residual reaches: one micro step per
    communication step, the same exchanges as Jacobi."""
    jacobi = run_scenario(sim2(0.02, 1e-4), stepper="python")
    ecco = run_scenario(sim2(0.02, 1e-4, algorithm="ecco", ecco={"ecco_abs_tolerance": 1e6}))
    assert ecco.algorithm_stats["micro_steps"] == 1.0
    for name in ("x", "y", "i1", "i2", "u1", "u2"):
        assert np.array_equal(jacobi.results[name], ecco.results[name]), name
    assert ecco.algorithm_stats["energy_residual_J"] == pytest.approx(
        jacobi.algorithm_stats["energy_residual_J"], rel=1e-12)


def test_controller_samples_at_its_period_exactly(fmus, monkeypatch):
    """Micro steps tile each controller period [t_k, t_k + T] without crossing t_k + T, each
    within [min_step, max_step]; the recorded points (the samples) are t0 + k T."""
    monkeypatch.setattr(EccoAlgorithm, "keep_step_log", True)
    period = 2e-4
    ex = Execution(sim2(0.02, period, algorithm="ecco"), [TimeSeriesRecorder()])
    result = ex.run()
    log = np.array(ex.algorithm.step_log)
    p = ex.algorithm.params
    assert result.completed and len(log) > 2 * result.steps  # it did adapt
    assert np.all(log[:, 1] <= p.max_step * (1 + 1e-12))
    assert np.all(log[:, 1] >= p.min_step * (1 - 1e-12))
    sample = np.floor(log[:, 0] / period + 1e-9)  # the period each micro step lies in
    ends = log[:, 0] + log[:, 1]
    assert np.all(ends <= (sample + 1) * period * (1 + 1e-12))  # never past the next sample
    per_period = np.bincount(sample.astype(int), weights=log[:, 1])
    assert np.allclose(per_period, period, rtol=1e-12, atol=0)
    assert np.array_equal(result.results["time"], np.arange(result.steps + 1) * period)


def test_ecco_is_stable_where_jacobi_is_not_and_follows_the_monolithic_loop(fmus):
    """At a 0.2 ms controller period Jacobi's current loop oscillates (the step table: its
    limit is 0.13 ms); ECCO's micro steps keep the loop where the monolithic reference with
    the same sampled controller is."""
    sc = sim2(0.25, 2e-4)
    ref = run_reference(sc)
    jacobi = run_scenario(sc)
    ecco = run_scenario(sc.copy(algorithm="ecco"))

    def late_current_error(r):
        late = r["time"] >= 0.05
        return np.max(np.hypot(r["i1"] - r["i1_d"], r["i2"] - r["i2_d"])[late])

    assert late_current_error(ref) < 0.05
    assert late_current_error(jacobi.results) > 1.0
    assert abs(late_current_error(ecco.results) - late_current_error(ref)) < 2e-3
    e = np.hypot(ecco.results["x"] - ref["x"], ecco.results["y"] - ref["y"])
    assert np.max(e) < 1e-5  # m: 0.01 mm, the co-simulation's own error
    assert (ecco.algorithm_stats["energy_residual_J"]
            < 1e-2 * jacobi.algorithm_stats["energy_residual_J"])


def test_ecco_accuracy_per_step_against_fixed_step_jacobi(fmus):
    """What ECCO buys on the open-loop plant, honestly: its error against the monolithic
    reference is that of fixed-step Jacobi with about as many steps (within 25 %): the
    residual is spread evenly over this run, so there is nothing to concentrate the steps
    on. The gain is in the closed loop (the test above)."""
    stop, h_out = 0.5, 0.01
    ref = run_reference(open_loop(stop=stop, step=h_out))

    def error(results):
        idx = np.searchsorted(results["time"], ref["time"] - 1e-12)
        return max(np.max(np.abs(results[q][idx] - ref[q])) for q in ("q1", "q2"))

    ecco = run_scenario(open_loop(stop=stop, step=h_out, algorithm="ecco", ecco={
        "ecco_abs_tolerance": 1e-4, "ecco_rel_tolerance": 0.0, "ecco_min_step": 1e-6,
        "ecco_initial_step": 1e-4}))
    steps = ecco.algorithm_stats["micro_steps_total"]
    jacobi_h = stop / steps  # fixed-step Jacobi with as many steps
    jacobi = run_scenario(open_loop(stop=stop, step=h_out / round(h_out / jacobi_h)))
    ratio = error(ecco.results) / error(jacobi.results)
    assert 0.75 < ratio < 1.25, ratio
    assert error(ecco.results) < 2e-3  # rad: and it is accurate


def test_ecco_takes_libcosims_steps_on_the_same_plant(fmus):
    """libcosimpy exposes libcosim's ecco_algorithm (CosimAlgorithm.create_ecco_algorithm,
    add_power_bond): the motor and arm FMUs, open loop, the same parameters. Both take the
    same micro steps (libcosim rounds each to a nanosecond) and reach the same state."""
    algo_module = import_optional("libcosimpy.CosimAlgorithm")
    if not hasattr(algo_module.CosimAlgorithm, "create_ecco_algorithm"):
        pytest.skip("this libcosimpy has no CosimAlgorithm.create_ecco_algorithm (>= 0.0.6)")
    theirs_t, theirs = _libcosim_ecco(fmus, algo_module, stop=0.1)
    end = theirs_t[-1]  # libcosim stops on its last step before 0.1 s: we stop there too

    EccoAlgorithm.keep_step_log = True
    try:
        sc = open_loop(stop=end, step=end, algorithm="ecco",
                       ecco={f"ecco_{k}": v for k, v in LIBCOSIM_PARAMS.items()})
        ex = Execution(sc, [TimeSeriesRecorder()])
        ours = ex.run()
    finally:
        EccoAlgorithm.keep_step_log = False
    our_steps = np.array(ex.algorithm.step_log)[:, 1]
    their_steps = np.diff(theirs_t)
    assert len(their_steps) == len(our_steps) > 1000
    # libcosim truncates each step to whole nanoseconds (cosim::duration): its time drifts
    # by about 4 us over these 1657 steps, and the steps with it (the first four are equal,
    # then they differ by 2e-6 and at most 2e-3); our last step takes the rest
    rel = np.abs(our_steps - their_steps)[:-1] / their_steps[:-1]
    assert np.all(rel[:4] < 1e-12) and np.median(rel) < 1e-4 and np.max(rel) < 3e-3
    assert np.ptp(their_steps) > 1e-4  # the step did adapt: 0.1 ms to 0.3 ms and back
    for name, values in theirs.items():
        assert ours.results[name][-1] == pytest.approx(values[-1], rel=1e-5, abs=1e-9), name


def _libcosim_ecco(fmus, algo_module, stop):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    p = LIBCOSIM_PARAMS
    params = algo_module.EccoParams(
        safety_factor=p["safety_factor"], step_size=p["initial_step"],
        min_step_size=p["min_step"], max_step_size=p["max_step"],
        min_change_rate=p["min_change_rate"], max_change_rate=p["max_change_rate"],
        abs_tolerance=p["abs_tolerance"], rel_tolerance=p["rel_tolerance"],
        p_gain=p["p_gain"], i_gain=p["i_gain"])
    algo = algo_module.CosimAlgorithm.create_ecco_algorithm(params)
    ex = CosimExecution.from_algorithm(algo)
    m = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmus["Motor"]), instance_name="motor"))
    a = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmus["TwoLinkArm"]),
                                           instance_name="arm"))
    refs = {i: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for i in (m, a)}
    observer = CosimObserver.create_time_series(buffer_size=100_000)
    ex.add_observer(observer)
    for k in (1, 2):  # the SSD's connections, and each (tau, qd) pair a power bond
        assert ex.connect_real_variables(m, refs[m][f"tau{k}"], a, refs[a][f"tau{k}"]) >= 0
        assert ex.connect_real_variables(a, refs[a][f"qd{k}"], m, refs[m][f"qd{k}"]) >= 0
        assert algo.add_power_bond(m, refs[m][f"tau{k}"], refs[m][f"qd{k}"],
                                   a, refs[a][f"qd{k}"], refs[a][f"tau{k}"]) == 0
    watched = [(i, f"{s}{k}") for i in (m, a) for s in ("tau", "qd") for k in (1, 2)]
    watched += [(a, "q1"), (a, "q2"), (m, "i1")]
    for i, v in watched:  # libcosim reads the bonds' inputs only when they are exposed
        observer.start_time_series(i, refs[i][v], CosimVariableType.REAL)
    for (i, v), value in zip(((m, "u1"), (m, "u2"), (a, "q1_start"), (a, "q2_start")),
                             (START["u1"], START["u2"], START["q1_start"],
                              START["q2_start"])):
        ex.real_initial_value(i, refs[i][v], value)
    ex.real_time_simulation_enabled(False)
    assert ex.simulate_until(int(round(stop * 1e9)))
    out = {}
    for name, (i, v) in {"q1": (a, "q1"), "q2": (a, "q2"), "qd1": (a, "qd1"),
                         "i1": (m, "i1")}.items():
        times, _steps, values = observer.time_series_real_samples(
            i, refs[i][v], from_step=0, sample_count=100_000)
        out[name] = np.array(values)
        t = np.array(times) * 1e-9
    ex.stop()
    return t, out


def test_ecco_state_save_and_restore_repeats_the_same_steps():
    """The step controller's memory is all of ECCO's state between steps: restored, the same
    residuals give the same micro steps (for a perturbation study that branches a run)."""

    class Bus:
        ports, transfers = {}, {}

    power = [0.0]

    def residual_meter(h):  # a residual that grows with time, as from a fake bond
        power[0] += 1.0
        return [power[0] * 1e-3]

    alg = EccoAlgorithm(Bus(), [], EccoParams.resolve({"ecco_abs_tolerance": 1e-9}, 1e-3))
    alg.meter.exchange = residual_meter
    alg.keep_step_log, alg.step_log = True, []
    alg.step(0.0, 1e-3)
    alg.step(1e-3, 1e-3)  # the controller adapts from its second micro step on
    saved, saved_power, n = alg.save_state(), power[0], len(alg.step_log)
    alg.step(2e-3, 1e-3)
    first = alg.step_log[n:]
    alg.restore_state(saved)
    power[0] = saved_power
    alg.step(2e-3, 1e-3)
    assert alg.step_log[len(alg.step_log) - len(first):] == first and len(first) > 1
    assert alg.stats()["micro_steps_total"] == n + len(first)


def test_meter_reads_each_bond_in_si_units():
    """A bond side in rpm and mN.m (a vendor's) is converted to SI before the products."""
    from robocosim.orchestrator.core.energy import Bond, _Side

    rpm, mnm = 2 * math.pi / 60, 1e-3
    buf = {"e_out": [2000.0], "f_in": [60.0], "e_in": [2.0], "f_out": [2 * math.pi]}
    bond = Bond("x", _Side(buf["e_out"], 0, mnm, 0.0, "motor.tau1"),
                _Side(buf["f_in"], 0, rpm, 0.0, "motor.qd1"),
                _Side(buf["e_in"], 0, 1.0, 0.0, "arm.tau1"),
                _Side(buf["f_out"], 0, 1.0, 0.0, "arm.qd1"))
    meter = EnergyMeter([bond])
    assert list(meter.exchange(0.5)) == [pytest.approx(0.0, abs=1e-12)]  # 2 N.m x 2 pi rad/s both
    assert meter.stats()["energy_transferred_J"] == pytest.approx(2 * 2 * math.pi * 0.5)


# -- mistakes ------------------------------------------------------------------------------
def _scenario(tmp_path, simulation: str) -> str:
    path = tmp_path / "s.toml"
    path.write_text(f'name = "s"\nsystem = "{SYSTEM}"\n[simulation]\nstop_time = 0.01\n'
                    f'step_size = 1e-4\n{simulation}\n')
    return str(path)


@pytest.mark.parametrize("simulation, extra, words", [
    ('algorithm = "ecco"', [], "algorithm 'ecco' steers its step by the energy residual of "
                               "power bonds: set [simulation] power_bonds"),
    ('power_bonds = [["motor.i1", "arm.qd1"]]', [], "power bond [\"motor.i1\", \"arm.qd1\"]: "
                                                    "motor.i1 is connected to no input of 'arm'"),
    ('power_bonds = [["motr.tau1", "arm.qd1"]]', [], "no component 'motr'"),
    ('power_bonds = [["motor.tau1"]]', [], "power_bonds entry ['motor.tau1'] must be two "
                                           "outputs"),
    ('power_bonds = [["motor.tau1", "motor.i1"]]', [], "both outputs are on 'motor'"),
    ('power_bonds = [["motor.tau1", "arm.qd1"]]\necco_abs_tolerance = 1e-6', [],
     "ecco_abs_tolerance set, but the algorithm is 'jacobi'"),
    ('algorithm = "ecco"\npower_bonds = [["motor.tau1", "arm.qd1"]]\necco_safety_factor = 1.5',
     [], "ecco_safety_factor = 1.5: safety factor"),
    ('algorithm = "ecco"\npower_bonds = [["motor.tau1", "arm.qd1"]]\necco_min_step = 1e-3',
     [], "ecco_min_step = 0.001 s is longer than"),
    ('algorithm = "ecco"\npower_bonds = [["motor.tau1", "arm.qd1"]]\necco_max_step = 1e-3',
     [], "ecco_max_step = 0.001 s is longer than the communication step"),
    ('algorithm = "ecco"\npower_bonds = [["motor.tau1", "arm.qd1"]]\necco_min_step = 1e-6',
     ["--algorithm", "jacobi"], "ecco_min_step set, but the algorithm is 'jacobi'"),
    ('power_bonds = [["motor.tau1", "arm.qd1"]]\necco_p_gain = true', [],
     "'simulation.ecco_p_gain' must be int or float"),
    ('power_bonds = [["motor.tau1", "arm.qd1"]]', ["--algorithm", "ecco", "--stepper", "native"],
     "the native stepper does not run algorithm 'ecco'"),
])
def test_a_mistake_is_refused_in_one_line(fmus, tmp_path, capsys, simulation, extra, words):
    code = main(["run", _scenario(tmp_path, simulation), "--no-plots", "--output-dir",
                 str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("robocosim: error: "), err
    assert words in err[0], err[0]


def test_cli_runs_ecco_and_writes_its_stats(fmus, tmp_path, capsys):
    import json

    sc = _scenario(tmp_path, 'power_bonds = [["motor.tau1", "arm.qd1"], ["motor.tau2", '
                             '"arm.qd2"]]')
    out = tmp_path / "out"
    assert main(["run", sc, "--algorithm", "ecco", "--no-plots", "--output-dir", str(out),
                 "--set", "u1=2"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["micro_steps"] >= 1 and metrics["energy_residual_J"] > 0
    assert metrics["steps"] == 100
    run = json.loads((out / "run.json").read_text())  # what ran: the defaults filled in
    assert run["algorithm"] == "ecco" and run["power_bonds"][1] == ["motor.tau2", "arm.qd2"]
    assert run["ecco"]["min_step"] == pytest.approx(1e-6) and run["ecco"]["max_step"] == 1e-4


def test_the_compiled_loop_meters_a_run_without_a_recorder(fmus):
    """No recorder (a script's Execution with no observers): the C loop runs the whole run
    in one call and meters every step, as the Python stepper does."""
    from conftest import _missing_native_stepper


    if _missing_native_stepper():
        pytest.skip(_missing_native_stepper())
    runs = {s: Execution(sim2(0.05, 1e-4), stepper=s).run() for s in ("python", "native")}
    a, b = (runs[s].algorithm_stats for s in ("python", "native"))
    assert runs["native"].stepper == "native"
    assert a == b and a["energy_exchanges"] == 500
