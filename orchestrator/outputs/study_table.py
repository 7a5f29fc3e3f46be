"""runs.csv of a robustness study: one row per run, appended as results arrive.

The sweep's RunTable (outputs/run_table.py), subclassed with the robustness study's columns: the
controller period is an axis, and every metric a criterion may name is kept, so that a
rerun with another criterion judges the same rows again instead of running them. Rows
are written whole and flushed; a torn last row (a killed study) is dropped with one
warning and run again; a file with another header is refused, never half-parsed; the
file is locked while a study writes it.
"""

from __future__ import annotations

from .run_table import RunTable

#: the metrics a robustness criterion may name (studies/robustness_options.py)
CRITERION_METRICS = (
    "max_task_error_mm", "min_task_error_mm", "rms_task_error_mm", "final_task_error_mm",
    "rms_task_error_first_half_mm", "rms_task_error_second_half_mm", "max_joint_error_mrad",
    "max_voltage_V", "max_current_A", "max_current_error_A", "max_current_error_after_50ms_A")

AXES = ("step_size", "algorithm", "coupling", "controller", "controller_period", "params",
        "repeat", "phase")
METRICS = (*CRITERION_METRICS, "completed", "stop_reason", "stop_time_reached_s", "steps",
           "wall_time_s")
#: the one verdict (orchestrator/outputs/verdict.py) and the stability margin it reads
VERDICT = ("stable", "stability_reason", "stability_margin", "margin_at", "margin_error")
COLUMNS = ("run_key", "inputs", "status", *VERDICT, "error", *AXES, *METRICS, "worker")


class StudyTable(RunTable):
    """runs.csv of a robustness study (the interface studies/runner.execute uses:
    ``rows`` by run key and ``add(row)``)."""

    columns, kind = COLUMNS, "robustness study"

    def expect(self, specs) -> None:
        """The specs about to run: a row the engine makes of a task it gave up on holds
        only the sweep's axes; the others (controller_period) are taken from its spec."""
        self._specs = {s["run_key"]: s for s in specs}

    def add(self, row: dict):
        spec = getattr(self, "_specs", {}).get(row["run_key"], {})
        for k in AXES:
            if row.get(k) is None:
                row[k] = spec.get(k)
        super().add(row)
