"""FMUs and SSP systems no one here wrote, run as FMI 2.0 and SSP 1.0 say (issue 18).

The FMUs are C sources written from the FMI 2.0 standard (tests/std_fmus.py), compiled
for the test; robocosim's results are compared row by row with fmpy's simulate_fmu, with
analytic solutions, and with a small master written here from the standard on fmpy's
FMU2Slave (Initialization Mode with connected inputs set from their sources, then
Jacobi steps), which shares no code with robocosim.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import std_fmus
from conftest import STEPPERS

H = 0.1


@pytest.fixture(scope="module")
def std(tmp_path_factory) -> dict[str, Path]:
    from robocosim.fmus.cfmu import CompileError

    try:
        return std_fmus.build(tmp_path_factory.mktemp("std_fmus"))
    except CompileError as err:
        if err.missing_compiler:
            pytest.skip(f"the test FMUs are C: {err}; install gcc (apt-get install gcc)")
        raise


def run(system: Path, stepper="python", algorithm=None, outputs=(), power_bonds=(),
        implicit=None):
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.system.scenario import scenario_from_system

    sc = scenario_from_system(system)
    sc.outputs, sc.power_bonds = list(outputs), [list(b) for b in power_bonds]
    if algorithm:
        sc.algorithm = algorithm
    if implicit:
        sc.implicit = dict(implicit)
    return run_scenario(sc, stepper=stepper)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "robocosim", *map(str, args)],
                          capture_output=True, text=True)


def reference(components: dict[str, Path], connections, values, stop: float, h: float):
    """A master written from FMI 2.0 on fmpy's FMU2Slave: start values, then (in
    Initialization Mode) every connected input set from its source until nothing changes,
    then Jacobi steps; rows of every Real output at t_k = k h."""
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmus, mds, dirs = {}, {}, []
    for name, path in components.items():
        md = read_model_description(path)
        folder = extract(path)
        dirs.append(folder)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmus[name], mds[name] = fmu, {v.name: v for v in md.modelVariables}
    for key, value in values.items():
        inst, var = key.split(".")
        v = mds[inst][var]
        setter = {"Real": fmus[inst].setReal, "Integer": fmus[inst].setInteger,
                  "Boolean": fmus[inst].setBoolean}[v.type]
        setter([v.valueReference], [value])

    def vr(inst, var):
        return mds[inst][var].valueReference

    def exchange():
        changed = False
        for (start, end, *lt) in connections:
            (si, sv), (ei, ev) = start.split("."), end.split(".")
            f, o = lt if lt else (1.0, 0.0)
            y = fmus[si].getReal([vr(si, sv)])[0] * f + o
            if fmus[ei].getReal([vr(ei, ev)])[0] != y:
                changed = True
            fmus[ei].setReal([vr(ei, ev)], [y])
        return changed

    for _ in range(100):  # a chain settles in as many sweeps as it is long
        if not exchange():
            break
    for fmu in fmus.values():
        fmu.exitInitializationMode()
    outputs = [(i, n) for i in components for n, v in mds[i].items()
               if v.causality == "output" and v.type == "Real"]

    def row(t):
        return [t] + [fmus[i].getReal([vr(i, n)])[0] for i, n in outputs]

    rows = [row(0.0)]
    n = int(round(stop / h))
    for k in range(n):
        inputs = []
        for (start, end, *lt) in connections:  # Jacobi: every input from the outputs at t_k
            (si, sv), (ei, ev) = start.split("."), end.split(".")
            f, o = lt if lt else (1.0, 0.0)
            inputs.append((ei, ev, fmus[si].getReal([vr(si, sv)])[0] * f + o))
        for ei, ev, y in inputs:
            fmus[ei].setReal([vr(ei, ev)], [y])
        for fmu in fmus.values():
            fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        rows.append(row((k + 1) * h))
    for fmu in fmus.values():
        fmu.terminate()
        fmu.freeInstance()
    for folder in dirs:
        shutil.rmtree(folder, ignore_errors=True)
    names = ["time"] + [f"{i}.{n}" for i, n in outputs]
    return np.array([tuple(r) for r in rows], dtype=[(c, float) for c in names])


def assert_same_rows(result, ref):
    assert result.results is not None and len(result.results) == len(ref)
    for name in ref.dtype.names:
        np.testing.assert_allclose(result.results[name], ref[name], rtol=1e-12, atol=1e-12,
                                   err_msg=name)


# -- 1. initialisation ------------------------------------------------------------------
@pytest.mark.parametrize("stepper", STEPPERS)
def test_a_chain_of_feedthrough_blocks_starts_consistent_as_the_reference_master(
        std, tmp_path, stepper):
    comps = {n: std["Feedthrough"] for n in "ABC"}
    links = [("A.r_out", "B.r_in"), ("B.r_out", "C.r_in", -4.0, -0.25)]
    values = {"A.r_in": 1.0}
    system = std_fmus.write_ssd(tmp_path / "chain", comps, links, stop=0.5, values=values)
    result = run(system, stepper, outputs=["*.r_out"])  # Real only: the native stepper's
    assert result.completed
    first = result.results[0]
    assert (first["B.r_out"], first["C.r_out"]) == (1.0, -4.25)  # not the start value 0
    assert_same_rows(result, reference(comps, links, values, 0.5, H))


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel", "implicit", "ecco"])
def test_every_algorithm_starts_a_loop_from_its_fixed_point_and_keeps_it(std, tmp_path,
                                                                        algorithm):
    """y_A = 0.5 y_B + 1, y_B = 0.5 y_A: 4/3 and 2/3 on every row, the first included."""
    comps = {"A": std["TorqueOut"], "B": std["SpeedOut"]}  # ecco wants a power bond
    links = [("A.r_out", "B.r_in"), ("B.r_out", "A.r_in")]
    system = std_fmus.write_ssd(tmp_path / "loop", comps, links, stop=0.3,
                                values={"A.k": 0.5, "A.c": 1.0, "B.k": 0.5})
    bonds = [("A.r_out", "B.r_out")] if algorithm == "ecco" else ()  # ecco steers by one
    # the mean hold is refused on an algebraic loop (its fixed point is not the loop's)
    hold = {"implicit_hold": "end"} if algorithm == "implicit" else None
    result = run(system, algorithm=algorithm, power_bonds=bonds, implicit=hold)
    assert result.completed, result.stop_reason
    np.testing.assert_allclose(result.results["A.r_out"], 4 / 3, rtol=1e-11)
    np.testing.assert_allclose(result.results["B.r_out"], 2 / 3, rtol=1e-11)


def test_a_state_driven_through_a_feedthrough_block_follows_its_exact_solution(std, tmp_path):
    """dx/dt = -a x + b u with u = 2 from t = 0 on: x = x_inf + (x0 - x_inf) e^(-a t)."""
    comps = {"src": std["Feedthrough"], "lin": std["LinearState"]}
    system = std_fmus.write_ssd(tmp_path / "lin", comps, [("src.r_out", "lin.u")], stop=1.0,
                                values={"src.r_in": 2.0})
    result = run(system)
    a, b, x0, u = 2.0, 1.0, 1.0, 2.0
    t = result.results["time"]
    exact = b * u / a + (x0 - b * u / a) * np.exp(-a * t)
    np.testing.assert_allclose(result.results["lin.x"], exact, rtol=1e-12, atol=1e-12)
    from fmpy import simulate_fmu  # and fmpy's own run of the state alone, row by row

    alone = simulate_fmu(str(std["LinearState"]), stop_time=1.0, output_interval=H,
                         start_values={"u": u})
    np.testing.assert_allclose(result.results["lin.x"], alone["x"], rtol=1e-12, atol=1e-12)


def test_an_algebraic_loop_settles_at_its_fixed_point_before_the_first_step(std, tmp_path):
    """y_A = 0.5 y_B + 1, y_B = 0.5 y_A: y_A = 4/3, y_B = 2/3."""
    comps = {"A": std["Feedthrough"], "B": std["Feedthrough"]}
    links = [("A.r_out", "B.r_in"), ("B.r_out", "A.r_in")]
    system = std_fmus.write_ssd(tmp_path / "loop", comps, links, stop=0.2,
                                values={"A.k": 0.5, "A.c": 1.0, "B.k": 0.5})
    result = run(system)
    first = result.results[0]
    assert math.isclose(first["A.r_out"], 4 / 3, rel_tol=1e-11)
    assert math.isclose(first["B.r_out"], 2 / 3, rel_tol=1e-11)


def test_an_algebraic_loop_that_does_not_settle_is_refused_naming_its_inputs(std, tmp_path):
    comps = {"A": std["Feedthrough"], "B": std["Feedthrough"]}
    links = [("A.r_out", "B.r_in"), ("B.r_out", "A.r_in")]
    system = std_fmus.write_ssd(tmp_path / "loop", comps, links, stop=0.2,
                                values={"A.k": 2.0, "A.c": 1.0, "B.k": 2.0})
    done = cli("run", system, "--no-plots", "--output-dir", tmp_path / "out")
    assert done.returncode == 2  # the system cannot start: refused before the first step
    assert "algebraic loop of direct feedthrough through A.r_in, B.r_in does not settle" \
        in done.stderr


def test_the_loop_order_follows_model_structure_not_connection_order(std, tmp_path):
    """The same chain written backwards in the SSD: still consistent at t0."""
    comps = {n: std["Feedthrough"] for n in "ABC"}
    links = [("B.r_out", "C.r_in"), ("A.r_out", "B.r_in")]
    system = std_fmus.write_ssd(tmp_path / "chain", comps, links, stop=0.1,
                                values={"A.r_in": 3.0})
    result = run(system)
    assert result.results[0]["C.r_out"] == 3.0


# -- 2. an FMU that asks to stop --------------------------------------------------------
@pytest.mark.parametrize("stepper", STEPPERS)
def test_an_fmu_that_ends_the_simulation_ends_the_run_complete_as_fmpy_does(
        std, tmp_path, stepper):
    from fmpy import simulate_fmu

    system = std_fmus.write_ssd(tmp_path / "stop", {"S": std["Stopper"]}, [], stop=1.5)
    out = tmp_path / "out"
    # the native stepper carries Real signals only: the Integer count stays out of its run
    record = ["--record", "S.y"] if stepper == "native" else []
    done = cli("run", system, "--no-plots", "--stepper", stepper, "--output-dir", out, *record)
    assert done.returncode == 0, done.stderr
    assert "S ended the simulation at t = 0.95 s" in done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is True
    assert "S ended the simulation at t = 0.95 s" in metrics["stop_reason"]
    ours = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    fmpys = simulate_fmu(str(std["Stopper"]), stop_time=1.5, output_interval=H)
    np.testing.assert_allclose(ours["time"], fmpys["time"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ours["Sy"], fmpys["y"], rtol=0, atol=1e-15)  # last row: 0.95
    if stepper == "python":  # the Integer output, as fmpy records it
        assert list(ours["Scount"]) == list(fmpys["count"])


def test_a_discard_without_termination_stops_the_run_naming_the_last_successful_time(
        std, tmp_path):
    system = std_fmus.write_ssd(tmp_path / "stop", {"S": std["Stopper"]}, [], stop=1.5,
                                values={"S.terminate": False})
    out = tmp_path / "out"
    done = cli("run", system, "--no-plots", "--output-dir", out)
    assert done.returncode == 1
    assert "its last successful time is 0.95 s and it does not ask to end" in done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False
    rows = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    assert rows["time"][-1] == pytest.approx(0.9)  # every row before the failure kept


# -- 3. recording what the user names ---------------------------------------------------
def test_an_ssd_without_system_outputs_records_every_component_output(std, tmp_path):
    comps = {n: std["Feedthrough"] for n in "AB"}
    system = std_fmus.write_ssd(tmp_path / "s", comps, [("A.r_out", "B.r_in")], stop=0.2)
    names = run(system).results.dtype.names
    assert names == ("time", "A.r_out", "A.i_out", "A.b_out", "B.r_out", "B.i_out", "B.b_out")


def test_record_patterns_choose_the_columns(std, tmp_path):
    comps = {n: std["Feedthrough"] for n in "AB"}
    system = std_fmus.write_ssd(tmp_path / "s", comps, [("A.r_out", "B.r_in")], stop=0.2,
                                values={"A.r_in": 1.5})
    result = run(system, outputs=["B.*", "A.k"])
    assert set(result.results.dtype.names) == {"time", "A.k", "B.r_out", "B.k", "B.c",
                                               "B.i_out", "B.di", "B.b_out", "B.invert"}
    assert list(result.results["B.r_out"]) == [1.5, 1.5, 1.5]
    done = cli("run", system, "--no-plots", "--output-dir", tmp_path / "o",
               "--record", "C.*")
    assert done.returncode != 0
    assert "outputs: 'C.*' matches no system connector" in done.stderr
    done = cli("run", system, "--no-plots", "--output-dir", tmp_path / "o3",
               "--record", "B.r_in")
    assert done.returncode == 2
    assert "'B.r_in' names only inputs (B.r_in): record the outputs that feed them" \
        in done.stderr


# -- 4. units as SSP 1.0 says ------------------------------------------------------------
def test_a_unit_on_one_side_passes_unconverted_with_a_warning_or_is_refused_when_strict(
        std, tmp_path):
    comps = {"A": std["FeedthroughVolt"], "B": std["Feedthrough"]}
    system = std_fmus.write_ssd(tmp_path / "u", comps, [("A.r_out", "B.r_in")], stop=0.2,
                                values={"A.r_in": 2.0})
    out = tmp_path / "out"
    done = cli("run", system, "--no-plots", "--output-dir", out)
    assert done.returncode == 0, done.stderr
    warning = "A.r_out is in 'V' and B.r_in has no unit: the value passes unconverted"
    assert warning in done.stderr
    assert any(warning in w for w in json.loads((out / "run.json").read_text())["warnings"])
    rows = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    assert list(rows["Br_out"]) == [2.0, 2.0, 2.0]
    check = cli("check", system)
    assert check.returncode == 0 and "warning: " in check.stdout and warning in check.stdout
    assert cli("check", system, "--strict-units").returncode == 1  # one problem
    strict = cli("run", system, "--no-plots", "--output-dir", tmp_path / "o2",
                 "--strict-units")
    assert strict.returncode != 0 and "strict_units refuses it" in strict.stderr


# -- 5. implicit coupling ---------------------------------------------------------------
def test_implicit_runs_a_system_whose_discrete_output_feeds_nothing(std, tmp_path):
    comps = {"src": std["Feedthrough"], "lin": std["LinearState"],
             "probe": std["FeedthroughSampled"]}
    links = [("src.r_out", "lin.u"), ("lin.x", "probe.r_in")]
    system = std_fmus.write_ssd(tmp_path / "s", comps, links, stop=0.3,
                                values={"src.r_in": 2.0})
    jacobi, implicit = run(system), run(system, algorithm="implicit")
    assert implicit.completed, implicit.stop_reason
    np.testing.assert_allclose(implicit.results["lin.x"], jacobi.results["lin.x"],
                               rtol=1e-12)


def test_implicit_refuses_a_discrete_output_that_feeds_an_input(std, tmp_path):
    comps = {"probe": std["FeedthroughSampled"], "lin": std["LinearState"]}
    system = std_fmus.write_ssd(tmp_path / "s", comps, [("probe.r_out", "lin.u")], stop=0.3)
    done = cli("run", system, "--no-plots", "--algorithm", "implicit",
               "--output-dir", tmp_path / "o")
    assert done.returncode != 0
    assert "its output(s) r_out feeding other components are discrete" in done.stderr


# -- 6. Integer and Boolean signals -----------------------------------------------------
def test_integer_and_boolean_signals_pass_through_connections_and_system_connectors(
        std, tmp_path):
    """mode (Integer) and enable (Boolean) in, through A to B, out as count and flag:
    count = mode + di_A + di_B, flag = enable xor invert_B, from the t0 row on."""
    comps = {"A": std["Feedthrough"], "B": std["Feedthrough"]}
    links = [("mode", "A.i_in"), ("enable", "A.b_in"), ("A.i_out", "B.i_in"),
             ("A.b_out", "B.b_in"), ("B.i_out", "count"), ("B.b_out", "flag")]
    connectors = [("mode", "input", "Integer"), ("enable", "input", "Boolean"),
                  ("count", "output", "Integer"), ("flag", "output", "Boolean")]
    system = std_fmus.write_ssd(tmp_path / "s", comps, links, stop=0.3,
                                system_connectors=connectors,
                                values={"A.di": 2, "B.di": -10, "B.invert": True})
    out = tmp_path / "out"
    done = cli("run", system, "--no-plots", "--output-dir", out, "--set", "mode=4",
               "--set", "enable=true")
    assert done.returncode == 0, done.stderr
    lines = (out / "results.csv").read_text().splitlines()
    assert lines[0] == '"time","count","flag","A.i_out","A.b_out","mode","enable"'
    assert lines[1:] == [f"{t},-4,False,6,True,4,True" for t in ("0", "0.1", "0.2", "0.3")]
    bad = cli("run", system, "--no-plots", "--output-dir", tmp_path / "o2", "--set",
              "mode=4.5")
    assert bad.returncode == 2 and "'4.5' is not a whole number" in bad.stderr


def test_results_csv_writes_integers_and_booleans_as_fmpy_writes_them(std, tmp_path):
    from fmpy import simulate_fmu
    from fmpy.util import write_csv

    system = std_fmus.write_ssd(tmp_path / "s", {"A": std["Feedthrough"]}, [], stop=0.3,
                                values={"A.i_in": 3, "A.di": 4, "A.b_in": True,
                                        "A.r_in": 0.1})
    out = tmp_path / "out"
    assert cli("run", system, "--no-plots", "--output-dir", out).returncode == 0
    theirs = simulate_fmu(str(std["Feedthrough"]), stop_time=0.3, output_interval=H,
                          start_values={"i_in": 3, "di": 4, "b_in": True, "r_in": 0.1})
    write_csv(tmp_path / "fmpy.csv", theirs)
    ours = [line.split(",") for line in (out / "results.csv").read_text().splitlines()]
    ref = [line.split(",") for line in (tmp_path / "fmpy.csv").read_text().splitlines()]
    assert [c.replace('"A.', '"') for c in ours[0]] == ref[0]
    for mine, their in zip(ours[1:], ref[1:], strict=True):
        assert float(mine[0]) == pytest.approx(float(their[0]), abs=1e-15)  # k h, printed
        assert mine[1:] == their[1:]  # "0.1", "7", "True": the same text


def test_the_native_stepper_hands_integer_signals_to_the_python_stepper(std, tmp_path):
    comps = {"A": std["Feedthrough"], "B": std["Feedthrough"]}
    system = std_fmus.write_ssd(tmp_path / "s", comps, [("A.i_out", "B.i_in")], stop=0.2,
                                values={"A.i_in": 5})
    auto = run(system, stepper="auto")
    assert auto.stepper == "python" and list(auto.results["B.i_out"]) == [5, 5, 5]
    done = cli("run", system, "--no-plots", "--stepper", "native",
               "--output-dir", tmp_path / "o")
    assert done.returncode == 2
    assert "the native stepper exchanges Real signals only, and A, B exchange" in done.stderr


@pytest.mark.parametrize("links, refusal", [
    ([("A.i_out", "B.i_in", 2.0, 0.0)], "is Integer and has a LinearTransformation"),
    ([("A.i_out", "B.r_in")], "connection A.i_out -> B.r_in joins Integer to Real"),
])
def test_what_the_bus_cannot_carry_is_refused_by_name(std, tmp_path, links, refusal):
    comps = {"A": std["Feedthrough"], "B": std["Feedthrough"]}
    system = std_fmus.write_ssd(tmp_path / "s", comps, links, stop=0.2)
    done = cli("run", system, "--no-plots", "--output-dir", tmp_path / "o")
    assert done.returncode == 2 and refusal in done.stderr


def test_a_chain_gives_libcosims_rows(std, tmp_path):
    """libcosim (OSP) runs the same plain SSD: it also sets connected inputs in
    initialization, so C is not one step late; every row after t0 agrees bit for bit."""
    import shutil

    from conftest import import_optional

    libcosim = import_optional("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    folder = tmp_path / "chain"
    folder.mkdir()
    shutil.copy(std["Feedthrough"], folder / "Feedthrough.fmu")  # libcosim: relative sources
    links = [("A.r_out", "B.r_in", 0.5, 0.0), ("B.r_out", "C.r_in", -4.0, -0.25)]
    system = std_fmus.write_ssd(folder, {n: Path("Feedthrough.fmu") for n in "ABC"}, links,
                                stop=0.3, declare=True)
    log_output_level(CosimLogLevel.ERROR)
    ex = libcosim.CosimExecution.from_ssp_file(str(folder), step_size=int(round(H * 1e9)))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {n: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for n, i in index.items()}
    ex.real_initial_value(index["A"], refs["A"]["r_in"], 3.0)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    theirs = []
    for _ in range(3):
        ex.step(1)
        theirs.append([obs.last_real_values(index[n], [refs[n]["r_out"]])[0] for n in "ABC"])
    ex.stop()
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.system.scenario import scenario_from_system

    sc = scenario_from_system(system)
    sc.start_values = {"A.r_in": 3.0}
    ours = run_scenario(sc).results
    assert [[row[f"{n}.r_out"] for n in "ABC"] for row in ours[1:]] == theirs
    assert theirs[0] == [3.0, 1.5, -6.25]


@pytest.mark.parametrize("terminate", [True, False])
def test_an_fmi3_step_that_returns_early_ends_or_stops_the_run_as_fmpy_does(
        std, tmp_path, terminate):
    """FMI 3.0: earlyReturn at lastSuccessfulTime 0.95 s, with terminateSimulation (the
    run complete, as fmpy's simulate_fmu ends) or without (the run stops, exit 1)."""
    from fmpy import simulate_fmu

    fmu = std_fmus.build_fmi3_stopper(tmp_path)
    system = std_fmus.write_ssd(tmp_path / "s", {"S": fmu}, [], stop=1.5,
                                values={"S.terminate": terminate})
    out = tmp_path / "out"
    done = cli("run", system, "--no-plots", "--output-dir", out)
    ours = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    if terminate:
        assert done.returncode == 0, done.stderr
        assert "S ended the simulation at t = 0.95 s (terminateSimulation" in done.stderr
        fmpys = simulate_fmu(str(fmu), stop_time=1.5, output_interval=H,
                             early_return_allowed=True)
        np.testing.assert_allclose(ours["Sy"], fmpys["y"], rtol=0, atol=1e-15)
        np.testing.assert_allclose(ours["time"], fmpys["time"], rtol=0, atol=1e-15)
        assert list(ours["Scount"]) == list(fmpys["count"])  # an Int32 output
    else:
        assert done.returncode == 1
        assert ("S: fmi3DoStep returned early in the step from t = 0.9 s; its last "
                "successful time is 0.95 s") in done.stderr
        assert ours["time"][-1] == pytest.approx(0.9)


def test_the_python_api_records_what_it_is_told_and_refuses_one_sided_units_when_strict(
        std, tmp_path):
    from robocosim.orchestrator.common.errors import RobocosimError

    import robocosim

    comps = {"A": std["FeedthroughVolt"], "B": std["Feedthrough"]}
    system = std_fmus.write_ssd(tmp_path / "s", comps, [("A.r_out", "B.r_in")], stop=0.2,
                                values={"A.r_in": 2.0})
    result = robocosim.run(system, record=["B.r_out"])
    assert result.results.dtype.names == ("time", "B.r_out")
    with pytest.raises(RobocosimError, match="strict_units refuses it"):
        robocosim.run(system, strict_units=True)


def test_the_recording_budget_counts_the_columns_recorded(std, tmp_path):
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.system.scenario import scenario_from_system

    comps = {n: std["Feedthrough"] for n in "AB"}
    system = std_fmus.write_ssd(tmp_path / "s", comps, [("A.r_out", "B.r_in")], stop=0.2)
    sc = scenario_from_system(system)
    sc.outputs = ["B.r_out"]
    recorder = TimeSeriesRecorder()
    run_scenario(sc, [recorder])
    assert recorder.plan.columns == 2  # time and B.r_out, not every output read
