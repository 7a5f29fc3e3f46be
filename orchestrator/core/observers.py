"""Observers: what watches a run. The stepping loop records nothing itself.

Each observer has three hooks (libcosim's observer, simplified):
``simulation_initialized(execution, n_steps)``, ``step_complete(k, t)`` at a
grid point t_k = t0 + k h (after the controller's update, before the step to
t_{k+1}), and ``simulation_ended(result)``. The Python stepper calls
``step_complete`` at every point; the native stepper at every controller
sample (at least every ``Execution.CHUNK`` steps, and whenever the recorder's
block is full) and at the last point, and writes the
:class:`TimeSeriesRecorder`'s rows in between itself. The last point is t_N,
or the point where a stop request (Ctrl-C, SIGTERM) was seen: ``execution.final_k``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from ..common import call_marker

#: what the recorder streams its blocks with, when not a CsvStreamWriter: a supervised
#: child (supervisor.py) sends them to the supervising process, which writes the file
stream_writer = None


class Observer:
    """What a run calls: at its start, after every point k (time t), at its end.

    ``every_step = True`` (the default): step_complete sees every point, 0 to n; the native
    stepper then comes back to Python after every step for it (results unchanged, slower).
    ``False``: it is called at some points only, about every ``Execution.COARSE_EVERY``
    steps or closer, and at the last one (a progress display)."""

    every_step = True

    def simulation_initialized(self, execution, n_steps: int) -> None:
        pass

    def step_complete(self, k: int, t: float) -> None:
        pass

    def simulation_ended(self, result) -> None:
        pass


class TimeSeriesRecorder(Observer):
    """Every system signal at every `every`-th point, recorded in bounded blocks.

    :meth:`results` gives a NumPy structured array with a ``time`` column,
    as ``fmpy.util.write_csv`` and ``fmpy.util.plot_result`` take it:
    system outputs and inputs by their connector names, controller signals
    by theirs, other FMU outputs as ``instance.variable``.

    Rows go into a block of ``block_rows`` rows (about 4 MB); the native stepper
    fills it in C and returns to Python before it overflows. A full block is
    appended to ``stream_to`` (results.csv, one write per block, so a killed run
    leaves complete rows) and kept in memory for :meth:`results` unless the
    recording is too big for memory (see :mod:`.budget`): then the file is the
    only copy and :meth:`results` is None. Before step 1 the recording's size
    is checked against the budgets, and a run too big is refused.
    """

    BLOCK_BYTES = 1 << 20  # a few blocks in a short run: written while it runs
    FLUSH_SECONDS = 1.0  # a block is written at least this often, full or not

    def __init__(self, every: int = 1, stream_to=None, keep: bool | None = None,
                 block_rows: int | None = None):
        self.every = int(every)
        self.stream_to = Path(stream_to) if stream_to is not None else None
        self.keep_request = keep  # None: keep in memory when it fits the budget
        self.block_rows = block_rows
        self.native_spec = None  # the layout the native stepper records into
        self.native_records = False  # True: the native stepper writes every point but the last
        self.plan = None
        self._writer = None
        self._write_failure = None
        self._out = None
        self._results = None

    # -- size ------------------------------------------------------------------------
    def _rows_for(self, n_steps: int) -> int:
        return n_steps // self.every + 2  # the points k = 0, every, 2 every, ... and the last

    def precheck(self, execution, n_steps: int) -> None:
        """Refuse a recording that is too big even at two columns, before any FMU loads."""
        self._plan(execution, n_steps, 2, least=True)

    def _plan(self, execution, n_steps, width, least=False):
        from ..common.budget import plan_recording

        sc = execution.scenario
        return plan_recording(self._rows_for(n_steps), width,
                              csv_folder=self.stream_to.parent if self.stream_to else None,
                              keep=self.keep_request, where=str(sc.path or "run"),
                              least=least)

    # -- layout ----------------------------------------------------------------------
    def simulation_initialized(self, execution, n_steps):
        bus = execution.bus
        self._execution = execution
        self._groups = [p.out_np for p in bus.ports.values() if p.n_out]
        raw_names = [(p.name, v) for p in bus.ports.values() for v in p.out_names]
        self._names = ["time"]
        self._columns = [0]
        offset = {key: 1 + j for j, key in enumerate(raw_names)}
        aliased = set()
        boolean = {(p.name, v) for p in bus.ports.values()
                   for v, kind in zip(p.out_names, getattr(p, "out_kinds", ()))
                   if kind == "Boolean"}
        booleans = set()  # names of Boolean columns: written True/False, as fmpy writes them
        for name, (src, si, f, o) in bus.measurement_sources.items():
            port = next(p for p in bus.ports.values() if p.out_buf is src)
            self._names.append(name)
            self._columns.append((offset[(port.name, port.out_names[si])], f, o))
            aliased.add((port.name, port.out_names[si]))
            if (port.name, port.out_names[si]) in boolean:
                booleans.add(name)
        keep = getattr(getattr(execution, "recording", None), "keep", None)
        extra = set(execution.scenario.output_variables)
        for key in raw_names:
            name = f"{key[0]}.{key[1]}"
            if key not in aliased and (keep is None or name in keep or name in extra):
                self._names.append(name)  # recording.py: what the user named, if anything
                self._columns.append(offset[key])
                if key in boolean:
                    booleans.add(name)
        width = 1 + len(raw_names)
        c = execution.controller
        if c is not None:
            self._groups += [execution.commands, execution.signals]
            for n in (*c.outputs, *c.signals):
                self._names.append(n)
                self._columns.append(width)
                width += 1
        else:  # open loop: the system inputs hold their start values; record them too
            for p in bus.ports.values():
                if p.n_in:
                    self._groups.append(p.in_np)
                    for name, targets in bus.command_targets.items():
                        for dst, di, f, o in targets[:1]:
                            if dst is p.in_buf and name not in self._names:
                                self._names.append(name)  # target = f u + o
                                self._columns.append((width + di, 1.0 / f, -o / f))
                                if getattr(p, "in_kinds", ["Real"] * (di + 1))[di] \
                                        == "Boolean":
                                    booleans.add(name)
                    width += p.n_in
        # the budgets count the columns recorded: those named, when names were given
        self.plan = self._plan(execution, n_steps, len(self._names) if keep is not None
                               else max(width, len(self._names)))
        rows = self._rows_for(n_steps)
        block = self.block_rows or self.BLOCK_BYTES // (8 * width)
        shape = (max(1, min(rows, block)), width)
        # a supervised child's block is in memory the supervisor reads (call_marker.py):
        # the rows recorded since the last flush survive the child too
        shared = call_marker.block_array(shape)
        self._data = shared if shared is not None else np.full(shape, np.nan)
        self._dtype = np.dtype([(n, np.float64) for n in self._names])
        # kept: one array for the whole recording, filled block by block (its pages are
        # touched as rows arrive: a run stopped early costs what it recorded)
        self._out = np.zeros(rows, dtype=self._dtype) if self.plan.keep_in_memory else None
        self._count = 0  # rows already moved out of the block
        self._results = None
        self._n_steps = n_steps
        self._last_flush = time.monotonic()
        if self.stream_to is not None:  # in a supervised child, a pipe to the supervisor
            header = ",".join(f'"{n}"' for n in self._names) + "\n"
            flags = [j for j, n in enumerate(self._names) if n in booleans]
            self._writer = (CsvStreamWriter(self.stream_to, header, flags)
                            if stream_writer is None
                            else stream_writer(self.stream_to, header, self._names,
                                               self._columns, flags))
        self.native_spec = self._layout(width)
        self.native_records = False

    def _layout(self, width):
        import ctypes

        from .native import Recorder

        groups = [np.ascontiguousarray(g) if not g.flags.c_contiguous else g
                  for g in self._groups]
        self._group_pointers = (ctypes.c_void_p * max(1, len(groups)))(
            *[g.ctypes.data for g in groups])
        self._group_sizes = (ctypes.c_long * max(1, len(groups)))(*[len(g) for g in groups])
        return call_marker.recorder_struct(
            Recorder, data=self._data.ctypes.data, width=width, every=self.every, row=0,
            capacity=len(self._data), n_groups=len(groups),
            groups=ctypes.addressof(self._group_pointers),
            sizes=ctypes.addressof(self._group_sizes))

    # -- recording -------------------------------------------------------------------
    def step_complete(self, k, t):
        if (k % self.every or self.native_records) and k != self._execution.final_k:
            return
        spec = self.native_spec
        if spec.row >= spec.capacity:
            self.flush()
        row = self._data[spec.row]
        row[0] = t
        j = 1
        for g in self._groups:
            n = len(g)
            row[j:j + n] = g
            j += n
        spec.row += 1
        if not spec.row & 255 and self._writer is not None \
                and time.monotonic() - self._last_flush > self.FLUSH_SECONDS:
            self.flush()

    def native_steps_allowed(self, k: int) -> int:
        """How many steps from point k the native stepper may run before the block is full
        (it records the points that are multiples of `every`); flushes a full block."""
        spec = self.native_spec
        if spec.row >= spec.capacity or (
                self._writer is not None
                and time.monotonic() - self._last_flush > self.FLUSH_SECONDS):
            self.flush()
        e = self.every
        recorded_before_k = (k + e - 1) // e  # multiples of e in [0, k)
        return e * (recorded_before_k + spec.capacity - spec.row) - k

    def _convert(self, data, out) -> None:
        convert_rows(self._names, self._columns, data, out)

    @property
    def write_failure(self) -> str | None:
        """Why results.csv does not hold every row (a full disk), or None."""
        return self._write_failure or (self._writer.failure if self._writer else None)

    def flush(self) -> None:
        """Move the block's rows out: into the results (when kept) and to the file; a file
        that failed stops the run (SimulationError), the rows so far kept."""
        if self._writer is not None and self._writer.failure is not None:
            from ..common.errors import SimulationError

            raise SimulationError(self._writer.failure)
        self._move_rows()

    def _move_rows(self) -> None:
        spec = self.native_spec
        n = spec.row
        self._last_flush = time.monotonic()
        if n == 0:
            return
        data = self._data[:n]
        if self._out is not None:  # straight into the one result array: no copies kept
            rows = self._out[self._count:self._count + n]
        else:
            rows = np.empty(n, dtype=self._dtype)
        self._convert(data, rows)
        if self._writer is not None:  # formatted and written on the writer thread
            self._writer.put(rows.view(np.float64).reshape(n, len(self._names)))
        self._count += n
        spec.row = 0

    def finish(self) -> None:
        """Write what is left and close the file (the run has ended)."""
        if self.native_spec is None:
            return
        if self._writer is None and self._out is not None:
            self._move_rows()
        if self._writer is not None:
            writer = self._writer
            try:
                self._move_rows()
            finally:
                self._writer = None
                writer.close()  # waits for the rows queued
                self._write_failure = writer.failure

    def simulation_ended(self, result):
        self.finish()

    def results(self) -> np.ndarray | None:
        """The recording as a structured array; None when it was streamed to the file only."""
        if self._results is not None:
            return self._results
        self.finish()
        if self._out is None:
            return None
        self._results = self._out[:self._count]
        return self._results


def convert_rows(names, columns, data, out) -> None:
    """A block's raw rows into `out` (structured, the output layout: ``time`` first,
    connector conversions applied): column j, or (j, f, o) for f x_j + o."""
    for name, col in zip(names, columns):
        if isinstance(col, tuple):
            j, f, o = col
            out[name] = data[:, j] * f + o
        else:
            out[name] = data[:, col]


class CsvStreamWriter:
    """Appends blocks of rows to results.csv on a thread of its own, as the run goes.

    Each block is formatted ("%.16g", as fmpy.util.write_csv) by the native library with
    the GIL released -- on the other core while the run steps -- or by Python's % where
    there is no compiler, and written with one write() (a killed run leaves whole rows).
    The queue holds at most two blocks: a slow disk slows the run instead of filling
    memory. A block the file cannot take (disk full) is cut back to the rows before it,
    so the file holds whole rows; :attr:`failure` then says which file, why, and from
    which time on the rows are missing, and later blocks are dropped."""

    def __init__(self, path: Path, header: str, booleans=()):
        import queue
        import threading

        self.booleans = tuple(booleans)  # columns written True/False (fmpy.util.write_csv)
        self.path = Path(path)
        self.file = open(path, "wb", buffering=0)
        self.file.write(header.encode())
        self.written = self.file.tell()  # bytes of whole rows in the file
        self.queue = queue.Queue(maxsize=2)
        self.failure = None  # "results.csv: No space left on device ..." once it failed
        self.thread = threading.Thread(target=self._work, name="robocosim-csv", daemon=True)
        self.thread.start()

    def put(self, table) -> None:
        if self.failure is None:
            self.queue.put(table)

    def _work(self):
        while True:
            table = self.queue.get()
            if table is None:
                return
            if self.failure is not None:
                continue
            data = memoryview(format_rows(table, self.booleans))
            done = 0
            try:
                while done < len(data):  # an unbuffered write may take part of the block
                    n = self.file.write(data[done:])
                    if not n:
                        raise OSError(28, "No space left on device")
                    done += n
                self.written += len(data)
            except OSError as err:
                # whole rows only: the block's rows that went in whole are kept, a torn
                # last one is cut off
                whole = bytes(data[:done]).rfind(b"\n") + 1
                try:
                    self.file.truncate(self.written + whole)
                    self.written += whole
                except OSError:
                    whole = 0
                kept = bytes(data[:whole]).count(b"\n")
                lost_from = table[min(kept, len(table) - 1), 0]
                self.failure = (f"{self.path}: {err.strerror or err}: the rows from "
                                f"t = {lost_from:.10g} s on are not in it")

    def close(self):
        self.queue.put(None)
        self.thread.join()
        self.file.close()


def format_rows(table, booleans=()) -> bytes:
    """Rows of a float64 table as CSV lines, each value "%.16g" (NaN as "nan"); the
    columns `booleans` as True or False, as fmpy.util.write_csv writes a Boolean."""
    from .native import format_csv

    if booleans:
        flags = set(booleans)
        return "".join(",".join(("True" if v else "False") if j in flags else f"{v:.16g}"
                                for j, v in enumerate(row)) + "\n"
                       for row in table.tolist()).encode()

    text = format_csv(table)
    if text is None:  # no native library: Python's % gives the same text
        if not len(table):
            return b""
        line = ",".join(["%.16g"] * table.shape[1]) + "\n"
        text = ((line * len(table)) % tuple(table.ravel().tolist())).encode()
    return text


#: the bar's line: percent, steps (or runs), wall time, ETA and rate (tqdm's fields)
BAR_FORMAT = ("{desc}{percentage:5.1f}%|{bar:20}| {n_fmt}/{total_fmt}{unit} "
              "[{elapsed} wall, ETA {remaining}, {rate_fmt}]{postfix}")


class ProgressBar(Observer):
    """A one-line progress bar on stderr (tqdm): percent, steps, wall time, ETA, rate and
    the simulated time, redrawn at most every 0.2 s."""

    every_step = False  # it redraws now and then: the compiled loops keep running

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.width = width
        self.bar = None

    def simulation_initialized(self, execution, n_steps):
        from tqdm import tqdm

        self.n, self.k_last = max(n_steps, 1), 0
        self.bar = tqdm(total=self.n, file=self.stream, unit=" steps", mininterval=0.2,
                        bar_format=BAR_FORMAT, dynamic_ncols=False, ncols=110,
                        leave=True, ascii=" #")

    def step_complete(self, k, t):
        if self.bar is None or k <= self.k_last:
            return
        self.bar.set_postfix_str(f"t = {t:.4f} s", refresh=False)
        self.bar.update(k - self.k_last)
        self.k_last = k

    def simulation_ended(self, result):
        if self.bar is not None:
            self.bar.close()
            self.bar = None
