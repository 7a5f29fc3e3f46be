"""runs.csv of a robustness study: one row per run, appended as results arrive.

The sweep's RunTable (studies/table.py), subclassed with the robustness study's columns: the
controller period is an axis, and every metric a criterion may name is kept, so that a
rerun with another criterion judges the same rows again instead of running them. Rows
are written whole and flushed; a torn last row (a killed study) is dropped with one
warning and run again; a file with another header is refused, never half-parsed; the
file is locked while a study writes it.
"""

from __future__ import annotations

from .robustness_options import CRITERION_METRICS
from .table import RunTable

AXES = ("step_size", "algorithm", "coupling", "controller", "controller_period", "params",
        "repeat", "phase")
METRICS = (*CRITERION_METRICS, "completed", "stop_reason", "stop_time_reached_s", "steps",
           "wall_time_s")
#: the one verdict (orchestrator/verdict.py) and the stability margin it reads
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
