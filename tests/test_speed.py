"""Issue 12's speed work changes no result: each shortcut against the path it replaces.

- the controller's path table (numpy, once per run) and its flat step against the scalar
  NominalModel.reference at every sample and the general step, bit for bit;
- the optimised run (tables, flat step, C-formatted results.csv streamed from a writer
  thread, one result array) against the unoptimised path, and the native stepper
  against the pure-Python one, bit for bit;
- the CLI's --record-every and --format, and their mistakes (one line each);
- the caches (unpacked FMUs, a worker's scenario and fit, path tables) never answer from
  an edited input;
- results.csv is whole after a run that stopped.
No timing is asserted here: benchmarks/ measures.
"""

import math
import zipfile

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.controllers import make_controller
from robocosim.controllers.laws import PaperLaw
from robocosim.controllers.nominal import (
    NominalModel,
    flat_reference,
    reference_columns,
)
from robocosim.models.trajectory import Circle
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario

SIM2 = SCENARIOS / "sim2_task_space.toml"


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Structured arrays with the same names and every value the same double."""
    return a.dtype.names == b.dtype.names and all(
        np.array_equal(a[n].view(np.int64), b[n].view(np.int64)) for n in a.dtype.names)


# -- the path table -------------------------------------------------------------------

@pytest.mark.parametrize("elbow, centre, radius, factor", [
    ("up", (0.8, 1.0), 0.2, 1.1), ("down", (0.5, -0.7), 0.3, 0.95)])
def test_vectorised_reference_is_the_scalar_one_to_the_bit(elbow, centre, radius, factor):
    model = NominalModel(length_factor=factor, elbow=elbow, path=Circle(*centre, radius, 1.7))
    t = 0.013 + np.arange(3000) * 7.3e-4
    table = reference_columns(model, t)
    for i, ti in enumerate(t.tolist()):
        assert tuple(table[i].tolist()) == flat_reference(model, ti), ti


def test_out_of_reach_rows_fall_back_to_the_scalar_path_which_refuses():
    from robocosim.models.kinematics import WorkspaceError

    model = NominalModel(path=Circle(5.0, 5.0, 0.2, 2.0))  # far outside the arm's reach
    assert np.isnan(reference_columns(model, np.array([0.0, 0.1]))).all()
    law = make_controller("task_space", 1e-3, {"path_centre": [5.0, 5.0]})
    law.plan_samples(0.0, 1e-3, 1)
    assert law.path_table.row(0.0) is None  # the row the scalar path would refuse
    with pytest.raises(WorkspaceError):
        law.step(0.0, (0.0,) * 10)


def test_the_table_answers_only_its_own_sample_times():
    law = make_controller("task_space", 2e-4)
    law.plan_samples(0.01, 1e-4, 2)  # samples at 0.01 + 2 k 1e-4
    table = law.path_table
    assert table.enabled, "numpy's cos/sin/arccos/arctan2 differ from math's here"
    t1 = 0.01 + 2 * 1e-4
    assert table.row(t1) == flat_reference(law.nominal, t1)
    assert table.row(0.01 + 1e-4) is None  # between two samples: computed, not looked up
    assert table.row(0.01 + (2 * 5000) * 1e-4) == flat_reference(law.nominal,
                                                                 0.01 + (2 * 5000) * 1e-4)


def test_tables_of_different_paths_in_one_process_never_mix():
    a = make_controller("task_space", 1e-4, {"path_radius": 0.2})
    b = make_controller("task_space", 1e-4, {"path_radius": 0.25})
    for law in (a, b):
        law.plan_samples(0.0, 1e-4, 1)
    t = 0.5
    assert a.path_table.row(t) == flat_reference(a.nominal, t)
    assert b.path_table.row(t) == flat_reference(b.nominal, t)
    assert a.path_table.row(t) != b.path_table.row(t)


@pytest.mark.parametrize("name", ["task_space", "joint_space"])
def test_flat_step_with_table_equals_general_step_without(name):
    y = (0.44, 0.68, 1.2, -1.7, 0.99, 1.01, -0.01, 0.62, 0.1, -0.2)
    fast, slow = make_controller(name, 1e-4), make_controller(name, 1e-4)
    fast.plan_samples(0.0, 1e-4, 1)
    slow._flat = False
    ys = y if name == "task_space" else y[:4] + y[8:]
    for k in range(300):
        t = k * 1e-4
        assert fast.step(t, ys) == slow.step(t, ys)
        ys = tuple(v + 1e-3 * math.sin(k + j) for j, v in enumerate(ys))


# -- whole runs, before and after ------------------------------------------------------

def _unoptimised(monkeypatch):
    """The path before issue 12: no table, the general step."""
    monkeypatch.setattr(PaperLaw, "plan_samples", lambda self, *a: None)
    init = PaperLaw.__init__

    def general(self, *a, **kw):
        init(self, *a, **kw)
        self._flat = False

    monkeypatch.setattr(PaperLaw, "__init__", general)


def test_sim2_results_are_those_of_the_unoptimised_path_to_the_bit(fmus, monkeypatch):
    sc = load_scenario(SIM2)
    sc.stop_time = 0.05
    fast = {s: run_scenario(sc, stepper=s).results for s in ("native", "python")}
    with monkeypatch.context() as m:
        _unoptimised(m)
        slow = run_scenario(sc, stepper="python").results
    assert len(slow) == 501 and not np.isnan(slow["u1"]).any()
    assert same_bits(fast["native"], slow) and same_bits(fast["python"], slow)


def test_streamed_csv_is_the_text_python_writes(fmus, tmp_path):
    from robocosim.orchestrator.core.native import format_csv
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder

    special = np.array([[np.nan, -np.nan, np.inf, -np.inf, -0.0, 0.0, 5e-324, 1e-5, 0.1,
                         1.7976931348623157e308, 123456789012345678.0, -2.5e-300]])
    rows = np.vstack([special, np.random.default_rng(1).normal(size=(200, 12))
                      * 10.0 ** np.random.default_rng(2).integers(-30, 30, (200, 12))])
    python = "".join(",".join(f"{v:.16g}" for v in r) + "\n" for r in rows.tolist())
    text = format_csv(rows)
    if text is not None:  # the native library is there
        assert bytes(text).decode() == python
    sc = load_scenario(SIM2)
    sc.stop_time = 0.02
    out = tmp_path / "results.csv"
    result = run_scenario(sc, [TimeSeriesRecorder(stream_to=out, block_rows=37)])
    lines = out.read_text().splitlines()
    assert len(lines) == 1 + len(result.results) == 202
    table = np.column_stack([result.results[n] for n in result.results.dtype.names])
    assert lines[1:] == [",".join(f"{v:.16g}" for v in r) for r in table.tolist()]


def test_results_csv_is_whole_after_a_run_that_stopped(fmus, tmp_path, monkeypatch):
    """A controller that fails mid-run: every recorded row is in results.csv, complete."""
    from robocosim.controllers import registry
    from robocosim.controllers.laws import TaskSpaceVoltageLaw

    class FailsLate(TaskSpaceVoltageLaw):
        name = "fails_late"

        def step(self, t, y):
            if t >= 0.0377:
                raise RuntimeError("stop here")
            return super().step(t, y)

    monkeypatch.setitem(registry.CONTROLLERS, FailsLate.name, FailsLate)
    scenario = tmp_path / "s.toml"
    scenario.write_text(SIM2.read_text().replace('name = "task_space"', 'name = "fails_late"')
                        .replace('system = "systems/motor_arm"',
                                 f'system = "{SCENARIOS / "systems" / "motor_arm"}"'))
    out = tmp_path / "o"
    assert main(["run", str(scenario), "--stop-time", "0.1", "--output-dir", str(out),
                 "--no-plots"]) == 1
    lines = (out / "results.csv").read_text().splitlines()
    width = lines[0].count(",") + 1
    assert len(lines) == 1 + 377  # t = 0 .. 37.6 ms
    assert all(line.count(",") + 1 == width for line in lines[1:])
    assert float(lines[-1].split(",")[0]) == pytest.approx(0.0376)


# -- the command line ------------------------------------------------------------------

def test_record_every_on_the_command_line(fmus, tmp_path):
    import json

    out = tmp_path / "o"
    assert main(["run", str(SIM2), "--stop-time", "0.05", "--record-every", "7",
                 "--output-dir", str(out), "--no-plots"]) == 0
    times = [float(line.split(",")[0]) for line in
             (out / "results.csv").read_text().splitlines()[1:]]
    assert times[:3] == pytest.approx([0.0, 7e-4, 14e-4]) and times[-1] == pytest.approx(0.05)
    assert len(times) == 500 // 7 + 2  # every 7th point and the last
    assert json.loads((out / "metrics.json").read_text())["metrics_from_every_nth_step"] == 7


def test_npz_holds_the_run_bit_for_bit(fmus, tmp_path):
    out = tmp_path / "o"
    assert main(["run", str(SIM2), "--stop-time", "0.03", "--format", "npz",
                 "--output-dir", str(out), "--no-plots"]) == 0
    assert not (out / "results.csv").exists()
    sc = load_scenario(SIM2)
    sc.stop_time = 0.03
    want = run_scenario(sc).results
    with np.load(out / "results.npz") as got:
        assert list(got.files) == list(want.dtype.names)
        for n in want.dtype.names:
            assert np.array_equal(got[n].view(np.int64), want[n].view(np.int64)), n


@pytest.mark.parametrize("args, message", [
    (["--record-every", "0"], "robocosim: error: --record-every 0: record every n-th step "
                              "needs a whole number n >= 1"),
    (["--record-every", "-3"], "robocosim: error: --record-every -3: record every n-th step"),
    (["--format", "npz", "--reference"], "robocosim: error: --format npz with --reference"),
])
def test_mistaken_speed_options_get_one_line(fmus, tmp_path, capsys, args, message):
    code = main(["run", str(SIM2), "--stop-time", "0.01", "--no-plots",
                 "--output-dir", str(tmp_path / "o"), *args])
    assert code == 2
    assert one_line(capsys).startswith(message)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, message", [
    (["--record-every", "2.5"], "argument --record-every: invalid whole number: '2.5'"),
    (["--format", "parquet"], "argument --format: invalid choice: 'parquet'"),
])
def test_malformed_speed_options_get_one_line(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as stop:
        main(["run", str(SIM2), "--output-dir", str(tmp_path / "o"), *args])
    assert stop.value.code == 2
    assert message in one_line(capsys)


# -- caches: never stale ---------------------------------------------------------------

def _rezip(src, dst, edit):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            zout.writestr(item, edit(item.filename, data))


def test_an_edited_fmu_is_unpacked_afresh(fmus, tmp_path, monkeypatch):
    from robocosim.orchestrator.core import fmu_cache

    monkeypatch.setenv("ROBOCOSIM_FMU_CACHE", str(tmp_path / "cache"))
    fmu = tmp_path / "Motor.fmu"
    _rezip(fmus["Motor"], fmu, lambda name, data: data)
    first = fmu_cache.cached_copy(fmu)
    assert (first / "modelDescription.xml").read_bytes() == zipfile.ZipFile(fmu).read(
        "modelDescription.xml")
    assert fmu_cache.cached_copy(fmu) == first  # unchanged: the same copy
    # the same path, edited: a new copy with the new contents
    _rezip(fmus["Motor"], fmu, lambda name, data: data.replace(b"armature voltage",
                                                                 b"armature VOLTAGE")
           if name == "modelDescription.xml" else data)
    second = fmu_cache.cached_copy(fmu)
    assert second != first and b"armature VOLTAGE" in (second / "modelDescription.xml"
                                                       ).read_bytes()
    # a copy written into (an FMU that writes its own resources) is unpacked again
    target = second / "modelDescription.xml"
    target.write_bytes(b"damaged")
    third = fmu_cache.cached_copy(fmu)
    assert b"armature VOLTAGE" in (third / "modelDescription.xml").read_bytes()
    # an instance's folder is its own: removing it leaves the cached copy whole
    dest = tmp_path / "instance"
    dest.mkdir()
    fmu_cache.unpack(fmu, str(dest))
    import shutil

    shutil.rmtree(dest)
    assert (third / "modelDescription.xml").is_file()


def test_a_worker_never_runs_an_edited_scenario_from_its_cache(fmus, tmp_path):
    from robocosim.orchestrator.studies import worker_cache
    from robocosim.orchestrator.studies.sweep import input_digest

    worker_cache.clear()
    scenario = tmp_path / "s.toml"
    text = SIM2.read_text().replace('system = "systems/motor_arm"',
                                    f'system = "{SCENARIOS / "systems" / "motor_arm"}"')
    scenario.write_text(text)
    a = worker_cache.scenario(scenario, input_digest(scenario))
    a.stop_time = 123.0  # a run's own copy: the cache keeps the loaded one
    assert worker_cache.scenario(scenario, input_digest(scenario)).stop_time == 2.0
    scenario.write_text(text.replace("beta = 100.0", "beta = 60.0"))
    b = worker_cache.scenario(scenario, input_digest(scenario))
    assert b.controller_parameters["beta"] == 60.0
    # the fit follows the scenario's own settings, not only its file
    fit1 = worker_cache.fitted(b, input_digest(scenario))
    assert worker_cache.fitted(b, input_digest(scenario)) is fit1
    b.start_values["arm.disturbance_scale"] = 0.5
    fit2 = worker_cache.fitted(b, input_digest(scenario))
    assert fit2 is not fit1 and fit2.start_values["arm.disturbance_scale"] == 0.5


def test_sweep_runs_through_the_worker_cache_give_the_plain_runs_results(fmus, tmp_path):
    """run_one (cached scenario, fit, unpacked FMUs, path tables) twice in one process:
    the metrics of a plain run, both times."""
    from robocosim.orchestrator.outputs.metrics import compute_metrics
    from robocosim.orchestrator.studies.sweep import SweepPlan, run_one

    spec = SweepPlan(SIM2, [2e-4], stop_time=0.04).specs()[0]
    rows = [run_one(spec), run_one(spec)]
    sc = load_scenario(SIM2)
    sc.stop_time, sc.step_size, sc.controller_period = 0.04, 2e-4, 2e-4
    want = compute_metrics(run_scenario(sc))
    for row in rows:
        assert row["status"] == "ok", row["error"]
        assert row["max_task_error_mm"] == want["max_task_error_mm"]


# -- the controller loop in C (native/rcloop.c) hands anything unusual back ------------

def _law_returning(kind):
    from robocosim.controllers.laws import TaskSpaceVoltageLaw

    class Odd(TaskSpaceVoltageLaw):
        name = f"odd_{kind}"

        def step(self, t, y):
            u, sig = super().step(t, y)
            if kind == "numpy" and t >= 0.002:  # float subclasses: checked by Python
                return np.array(u), [np.float64(v) for v in sig]
            if kind == "three" and t >= 0.002:
                return (*u, 0.0), sig
            if kind == "nan" and t >= 0.002:
                return (u[0], float("nan")), sig
            if kind == "text" and t >= 0.002:  # a user's law returning text
                return ("12", u[1]), sig
            if kind == "nan_signal" and t >= 0.002:  # recorded: the metrics would skip it
                return u, (float("nan"), *sig[1:])
            if kind == "exit" and t >= 0.002:  # sys.exit in a law: its failure, not ours
                raise SystemExit(3)
            return u, sig

    return Odd


@pytest.mark.parametrize("kind, stop_reason", [
    ("numpy", None),
    ("three", "controller 'odd_three' returned 3 commands, not 2, at t = 0.002 s"),
    ("text", "controller 'odd_text' returned commands that are not numbers ('12' of type "
             "str) at t = 0.002 s"),
    ("nan", "controller 'odd_nan' returned non-finite commands"),
    ("nan_signal", "controller 'odd_nan_signal' returned non-finite signals"),
    ("exit", "controller 'odd_exit' raised SystemExit: 3 at t = 0.002 s"),
])
def test_a_result_the_c_loop_hands_back_is_judged_as_before(fmus, monkeypatch, kind,
                                                            stop_reason):
    from robocosim.controllers import registry

    law = _law_returning(kind)
    monkeypatch.setitem(registry.CONTROLLERS, law.name, law)
    sc = load_scenario(SIM2)
    sc.stop_time, sc.controller = 0.005, law.name
    native, python = (run_scenario(sc, stepper=s) for s in ("native", "python"))
    for r in (native, python):
        assert (r.stop_reason if stop_reason else None) == stop_reason or (
            stop_reason and r.stop_reason.startswith(stop_reason))
        assert r.completed is (stop_reason is None)
    assert len(native.results) == len(python.results)
    assert same_bits(native.results, python.results)


def test_c_loop_with_sparse_samples_and_recording_is_the_python_loop(fmus):
    """Controller every 3rd step, every 2nd point recorded, blocks of 7 rows."""
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder

    sc = load_scenario(SIM2)
    sc.stop_time, sc.controller_period, sc.record_every = 0.03, 3e-4, 2
    got = {s: run_scenario(sc, [TimeSeriesRecorder(2, block_rows=7)], stepper=s).results
           for s in ("native", "python")}
    assert len(got["native"]) == 151 and same_bits(got["native"], got["python"])
