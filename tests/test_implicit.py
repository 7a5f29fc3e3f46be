"""Implicit coupling (orchestrator/implicit.py) against independent truth: the monolithic
reference (studies/reference.py), the plain Jacobi and Gauss-Seidel algorithms it reduces
to with one iteration, and the order of the hold it iterates."""

import json
import math

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.outputs.metrics import MetricsAccumulator, compute_metrics
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.studies.reference import cosim_error_mm, run_reference
from robocosim.orchestrator.studies.sweep import Stability
from robocosim.orchestrator.system.scenario import load_scenario

SIM2 = SCENARIOS / "sim2_task_space.toml"


def sim2(h=1e-4, stop=0.05, algorithm="implicit", **implicit):
    """Simulation 2 at step h (the controller sampling at every step)."""
    return load_scenario(SIM2).copy(step_size=h, controller_period=h, stop_time=stop,
                                    algorithm=algorithm, implicit=implicit)


def run(sc):
    result = run_scenario(sc, logging_on=False, stepper="python")
    return result, compute_metrics(result)


def stable(metrics) -> bool:
    """The sweep's criterion (studies/sweep.py Stability), as `robocosim sweep` judges."""
    return Stability()(dict(metrics, status="ok" if metrics["completed"] else "failed"))


def reference_metrics(ref):
    acc = MetricsAccumulator(ref.dtype.names, ref["time"][0], ref["time"][-1])
    acc.add(ref)
    return acc.metrics()


# -- one iteration is the explicit scheme -------------------------------------------------

@pytest.mark.parametrize("inner, explicit", [("jacobi", "jacobi"),
                                             ("gauss-seidel", "gauss-seidel")])
def test_one_iteration_accepted_is_the_explicit_algorithm_and_is_counted(fmus, inner, explicit):
    """From the value at t_k as first guess, one iteration held at the end is exactly plain
    Jacobi (or Gauss-Seidel); each step is counted as accepted without converging."""
    plain, _ = run(sim2(stop=0.05, algorithm=explicit))
    once, m = run(sim2(stop=0.05, implicit_max_iterations=1, implicit_inner=inner,
                       implicit_hold="end", implicit_nonconvergence="accept",
                       implicit_first_guess="start"))
    assert once.completed and plain.results.dtype == once.results.dtype
    for name in plain.results.dtype.names:
        assert np.array_equal(plain.results[name], once.results[name]), name
    assert m["iterations"] == 1 and m["max_iterations"] == 1
    assert 0.9 * m["steps"] <= m["nonconverged_steps"] <= m["steps"]  # a signal moves > 1e-6


def test_a_step_that_does_not_converge_stops_the_run_saying_where(fmus):
    result, m = run(sim2(stop=0.05, implicit_max_iterations=1))
    assert not result.completed and m["steps"] == 0 and len(result.results) == 1  # t0 kept
    assert result.stop_reason.startswith("implicit coupling did not converge at t = 0 s: "
                                         "after 1 iteration the coupled signal ")
    assert "tolerance 1e-06" in result.stop_reason and "implicit_max_iterations" in \
        result.stop_reason


def test_the_order_of_the_inner_gauss_seidel_changes_the_path_not_the_coupling(fmus):
    (a, ma), (b, mb) = (run(sim2(implicit_tolerance=1e-9).copy(order=order))
                        for order in (["motor", "arm"], ["arm", "motor"]))
    assert ma["nonconverged_steps"] == mb["nonconverged_steps"] == 0
    assert 1e3 * np.max(np.hypot(a.results["x"] - b.results["x"],
                                 a.results["y"] - b.results["y"])) < 1e-6  # mm


def test_the_extrapolated_first_guess_saves_iterations_not_accuracy(fmus):
    (a, ma), (b, mb) = (run(sim2(stop=0.2, implicit_first_guess=g))
                        for g in ("extrapolate", "start"))
    assert ma["iterations"] < 0.7 * mb["iterations"]  # at the default tolerance, 1e-6
    assert 1e3 * np.max(np.hypot(a.results["x"] - b.results["x"],
                                 a.results["y"] - b.results["y"])) < 1e-5  # mm, of 1.4e-4


# -- convergence to the monolithic reference --------------------------------------------------

TOLERANCES = (1e-1, 1e-2, 1e-4, 1e-6, 1e-8)


@pytest.fixture(scope="module")
def tolerance_study(fmus):
    """Simulation 2 over 50 ms at 0.1 ms: error against the monolithic reference [mm] and
    iterations per step, for Jacobi, Gauss-Seidel and implicit at each tolerance."""
    ref = run_reference(sim2(algorithm="jacobi"))
    study = {}
    for alg in ("jacobi", "gauss-seidel"):
        result, _ = run(sim2(algorithm=alg))
        study[alg] = cosim_error_mm(result.results, ref)
    for inner in ("jacobi", "gauss-seidel"):
        for tol in TOLERANCES:
            result, m = run(sim2(implicit_tolerance=tol, implicit_inner=inner))
            assert result.completed and m["nonconverged_steps"] == 0
            study[inner, tol] = (cosim_error_mm(result.results, ref), m["iterations"],
                                 m["max_iterations"], result.results)
    return study


def test_error_against_the_monolithic_reference_falls_with_the_tolerance_to_a_floor(
        tolerance_study):
    s = tolerance_study
    errors = [s["jacobi", tol][0] for tol in TOLERANCES]  # inner Jacobi: slowest to converge
    assert errors[0] > errors[1] > errors[2]
    floor = errors[-1]
    assert abs(errors[3] - floor) <= 0.01 * floor  # 1e-6 and 1e-8 agree: the step's floor
    assert floor < s["jacobi"] / 10 and floor < s["gauss-seidel"] / 10


def test_inner_jacobi_and_gauss_seidel_converge_to_the_same_coupling(tolerance_study):
    a, b = (tolerance_study[inner, 1e-8][3] for inner in ("jacobi", "gauss-seidel"))
    assert 1e3 * np.max(np.hypot(a["x"] - b["x"], a["y"] - b["y"])) < 1e-6  # mm
    assert tolerance_study["gauss-seidel", 1e-8][0] == pytest.approx(
        tolerance_study["jacobi", 1e-8][0], rel=1e-3)


@pytest.mark.parametrize("inner", ["jacobi", "gauss-seidel"])
def test_iterations_are_reported_and_grow_as_the_tolerance_tightens(tolerance_study, inner):
    means = [tolerance_study[inner, tol][1] for tol in TOLERANCES]
    assert all(a <= b for a, b in zip(means, means[1:])) and means[-1] >= means[0] + 1
    assert means[0] >= 1
    for tol in TOLERANCES:
        _err, mean, most, _r = tolerance_study[inner, tol]
        assert isinstance(most, int) and math.ceil(mean) <= most <= 20
    # inner Gauss-Seidel contracts faster: fewer iterations for the same tolerance
    if inner == "gauss-seidel":
        assert means[-1] < tolerance_study["jacobi", 1e-8][1]


@pytest.mark.parametrize("hold, order", [("mean", 2), ("end", 1)])
def test_the_floor_falls_with_the_step_as_the_order_of_the_hold(fmus, hold, order):
    """Halving the step divides the converged error by 2^order: the mean of both ends held
    is trapezoidal (second order), the end value backward-Euler-like (first order)."""
    errors = []
    for h in (1e-4, 5e-5):
        sc = sim2(h=h, implicit_hold=hold, implicit_tolerance=1e-9)
        result, _ = run(sc)
        errors.append(cosim_error_mm(result.results, run_reference(sc)))
    assert errors[0] / errors[1] == pytest.approx(2 ** order, rel=0.1)


def test_stable_and_on_the_reference_where_jacobi_and_gauss_seidel_are_not(fmus):
    """At 0.245 ms (about 0.98 of the monolithic sampled-controller limit) the controller
    itself is still stable; Jacobi and Gauss-Seidel break the sweep's current bound, the
    implicit coupling follows the monolithic reference."""
    h, stop = 2.45e-4, 2800 * 2.45e-4  # the current loop's hardest stretch: 0.4 s to 0.6 s
    ref = run_reference(sim2(h, stop))
    mono = reference_metrics(ref)
    assert stable(dict(mono, completed=True))
    runs = {alg: run(sim2(h, stop, algorithm=alg))
            for alg in ("jacobi", "gauss-seidel", "implicit")}
    assert not stable(runs["jacobi"][1]) and not stable(runs["gauss-seidel"][1])
    result, m = runs["implicit"]
    assert stable(m) and m["nonconverged_steps"] == 0
    late = "max_current_error_after_50ms_A"
    assert m[late] == pytest.approx(mono[late], rel=0.25)
    assert runs["gauss-seidel"][1][late] > 3 * mono[late]
    assert m["max_voltage_V"] == pytest.approx(mono["max_voltage_V"], rel=0.02)
    gs_error = cosim_error_mm(runs["gauss-seidel"][0].results, ref)
    assert cosim_error_mm(result.results, ref) < gs_error / 10


def test_an_fmu_that_does_not_restore_its_state_stops_the_run_at_the_first_step(
        fmus, monkeypatch):
    from robocosim.orchestrator.core.slave import Fmi2Slave

    real = Fmi2Slave.set_state
    monkeypatch.setattr(Fmi2Slave, "set_state",  # the motor keeps what it has: part restored
                        lambda self, s: None if self.name == "motor" else real(self, s))
    result, m = run(sim2(stop=0.01))
    assert not result.completed and m["steps"] == 0
    assert result.stop_reason.startswith("motor: the first step done again from its saved "
                                         "state (fmi2SetFMUstate) gave other outputs (")
    assert "does not restore its whole state" in result.stop_reason


# -- the algorithm's own state, for branching a run ------------------------------------------

def test_save_and_restore_state_branch_a_run_exactly(fmus):
    from robocosim.orchestrator.run.execution import Execution

    sc = sim2(stop=0.01)
    ex = Execution(sc, logging_on=False, stepper="python")
    ex._instantiate()
    ex._initialize()
    alg, h = ex.algorithm, sc.step_size
    try:
        for k in range(20):
            alg.step(k * h, h)
        fmu_states = [p.slave.get_state() for p in alg.ports]
        saved, outputs = alg.save_state(), [list(p.out_buf) for p in alg.ports]

        def branch():
            for k in range(20, 40):
                alg.step(k * h, h)
            return [list(p.out_buf) for p in alg.ports], alg.stats()

        first = branch()
        for p, s, out in zip(alg.ports, fmu_states, outputs):
            p.slave.set_state(s)
            p.out_buf[:] = out
        alg.restore_state(saved)
        assert branch() == first and first[1]["iterations"] > 1
    finally:
        for p, s in zip(alg.ports, fmu_states):
            p.slave.free_state(s)
        ex._terminate()
        ex._free()


# -- the command line: metrics, run.json, mistakes --------------------------------------------

def test_cli_run_reports_iterations_and_the_options_in_force(fmus, tmp_path):
    out = tmp_path / "o"
    assert main(["run", str(SIM2), "--algorithm", "implicit", "--stop-time", "0.02",
                 "--output-dir", str(out), "--no-plots"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["iterations"] > 1 and metrics["max_iterations"] >= 2
    assert metrics["nonconverged_steps"] == 0 and metrics["steps"] == 200
    run_json = json.loads((out / "run.json").read_text())
    assert run_json["algorithm"] == "implicit" and run_json["stepper"] == "python"
    assert run_json["algorithm_options"] == {
        "implicit_tolerance": 1e-6, "implicit_max_iterations": 20,
        "implicit_inner": "gauss-seidel", "implicit_hold": "mean",
        "implicit_nonconvergence": "fail", "implicit_first_guess": "extrapolate"}


def _scenario(tmp_path, simulation: str, base=SIM2) -> str:
    """sim2 (or `base`) with lines added to [simulation], its paths made absolute."""
    text = base.read_text().replace('system = "systems/motor_arm"',
                                    f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
    text = text.replace('algorithm = "jacobi"\n', simulation + "\n")
    text = text.replace('"../fmus/build/', f'"{SCENARIOS.parent / "fmus" / "build"}/')
    path = tmp_path / "s.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("simulation, message", [
    ('algorithm = "implicit"\nimplicit_tolerance = 0',
     "s.toml: implicit_tolerance = 0 must be at least 1e-14 and below 1"),
    ('algorithm = "implicit"\nimplicit_tolerance = 1.5', "implicit_tolerance = 1.5 must be"),
    ('algorithm = "implicit"\nimplicit_tolerance = "1e-6"',
     "s.toml, line 10: 'simulation.implicit_tolerance' must be int or float, got str"),
    ('algorithm = "implicit"\nimplicit_max_iterations = 0',
     "s.toml: implicit_max_iterations = 0 must be 1 to 1000"),
    ('algorithm = "implicit"\nimplicit_inner = "gauss_seidel"',
     "s.toml: implicit_inner = 'gauss_seidel' is not one of jacobi, gauss-seidel "
     "\\(close: gauss-seidel\\)"),
    ('algorithm = "implicit"\nimplicit_hold = "start"', "implicit_hold = 'start' is not one "
                                                        "of end, mean"),
    ('algorithm = "implicit"\nimplicit_nonconvergence = "ignore"',
     "implicit_nonconvergence = 'ignore' is not one of fail, accept"),
    ('algorithm = "implicit"\nimplicit_first_guess = "zero"',
     "implicit_first_guess = 'zero' is not one of extrapolate, start"),
    ('algorithm = "implicit"\nimplicit_inner = "jacobi"\norder = ["motor", "arm"]',
     "order = \\['motor', 'arm'\\] is for gauss-seidel; the implicit algorithm steps every "
     "instance at once"),
    ('algorithm = "implicit"\nimplicit_tolerence = 1e-6',
     "s.toml, line 10: unknown key 'simulation.implicit_tolerence'"),
    ('algorithm = "jacobi"\nimplicit_tolerance = 1e-6',
     "s.toml, line 10: implicit_tolerance is for algorithm = \"implicit\", and the "
     "scenario's algorithm is 'jacobi'"),
])
def test_implicit_mistakes_are_refused_in_one_line(fmus, tmp_path, capsys, simulation, message):
    import re

    code = main(["run", _scenario(tmp_path, simulation), "--stop-time", "0.01",
                 "--output-dir", str(tmp_path / "out"), "--no-plots"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("robocosim: error: ")
    assert re.search(message, err[0]), err[0]
    assert not (tmp_path / "out").exists()  # refused before the run: no folder left


def test_the_native_stepper_is_refused_by_name(fmus, tmp_path, capsys):
    code = main(["run", str(SIM2), "--algorithm", "implicit", "--stepper", "native",
                 "--stop-time", "0.01", "--output-dir", str(tmp_path / "o"), "--no-plots"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "the native stepper does not run algorithm 'implicit'; use --stepper python" \
        in err[0]


def test_an_fmu_without_state_get_and_set_is_refused_before_the_run(vendor_fmu, tmp_path,
                                                                    capsys):
    scenario = _scenario(tmp_path, 'algorithm = "implicit"',
                         base=SCENARIOS / "sim2_vendor_motor.toml")
    code = main(["run", scenario, "--stop-time", "0.01", "--output-dir", str(tmp_path / "o"),
                 "--no-plots"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "canGetAndSetFMUstate is false, but algorithm 'implicit' repeats each step from " \
           "saved FMU states" in err[0]
    assert not (tmp_path / "o").exists()
    assert main(["check", scenario]) >= 1  # `check` lists the same problem
    assert "algorithm 'implicit' repeats each step" in capsys.readouterr().out


def test_a_run_that_does_not_converge_exits_1_with_where_and_why(fmus, tmp_path, capsys):
    scenario = _scenario(tmp_path, 'algorithm = "implicit"\nimplicit_max_iterations = 1')
    out = tmp_path / "o"
    assert main(["run", scenario, "--stop-time", "0.01", "--output-dir", str(out),
                 "--no-plots"]) == 1
    assert "implicit coupling did not converge at t = 0 s" in capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and metrics["nonconverged_steps"] == 0
    assert "did not converge" in metrics["stop_reason"]


def test_the_controller_fmu_is_not_iterated(fmus, tmp_path, capsys):
    """A sampled controller FMU samples at t_k: iterating its inputs would feed it a guess of
    t_k+1 (non-causal). Refused by name; gauss-seidel with the controller first is the way."""
    code = main(["run", str(SCENARIOS / "sim2_closed_loop.toml"), "--algorithm", "implicit",
                 "--stop-time", "0.01", "--no-plots", "--output-dir", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "inputs of 'controller' (Controller.fmu), a sampled component" in err
    assert "u1" in err and "gauss-seidel with it first" in err


def test_a_vendors_sampled_fmu_is_not_iterated_either(fmus, tmp_path, capsys):
    """Any FMU that declares a discrete Real output (sampled, held between samples) is
    refused by name, not only robocosim's controller: a zero-order-hold gain built here
    with pythonfmu, its own names, closing a current loop on the motor. Gauss-Seidel runs
    the same system."""
    from conftest import ROOT, build_pythonfmu, write_ssd

    gain = build_pythonfmu(ROOT / "tests" / "fmu_sources" / "HeldGain.py", tmp_path,
                           handle_state=True)
    ssd = write_ssd(tmp_path / "held.ssd", {"motor": fmus["Motor"], "hold": gain},
                    [("hold.y", "motor.u1"), ("motor.i1", "hold.x")])
    args = ["run", str(ssd), "--stop-time", "0.01", "--step-size", "1e-4", "--no-plots"]
    code = main([*args, "--algorithm", "implicit", "--output-dir", str(tmp_path / "i")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "inputs of 'hold' (HeldGain.fmu), a sampled component: its output(s) y" in err
    assert main([*args, "--algorithm", "gauss-seidel", "--output-dir", str(tmp_path / "g")]) == 0
