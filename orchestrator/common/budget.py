"""How much a run's recording will take, and whether the machine has it.

A recording is rows x columns doubles: in memory 8 bytes a value, twice over
(the recorder's blocks and the results array built from them); in
results.csv about 24 bytes a value (``%.16g`` and a separator). The budgets:
half the memory the kernel reports available (``MemAvailable`` of
/proc/meminfo) and the free space of the output folder's disk.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from .errors import ScenarioError

BYTES_IN_MEMORY = 2 * 8  # per value: the blocks, then the results array
BYTES_IN_CSV = 24  # per value, "%.16g," of a typical signal
MEMORY_SHARE = 0.5  # of MemAvailable
WAY_OUT = ("record fewer points ([output] record_every = N; the metrics then see those "
           "points only), record fewer signals ([output] variables), or take a longer step "
           "or a shorter run")


def memory_available() -> int | None:
    """Bytes the kernel can give without swapping (MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def disk_free(folder) -> int | None:
    """Free bytes on the disk holding `folder` (or its nearest existing parent)."""
    p = Path(folder).resolve()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free
    except OSError:
        return None


def human(n: float) -> str:
    for unit in ("bytes", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} EB"


@dataclass
class RecordingPlan:
    rows: int
    columns: int
    keep_in_memory: bool  # False: results.csv only (a very long run)

    @property
    def memory_bytes(self) -> int:
        return self.rows * self.columns * BYTES_IN_MEMORY

    @property
    def csv_bytes(self) -> int:
        return self.rows * self.columns * BYTES_IN_CSV


def plan_recording(rows: int, columns: int, csv_folder=None, keep: bool | None = None,
                   where: str = "run", least: bool = False) -> RecordingPlan:
    """Decide where a recording of `rows` x `columns` goes, or refuse it before step 1.

    Without `csv_folder` the recording must fit the memory budget. With it, it must
    fit the disk; it is also kept in memory when it fits there (or when `keep` says
    so: then it must fit), else it is streamed to the file only.
    """
    plan = RecordingPlan(rows, columns, keep_in_memory=True)
    # least: the columns are not known yet (before the FMUs load), `columns` is a floor
    size = f"{rows} rows x {'at least ' if least else ''}{columns} columns"
    about = "at least" if least else "about"
    if csv_folder is not None:
        free = disk_free(csv_folder)
        if free is not None and plan.csv_bytes > free:
            raise ScenarioError(
                f"{where}: results.csv would take {about} {human(plan.csv_bytes)} ({size}) "
                f"and "
                f"{csv_folder} has {human(free)} free: {WAY_OUT}")
    available = memory_available()
    budget = None if available is None else int(available * MEMORY_SHARE)
    fits = budget is None or plan.memory_bytes <= budget
    if fits or (csv_folder is not None and keep is not True):
        plan.keep_in_memory = fits and keep is not False
        return plan
    raise ScenarioError(
        f"{where}: the recording would take {about} {human(plan.memory_bytes)} of memory "
        f"({size}; the budget is half the {human(available)} available): {WAY_OUT}")
