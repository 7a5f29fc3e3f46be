"""runs.csv: the sweep's rows, appended as results arrive, read back strictly.

A row is written whole and flushed, but a process killed mid-write leaves a
torn last row (a partial line, or fewer fields). Reading drops such a row with
one warning and rewrites the file without it, so its run is simply run again.
A file with another header (an older robocosim's) is refused, never
half-parsed. Values are written strictly: a non-finite number is an empty
cell (never ``nan``/``inf``), and an error message is kept on one line.
"""

from __future__ import annotations

import csv
import io
import math
import os
import sys
from pathlib import Path

from ..common.errors import ScenarioError

METRICS = ("max_task_error_mm", "rms_task_error_mm", "final_task_error_mm",
           "max_joint_error_mrad", "max_voltage_V", "max_current_A", "max_current_error_A",
           "max_current_error_after_50ms_A", "completed", "stop_reason", "stop_time_reached_s",
           "steps", "wall_time_s", "rejected_steps", "iterations", "energy_residual_J",
           "energy_residual_relative", "micro_steps")
AXES = ("step_size", "controller_period", "algorithm", "coupling", "controller", "params",
        "repeat", "phase")
#: the stability margin [1/s] (studies/margin.py), where the least stable window starts, and
#: why there is none when there is none
MARGIN = ("stability_margin", "margin_at", "margin_error")
#: `inputs` is the digest of the scenario, system, FMUs and robocosim version a row ran with
COLUMNS = ("run_key", "inputs", "status", "stable", "stability_reason", "error", *AXES, *MARGIN,
           *METRICS, "worker")


def cell(value):
    """A value as runs.csv holds it: non-finite numbers empty, text on one line."""
    if isinstance(value, float) and not math.isfinite(value):
        return ""
    if isinstance(value, str):
        return " ".join(value.split()) if ("\n" in value or "\r" in value) else value
    return value


def _parsed(raw: dict) -> dict | None:
    """A row read back, with its step and repeat as numbers; None if it is malformed."""
    if None in raw or any(v is None for v in raw.values()):  # too many or too few fields
        return None
    try:
        raw["step_size"] = float(raw["step_size"])
        raw["controller_period"] = (float(raw["controller_period"])
                                    if raw["controller_period"] else None)
        raw["repeat"] = int(raw["repeat"])
    except ValueError:
        return None
    if not raw["run_key"] or not math.isfinite(raw["step_size"]):
        return None
    return raw


def read_rows(path: Path, warn=None, columns=COLUMNS, kind="sweep") -> dict[str, dict]:
    """The rows of an existing runs.csv by run key; drops torn rows (with one warning) and
    rewrites the file without them; refuses a file with another header. `columns`, `kind`:
    another study's table (the robustness study's), named so in the messages."""
    warn = warn or (lambda m: print(f"robocosim: warning: {m}", file=sys.stderr))
    try:
        with path.open(encoding="utf-8", newline="") as f:
            text = f.read()
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a runs.csv written by robocosim {kind} (not UTF-8 "
                            "text); move it aside or choose another --output-dir") from None
    if not text.strip():
        return {}
    try:
        records = list(csv.reader(io.StringIO(text)))
    except csv.Error as err:
        raise ScenarioError(f"{path}: unreadable CSV ({err}); move it aside or choose "
                            "another --output-dir") from None
    header = tuple(records[0]) if records else ()
    if header != columns:
        raise ScenarioError(
            f"{path}: its header is not this robocosim's {kind} runs.csv header (another "
            "study's, or another version's?); its rows cannot be reused: move it aside or "
            "choose another --output-dir")
    rows, dropped = {}, []
    torn_tail = not text.endswith(("\n", "\r"))  # the last line was cut mid-write
    for number, record in enumerate(records[1:], start=2):
        last = number == len(records)
        row = _parsed(dict(zip(columns, record))) if len(record) == len(columns) else None
        if row is None or (last and torn_tail):
            dropped.append(number)
            continue
        rows[row["run_key"]] = row
    if dropped:
        where = ", ".join(str(n) for n in dropped)
        warn(f"{path}: dropped {len(dropped)} torn or malformed row(s) (record {where}; a "
             f"{kind} stopped mid-write?); those runs are run again")
        _rewrite(path, rows.values(), columns)
    return rows


def _rewrite(path: Path, rows, columns=COLUMNS) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        w.writerows({k: cell(v) for k, v in r.items()} for r in rows)
    os.replace(tmp, path)


class RunTable:
    """runs.csv: one row per run, appended as results arrive.

    The file is locked while open: a second sweep into the same folder is refused
    instead of interleaving its rows with the first one's.
    """

    columns, kind = COLUMNS, "sweep"  # another study's table: a subclass with its own

    def __init__(self, path: Path, warn=None):
        import fcntl

        self.path = Path(path)
        self.rows: dict[str, dict] = (read_rows(self.path, warn, self.columns, self.kind)
                                      if self.path.exists() else {})
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._file = self.path.open("a", newline="", encoding="utf-8")
        try:
            fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._file.close()
            raise ScenarioError(f"{self.path}: another {self.kind} is writing into this "
                                "folder; wait for it or choose another --output-dir") from None
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns,
                                      extrasaction="ignore")
        if new:
            self._writer.writeheader()
            self._file.flush()

    def add(self, row: dict):
        if row["run_key"] in self.rows:  # a task the engine ran twice (worker lost)
            return
        self.rows[row["run_key"]] = row
        self._writer.writerow({k: cell(v) for k, v in row.items()})
        self._file.flush()

    def rejudge(self, judge) -> int:
        """The verdict of every row already here judged again by `judge` (a Thresholds):
        a study resumed with other thresholds must not keep the old ones' verdicts beside
        its new rows. Rewrites the file when any changed; returns how many did."""
        import fcntl

        def text(v):  # as the file holds it
            return "" if v is None else str(cell(v))

        changed = 0
        for row in self.rows.values():
            verdict = judge.judge(row)
            if (text(row.get("stable")), text(row.get("stability_reason"))) != (
                    text(verdict.stable), text(verdict.reason)):
                row["stable"], row["stability_reason"] = verdict.stable, verdict.reason
                changed += 1
        if changed:
            self._file.close()
            _rewrite(self.path, self.rows.values(), self.columns)
            self._file = self.path.open("a", newline="", encoding="utf-8")
            fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
            self._writer = csv.DictWriter(self._file, fieldnames=self.columns,
                                          extrasaction="ignore")
        return changed

    def close(self):
        self._file.close()
