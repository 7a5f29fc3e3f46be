"""The run's summary lists the files that are there when it is printed: one removed
during the run (results.csv deleted by another program) is said missing, not listed."""

from __future__ import annotations

import io
from pathlib import Path
from types import SimpleNamespace

from robocosim.orchestrator.outputs.summary import print_summary


def test_a_file_removed_during_the_run_is_said_missing_not_listed(tmp_path: Path):
    kept = tmp_path / "metrics.json"
    kept.write_text("{}")
    gone = tmp_path / "results.csv"  # written by the run, then removed
    result = SimpleNamespace(scenario=None, completed=True, stop_reason="", steps=3,
                             stop_time_reached=0.3, wall_time=0.01)
    out = io.StringIO()
    print_summary(result, {}, [gone, kept], stream=out)
    lines = out.getvalue().splitlines()
    files = next(line for line in lines if line.startswith("files"))
    assert "metrics.json" in files and "results.csv" not in files
    missing = next(line for line in lines if line.startswith("missing"))
    assert str(gone) in missing
