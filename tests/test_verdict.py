"""The one stability verdict (orchestrator/outputs/verdict.py): its rules on numbers written by
hand, then a run, a sweep, a robustness study and the sweep's pictures judging the same
runs alike."""

import csv
import json

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.outputs.verdict import Thresholds, judge

SIM2 = SCENARIOS / "sim2_task_space.toml"
#: Simulation 2 at 0.1 ms as the paper runs it (metrics.json after 2 s, rounded)
PAPER = {"completed": True, "stop_reason": "completed", "max_task_error_mm": 5.8,
         "max_voltage_V": 71.0, "max_current_A": 2.0, "max_current_error_A": 1.5,
         "max_current_error_after_50ms_A": 0.03}


def test_a_run_inside_every_threshold_with_a_positive_margin_is_stable():
    v = judge({**PAPER, "stability_margin": 28.2, "margin_at": 0.25})
    assert v.stable is True and "margin 28.2 1/s > 0" in v.reason
    assert v.as_dict()["stable"] is True


def test_the_current_error_after_50ms_over_its_threshold_names_signal_value_threshold():
    v = judge({**PAPER, "max_voltage_V": 688.0, "max_current_error_after_50ms_A": 5.9646})
    assert v.stable is False
    assert v.line() == "UNSTABLE: |i - i_d| after 50 ms 5.96 A > 1 A"
    assert (v.signal, v.value, v.threshold) == ("max_current_error_after_50ms_A", 5.9646, 1.0)


def test_a_negative_margin_is_unstable_even_inside_every_threshold():
    v = judge({**PAPER, "stability_margin": -197.0, "margin_at": 0.46})
    assert v.stable is False and "-197 1/s <= 0 at t = 0.46 s" in v.reason


def test_an_oscillating_loop_without_a_margin_is_unstable_but_a_margin_not_measured_is_not():
    oscillating = {**PAPER, "stability_margin": None,
                   "margin_error": "the commands swing from sample to sample by 128%"}
    assert judge(oscillating).stable is False
    for why in ("no margin: --no-margin", "not applicable: the scenario has no controller"):
        assert judge({**PAPER, "margin_error": why}).stable is True


def test_a_run_that_stopped_or_ended_before_50ms_is_not_called_stable():
    assert judge({**PAPER, "completed": False, "stop_reason": "diverged"}).stable is False
    short = {**PAPER, "max_current_error_after_50ms_A": None}
    assert judge(short).stable is None  # not judged: the current loop is still settling
    assert judge({**PAPER, "max_task_error_mm": float("nan")}).stable is False


def test_a_study_row_reads_as_metrics_do():
    row = {k: ("" if v is None else str(v)) for k, v in PAPER.items()}
    row.update(status="ok", stability_margin="12.5", margin_error="")
    assert judge(row).stable is True and Thresholds()(row) is True
    assert Thresholds(max_voltage_V=50)(row) is False


# -- every place judges the same runs alike -------------------------------------------

STEPS = (1e-4, 2e-4)  # Simulation 2, Jacobi: stable at 0.1 ms, its current loop not at 0.2
STOP = 0.15


@pytest.fixture(scope="module")
def sweep_folder(fmus, tmp_path_factory):
    from robocosim.orchestrator.studies.sweep import SweepPlan, make_client, run_sweep

    out = tmp_path_factory.mktemp("sweep")
    client, cluster = make_client(workers=2)
    try:
        run_sweep(SweepPlan(SIM2, list(STEPS), stop_time=STOP), out, client, bisect_tol=None,
                  progress=False, log=lambda m: None)
    finally:
        client.close()
        cluster.close()
    return out


def _rows(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_run_sweep_headline_and_map_agree_on_the_same_runs(sweep_folder, tmp_path, capsys):
    from robocosim.orchestrator.cli.common import EXIT_UNSTABLE
    from robocosim.orchestrator.cli.main import main
    from robocosim.orchestrator.studies import plots

    grid = {float(r["step_size"]): r for r in _rows(sweep_folder / "runs.csv")
            if r["phase"] == "grid"}
    assert grid[1e-4]["stable"] == "True" and grid[2e-4]["stable"] == "False"
    for h, row in grid.items():  # the sweep's column is the verdict of its own row
        assert row["stable"] == str(judge(row).stable)
        assert row["stability_reason"] == judge(row).reason
        code = main(["run", str(SIM2), "--step-size", f"{h:g}", "--stop-time", f"{STOP:g}",
                     "--output-dir", str(tmp_path / f"run{h:g}"), "--no-plots",
                     "--fail-unstable"])
        metrics = json.loads((tmp_path / f"run{h:g}" / "metrics.json").read_text())
        first = capsys.readouterr().out.splitlines()[3]  # after the 3 header lines
        assert metrics["stable"] is (row["stable"] == "True")  # `run` says what the sweep says
        assert metrics["stability_signal"] == judge(row).signal
        assert first.startswith("stable: " if metrics["stable"] else "UNSTABLE: ")
        assert code == (0 if metrics["stable"] else EXIT_UNSTABLE)
    headline = json.loads((sweep_folder / "max_stable_step.json").read_text())
    limit = headline["configurations"][0]["max_stable_step"]
    assert 1e-4 < limit < 2e-4
    assert all((h <= limit) == (r["stable"] == "True") for h, r in grid.items())
    # the stability map colours each run by the same verdict
    assert {float(r["step_size"]): plots._state(r, Thresholds()) for r in grid.values()} \
        == {1e-4: True, 2e-4: False}


def test_a_robustness_criterion_is_met_only_by_a_stable_run(fmus, tmp_path):
    """A task-error criterion the 0.2 ms run meets (its task error is a few mm) is not met
    once stability is part of it: its current loop is unstable."""
    from robocosim.orchestrator.studies.robustness import RobustnessPlan, run_study
    from robocosim.orchestrator.studies.robustness_options import (
        STABLE,
        Vary,
        meets,
        parse_criterion,
    )
    from robocosim.orchestrator.studies.sweep import make_client

    task = parse_criterion("max_task_error_mm<=20")
    plan = RobustnessPlan(SIM2, [2e-4], [Vary("controller.motor_factor", 0.95, 1.05)],
                          [task, STABLE], stop_time=STOP, margin_tol=0.5)
    client, cluster = make_client(workers=1)
    try:
        result = run_study(plan, tmp_path, client, progress=False, log=lambda m: None)
    finally:
        client.close()
        cluster.close()
    rows = result["rows"]
    assert rows and all(task(r) for r in rows)  # the task error alone would pass them all
    assert not any(meets(r, plan.criteria) for r in rows)
    assert all(r["stable"] in (False, "False") for r in rows)
    margin, = result["margins"]
    assert margin["margin"] == "< 0.95" and margin["limited_by"].startswith("stable: ")
