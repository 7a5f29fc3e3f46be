"""A run's files: results.csv (time first), metrics.json, run.json, plots.

results.csv is written as the run goes by the recorder (see
:class:`~.observers.TimeSeriesRecorder`) when the run streams it, else here
from the results in memory; every JSON file is strict (non-finite -> null).
"""

from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

import numpy as np

from ..common.jsonio import write_json
from ..core.energy import ecco_parameters
from ..core.observers import Observer
from .metrics import compute_metrics

log = logging.getLogger("robocosim")


#: the result file formats: results.csv (the default) or results.npz (NumPy, one array per
#: column, by name: much faster to write and read for a long run)
RESULT_FORMATS = ("csv", "npz")
#: with results.npz (written whole at the end) the rows are streamed here as they are
#: recorded, so a run whose FMU kills it keeps them: turned into results.npz by the
#: supervisor (run/supervisor.py), removed once the run has written results.npz itself
NPZ_ROWS = ".results.npz.rows.csv"
CSV_WRITE_ROWS = 65536  # rows formatted at a time: the text of a block stays small


def write_csv(path: Path, results: np.ndarray) -> None:
    """The CSV layout of ``fmpy.util.write_csv`` (quoted header, %.16g), written fast
    (observers.format_rows: in C when the native library is there)."""
    from ..core.observers import format_rows

    names = results.dtype.names
    with _whole(path) as f:
        f.write((",".join(f'"{n}"' for n in names) + "\n").encode())
        for start in range(0, len(results), CSV_WRITE_ROWS):
            block = results[start:start + CSV_WRITE_ROWS]
            f.write(format_rows(np.column_stack([block[n] for n in names])))


def read_rows_csv(path: Path) -> np.ndarray:
    """A results CSV as written by the run (quoted names; Booleans as True/False) as the
    structured float64 array a run keeps in memory."""
    with open(path) as f:
        names = [n.strip().strip('"') for n in f.readline().strip().split(",")]
    words = {"True": 1.0, "False": 0.0}
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64,
                       converters=lambda text: words.get(text, None) or float(text))
    rows = np.zeros(len(table), dtype=[(n, np.float64) for n in names])
    for j, n in enumerate(names):
        rows[n] = table[:, j]
    return rows


def write_npz(path: Path, results: np.ndarray) -> None:
    """results.npz: one float64 array per column, named as results.csv's header
    (``np.load(path)["x"]``), uncompressed."""
    with _whole(path) as f:
        np.savez(f, **{n: np.ascontiguousarray(results[n]) for n in results.dtype.names})


@contextlib.contextmanager
def _whole(path: Path):
    """A file written whole or not at all: into a temporary one beside it, renamed when
    done (a full disk leaves no truncated results file); an OSError names `path`."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.part")
    try:
        with open(tmp, "wb") as f:
            yield f
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OSError(err.errno, err.strerror, str(path)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def run_metadata(scenario, execution=None, result=None, packages=None) -> dict:
    """What ran, with what and where from: run.json. `execution` adds the FMUs actually
    used (after [replace]), the stepper and the digests; `result` how the run ended."""
    from ..common.provenance import digests, package_versions

    sc = scenario
    decimation = sc.controller_decimation() if sc.controller else None
    meta = {
        "scenario": str(sc.path) if sc.path else None, "name": sc.name,
        "system": str(sc.system), "start_time_s": sc.start_time, "stop_time_s": sc.stop_time,
        "step_size_s": sc.step_size, "algorithm": sc.algorithm, "order": sc.order,
        "coupling": sc.coupling, "step_rejection": sc.step_rejection,
        "rejection_max_change": sc.rejection_max_change,
        # as given (the scenario, --controller-period), else the step: not step x decimation,
        # which prints 3e-4 as 0.00030000000000000003
        "controller_period_s": (sc.controller_period or sc.step_size) if decimation else None,
        "record_every": sc.record_every,
        "power_bonds": getattr(sc, "power_bonds", []),  # energy.py; ecco's parameters:
        "ecco": ecco_parameters(sc),
        "start_values": sc.start_values, "replace": sc.replace,
        "ports": {k: (vars(v) if hasattr(v, "__dataclass_fields__") else v)
                  for k, v in sc.ports.items()},
    }
    # every start value set, typed (SSD bindings, initial state, the scenario's), where known
    applied = getattr(result, "start_values", None) or getattr(execution, "applied_start_values",
                                                               None)
    if applied:
        meta["start_values"] = applied
    if execution is not None:
        components = {n: str(p) for n, p in execution.system.components.items()}
        meta.update(
            fmus=components, stepper="native" if execution.native is not None else "python",
            controller=execution.controller.describe() if execution.controller else None,
            initial_state=execution.initial_state,
            # the controller's plant quantities (run/plant.py): values and where from
            plant={name: {"values": list(v), "from": execution.plant_sources.get(name)}
                   for name, v in getattr(execution, "plant", {}).items()},
            controller_fmu=sc.controller_fmu or None,
            digests=digests(sc.path, sc.system, components),
            packages=packages or package_versions())
        meta["warnings"] = list(getattr(getattr(execution, "fit", None), "warnings", []))
        meta["initialization"] = getattr(execution, "initialization", None)
        if hasattr(execution.algorithm, "options"):  # e.g. implicit's, defaults included
            meta["algorithm_options"] = execution.algorithm.options()
        notes = list(getattr(getattr(execution, "fit", None), "notes", None) or [])
        if notes:  # what `check` notes (a negative unit factor, a unit redefined): kept too
            meta["fit_notes"] = notes
    if result is not None:
        meta.update(controller=result.controller, initial_state=result.initial_state,
                    completed=result.completed, stop_reason=result.stop_reason,
                    stop_time_reached_s=result.stop_time_reached, steps=result.steps)
    else:
        meta.update(completed=False, stop_reason="running")
    return meta


def write_run_files(result, output_dir, plots: bool = True, metadata: dict | None = None,
                    result_format: str = "csv") -> tuple[list[Path], dict]:
    """Write a run's files; returns them and the metrics written. `metadata`: run.json's
    contents as written when the run started (the end of the run is added).
    `result_format`: "csv" (results.csv) or "npz" (results.npz, from the results in memory)."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    if result_format not in RESULT_FORMATS:
        raise ValueError(f"result format {result_format!r} is not one of "
                         f"{', '.join(RESULT_FORMATS)}")
    files = [out / f"results.{result_format}", out / "metrics.json", out / "run.json"]
    streamed = getattr(result, "results_file", None)
    failed = []  # each file tried (a full disk may still take the small ones), then said

    def attempt(write, *args):
        try:
            write(*args)
        except OSError as err:
            failed.append(err)

    if result_format == "npz":
        attempt(write_npz, files[0], result.results)
    elif streamed is None or Path(streamed).resolve() != files[0].resolve():
        attempt(write_csv, files[0], result.results)
    if failed:  # no results file: the metrics and run.json must not say all went well
        result.completed = False
        result.stop_reason = f"{files[0]}: not written: {failed[0].strerror or failed[0]}"
    metrics = compute_metrics(result)
    from .verdict import judge  # the thresholds' verdict; `run` adds the margin and rejudges

    metrics.update(judge(metrics).as_dict())
    attempt(write_json, files[1], metrics)
    meta = {**(metadata or {}), **run_metadata(result.scenario, result=result)}
    attempt(write_json, files[2], meta)
    if failed:
        names = ", ".join(Path(e.filename).name if e.filename else "?" for e in failed)
        err = OSError(failed[0].errno, failed[0].strerror, f"{out}/{{{names}}}"
                      if len(failed) > 1 else failed[0].filename)
        err.files = [f for f in files if f.exists()]
        err.metrics = metrics  # computed all the same: the caller shows them
        raise err
    if plots and result.results is None:
        log.warning("plots not written: the recording was too big to keep in memory "
                    "(results.csv has it all)")
    elif plots and len(result.results) > 1:
        from .plots import plot_run

        try:
            files += plot_run(result.results, out, title=result.scenario.name)
        except Exception as err:  # plots must never cost the user the numbers
            log.warning("plots not written: %s", err)
    return files, metrics


class RunFilesWriter(Observer):
    """Writes run.json when a run starts (provenance: what runs, from which files) and
    metrics.json, run.json and the plots when it ends; results.csv too unless the
    recorder streamed it there."""

    def __init__(self, output_dir, plots: bool = True, result_format: str = "csv"):
        self.output_dir, self.plots = Path(output_dir), plots
        self.result_format = result_format
        self.files, self.metrics, self.metadata = [], None, None
        self.packages = None
        self.failure = None  # "DIR/metrics.json: No space left on device": not written

    def precheck(self, execution, n_steps):
        from ..common.provenance import package_versions

        self.packages = package_versions()  # 0.1 s, not counted in the run's wall time

    def simulation_initialized(self, execution, n_steps):

        self.metadata = run_metadata(execution.scenario, execution, packages=self.packages)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        write_json(self.output_dir / "run.json", self.metadata)

    def simulation_ended(self, result):
        try:
            self.files, self.metrics = write_run_files(
                result, self.output_dir, plots=self.plots, metadata=self.metadata,
                result_format=self.result_format)
        except OSError as err:  # a full disk: said by the caller, the results so far kept
            where = err.filename or self.output_dir
            self.failure = f"{where}: not written: {err.strerror or err}"
            self.files = getattr(err, "files", [])
            self.metrics = getattr(err, "metrics", None)
