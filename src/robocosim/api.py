"""robocosim from Python: notebooks and scripts, on the functions the command line uses.

    import robocosim
    r = robocosim.run("scenarios/sim2_task_space.toml", stop_time=0.5,
                      set={"controller.beta": 100.0})
    r["x"], r.metrics["max_task_error_mm"], r.status, r.verdict, r.stability_reason
    r.plot(["x", "x_d"], path="x.png")

:func:`run` prepares its scenario with ``robocosim run``'s own function
(``orchestrator.cli.run.prepare_scenario``: the same checks, the same one-line errors,
:class:`~robocosim.orchestrator.common.errors.RobocosimError`) and runs it in memory,
writing files only when ``output_dir`` is given. :func:`sweep` and :func:`robustness` run
the commands of those names with their options spelled as keywords
(``step_sizes=[1e-4, 2e-4]`` is ``--step-sizes 0.0001,0.0002``) and return their tables.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robocosim.orchestrator.common.errors import RobocosimError
from robocosim.orchestrator.core.observers import Observer

#: how a run ended, as the command's exit codes say it (0, 1, 130/143)
STATUSES = ("completed", "stopped", "interrupted")


@dataclass
class Result:
    """One run: its time series (``result["x"]``, numpy arrays by column name), metrics
    (those of metrics.json), verdict, stop reason and provenance (run.json's)."""

    results: np.ndarray  # structured, 'time' first: fmpy.util.write_csv's layout
    metrics: dict
    completed: bool
    stop_reason: str
    provenance: dict
    interrupted: int | None = None
    output_dir: Path | None = None

    @property
    def status(self) -> str:
        """completed, stopped (a failure ended it early) or interrupted (a signal)."""
        return "completed" if self.completed else "interrupted" if self.interrupted \
            else "stopped"

    @property
    def stable(self) -> bool | None:
        """The run's one stability verdict (metrics.json ``stable``, as ``robocosim run``
        judges it): True, False, or None (not judged)."""
        return self.metrics.get("stable")

    @property
    def stability_reason(self) -> str:
        """Why: the signal, its value and the threshold (metrics.json)."""
        return str(self.metrics.get("stability_reason") or "")

    @property
    def verdict(self) -> str:
        """The stability verdict as every table shows it: stable, UNSTABLE, not judged."""
        from robocosim.orchestrator.outputs.verdict import verdict_cell

        return verdict_cell(self.stable)

    @property
    def columns(self) -> tuple[str, ...]:
        return self.results.dtype.names

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise RobocosimError(f"no column '{name}' in the results (columns: "
                                 f"{', '.join(self.columns)})")
        return self.results[name]

    def to_csv(self, path) -> Path:
        """results.csv as ``robocosim run`` writes it."""
        from robocosim.orchestrator.outputs.run_files import write_csv

        path = Path(path)
        write_csv(path, self.results)
        return path

    def plot(self, signals=None, path=None, ax=None):
        """Signals against time (default: every column): into ``path`` (a PNG), else onto
        ``ax`` or a new figure, which is returned (matplotlib, no display needed)."""
        from robocosim.orchestrator.outputs.plots import plot_columns

        return plot_columns(self.results, signals, path=path, ax=ax)

    def __repr__(self) -> str:
        return (f"Result({self.status}, {self.verdict}, {len(self.results)} rows x "
                f"{len(self.columns)} "
                f"columns, stop_reason={self.stop_reason!r})")


def _not_from_a_workers_import(what: str) -> None:
    """A Dask worker starts as a new Python process that imports the user's script again
    (as ``__mp_main__``); a script without an ``if __name__ == "__main__":`` guard would
    then run its studies and runs once more in every worker. Such a call, from the
    script's top level in a worker, ends that process with one line instead (the study's
    own process then says the workers did not start, and why)."""
    import sys

    frame = sys._getframe(2)
    while frame is not None:
        if frame.f_code.co_name == "<module>" and \
                frame.f_globals.get("__name__") == "__mp_main__":
            raise SystemExit(f"robocosim.{what}: called again by a worker process importing "
                             f"{frame.f_code.co_filename}: put the script's work under `if "
                             "__name__ == \"__main__\":`")
        frame = frame.f_back


def _number(name: str, value):
    if value is None:
        return None
    import numbers

    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise RobocosimError(f"{name}={value!r}: must be a number")
    return float(value)


def _flag(name: str, value) -> bool:
    """A yes/no keyword: True or False only ("no" would be true, as any text)."""
    if not isinstance(value, (bool, np.bool_)):
        raise RobocosimError(f"{name}={value!r}: give True or False")
    return bool(value)


def _folder(name: str, value):
    """A folder keyword: a path (str or os.PathLike), else refused (5 is not a folder)."""
    import os

    if value is not None and not isinstance(value, (str, os.PathLike)):
        raise RobocosimError(f"{name}={value!r}: must be a path (str or pathlib.Path)")
    return value


def _set_items(values) -> list[str]:
    """``set={"arm.m2": 0.5}`` as --set's NAME=VALUE texts, typed by what each sets."""
    if values is None:
        return []
    if not isinstance(values, dict):
        raise RobocosimError(f"set={values!r}: must be a dict NAME -> value")
    items = []
    for name, value in values.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (int, float, str)):
            text = repr(value) if isinstance(value, float) else str(value)
        else:
            raise RobocosimError(f"set: {name} = {value!r}: must be a number, boolean or "
                                 "string")
        items.append(f"{name}={text}")
    return items


class _Provenance(Observer):
    """run.json's contents when the run starts (the FMUs used, digests, packages)."""

    every_step = False  # it watches no step

    def __init__(self):
        self.metadata = None
        self.packages = None

    def precheck(self, execution, n_steps):
        from robocosim.orchestrator.common.provenance import package_versions

        self.packages = package_versions()

    def simulation_initialized(self, execution, n_steps):
        from robocosim.orchestrator.outputs.run_files import run_metadata

        self.metadata = run_metadata(execution.scenario, execution, packages=self.packages)


def run(scenario, *, step_size=None, stop_time=None, algorithm=None, controller_period=None,
        set=None, record_every=None, record=None, strict_units=False, stepper="auto",
        output_dir=None, overwrite=False, plots=False, margin=True) -> Result:
    """Run a scenario (.toml) or an SSP system (folder, .ssd, .ssp) and return its
    :class:`Result`. Keywords are ``robocosim run``'s options; ``output_dir`` writes the
    run's files there too (results.csv, metrics.json, run.json, the plots if ``plots``).
    The verdict is the command's: the thresholds and, unless ``margin=False``
    (``--no-margin``), the stability margin of a completed run."""
    _not_from_a_workers_import("run")
    strict_units, overwrite, plots, margin = (
        _flag(n, v) for n, v in (("strict_units", strict_units), ("overwrite", overwrite),
                                 ("plots", plots), ("margin", margin)))
    from robocosim.orchestrator.cli.run import _add_verdict, _claim_output_dir, prepare_scenario
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder
    from robocosim.orchestrator.outputs.metrics import compute_metrics
    from robocosim.orchestrator.outputs.run_files import run_metadata
    from robocosim.orchestrator.run.execution import run_scenario

    if record_every is not None and (isinstance(record_every, bool)
                                     or not isinstance(record_every, int)):
        raise RobocosimError(f"record_every={record_every!r}: must be a whole number >= 1")
    args = argparse.Namespace(
        scenario=Path(scenario), step_size=_number("step_size", step_size),
        stop_time=_number("stop_time", stop_time), algorithm=algorithm,
        controller_period=_number("controller_period", controller_period),
        set=_set_items(set), record_every=record_every,
        record=[record] if isinstance(record, str) else list(record or []),
        strict_units=bool(strict_units), format="csv", reference=False,
        output_dir=None if _folder("output_dir", output_dir) is None else str(output_dir),
        overwrite=overwrite)
    if algorithm is not None and not isinstance(algorithm, str):
        raise RobocosimError(f"algorithm={algorithm!r}: must be a name")
    sc = prepare_scenario(args)
    provenance = _Provenance()
    if output_dir is None:
        recorder = TimeSeriesRecorder(sc.record_every, keep=True)
        result = run_scenario(sc, [recorder, provenance], stepper=stepper)
        metrics, signum = _add_verdict(sc, result, None, compute_metrics(result),
                                       margin=margin)
        out = None
    else:
        from robocosim.orchestrator.outputs.run_files import RunFilesWriter

        out, lock = _claim_output_dir(args, sc)
        with lock:
            recorder = TimeSeriesRecorder(sc.record_every, stream_to=out / "results.csv",
                                          keep=True)
            writer = RunFilesWriter(out, plots=plots)
            result = run_scenario(sc, [recorder, writer, provenance], stepper=stepper)
        if writer.failure is not None:
            raise RobocosimError(f"run files not written: {writer.failure}")
        metrics, signum = _add_verdict(sc, result, out, dict(writer.metrics), margin=margin)
    if signum is not None:  # Ctrl-C (or SIGTERM) while the margin was measured
        raise KeyboardInterrupt(metrics.get("margin_error"))
    meta = {**(provenance.metadata or {}), **run_metadata(result.scenario, result=result)}
    return Result(results=recorder.results(), metrics=metrics, completed=result.completed,
                  stop_reason=result.stop_reason, provenance=meta,
                  interrupted=result.interrupted, output_dir=out)


# -- the studies: their commands, options as keywords ------------------------------------


@dataclass
class Table:
    """A CSV table of a study: columns by name as numpy arrays (numbers as floats, an
    empty cell NaN; text as str), rows as dicts."""

    path: Path
    rows: list[dict] = field(default_factory=list)

    @classmethod
    def read(cls, path: Path) -> Table:
        with open(path, newline="", encoding="utf-8") as f:
            return cls(Path(path), list(csv.DictReader(f)))

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.rows[0]) if self.rows else ()

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise RobocosimError(f"{self.path.name}: no column '{name}' (columns: "
                                 f"{', '.join(self.columns)})")
        cells = [row[name] for row in self.rows]
        try:
            return np.array([float(c) if c != "" else math.nan for c in cells])
        except ValueError:
            return np.array(cells, dtype=str)


@dataclass
class Study:
    """A study's folder, its exit status as the command's (0 done, 1 every run failed or
    a claim failed, 130 interrupted) and its CSV tables by file stem."""

    folder: Path
    status: int
    tables: dict

    def __getitem__(self, name: str) -> Table:
        if name not in self.tables:
            raise RobocosimError(f"{self.folder}: no table '{name}' (tables: "
                                 f"{', '.join(self.tables)})")
        return self.tables[name]


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return ",".join(_text(v) for v in value)
    return str(value)


def _argv(command: str, scenario, options: dict) -> list[str]:
    """The command line a study's keywords stand for, against its parser's own options:
    an unknown keyword is refused naming the ones there are."""
    from robocosim.orchestrator.cli.main import make_parser

    sub = next(a for a in make_parser()._actions if isinstance(a, argparse._SubParsersAction))
    actions = {a.dest: a for a in sub.choices[command]._actions if a.option_strings}
    argv = [command, str(scenario)]
    for key, value in options.items():
        action = actions.get(key)
        if action is None or key in ("help", "verbose", "log_level"):
            names = sorted(k for k in actions if k not in ("help", "verbose", "log_level"))
            raise RobocosimError(f"robocosim.{command}(): no option '{key}' (options: "
                                 f"{', '.join(names)})")
        option = action.option_strings[-1]
        if value is None or value is False and action.nargs == 0:
            continue
        if action.nargs == 0:  # a flag: True or False, not a text that reads as true
            if not isinstance(value, (bool, np.bool_)):
                raise RobocosimError(f"robocosim.{command}(): {key}={value!r}: a flag, give "
                                     "True or False")
            argv.append(option)
        elif isinstance(action, argparse._AppendAction):  # repeatable: NAME=VALUES or items
            items = ([f"{k}={_text(v)}" for k, v in value.items()] if isinstance(value, dict)
                     else [_text(v) for v in value] if isinstance(value, (list, tuple))
                     else [_text(value)])
            for item in items:
                argv += [option, item]
        else:
            argv += [option, _text(value)]
    return argv


def _study(command: str, scenario, output_dir, options: dict) -> Study:
    from robocosim.orchestrator.cli.main import make_parser

    _not_from_a_workers_import(command)
    if output_dir is None:
        raise RobocosimError(f"robocosim.{command}(): give output_dir (the folder of its "
                             "runs.csv; the same folder resumes the study)")
    _folder("output_dir", output_dir)
    parser = make_parser()
    argv = _argv(command, scenario, {**options, "output_dir": output_dir})
    said = io.StringIO()
    try:
        with contextlib.redirect_stderr(said):
            args = parser.parse_args(argv)
    except SystemExit:  # argparse's one line, as the command says it
        raise RobocosimError(said.getvalue().strip().splitlines()[-1]) from None
    status = args.func(args)
    folder = Path(output_dir)
    tables = {p.stem: Table.read(p) for p in sorted(folder.glob("*.csv"))}
    return Study(folder, status, tables)


def sweep(scenario, *, output_dir, **options) -> Study:
    """``robocosim sweep``: ``sweep("s.toml", step_sizes=[1e-4, 5e-4],
    algorithms=["jacobi", "gauss-seidel"], output_dir="out/sweep")``; tables ``runs`` and
    ``max_stable_step``."""
    return _study("sweep", scenario, output_dir, options)


def robustness(scenario, *, output_dir, **options) -> Study:
    """``robocosim robustness``: ``robustness("s.toml", step_sizes=[1e-4],
    vary={"controller.motor_factor": "0.9:3"}, criterion=["max_task_error_mm<=20"],
    output_dir="out/rb")``; tables ``runs``, ``margins``, ``samples``, ``front``, ..."""
    return _study("robustness", scenario, output_dir, options)


__all__ = ["Result", "Study", "Table", "robustness", "run", "sweep"]
