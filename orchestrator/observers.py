"""Observers: what watches a run. The stepping loop records nothing itself.

Each observer has three hooks (libcosim's observer, simplified):
``simulation_initialized(execution, n_steps)``, ``step_complete(k, t)`` at a
grid point t_k = t0 + k h (after the controller's update, before the step to
t_{k+1}), and ``simulation_ended(result)``. The Python stepper calls
``step_complete`` at every point; the native stepper at every controller
sample (at least every ``Execution.CHUNK`` steps) and at the last point, and
writes the :class:`TimeSeriesRecorder`'s rows in between itself.
"""

from __future__ import annotations

import sys
import time

import numpy as np


class Observer:
    def simulation_initialized(self, execution, n_steps: int) -> None:
        pass

    def step_complete(self, k: int, t: float) -> None:
        pass

    def simulation_ended(self, result) -> None:
        pass


class TimeSeriesRecorder(Observer):
    """Every system signal at every `every`-th point, in preallocated memory.

    :meth:`results` gives a NumPy structured array with a ``time`` column,
    as ``fmpy.util.write_csv`` and ``fmpy.util.plot_result`` take it:
    system outputs and inputs by their connector names, controller signals
    by theirs, other FMU outputs as ``instance.variable``.
    """

    def __init__(self, every: int = 1):
        self.every = int(every)
        self.native_spec = None  # the layout the native stepper records into
        self.native_records = False  # True: the native stepper writes every point but the last

    @property
    def _rows(self) -> int:
        return self.native_spec.row if self.native_spec is not None else 0

    def simulation_initialized(self, execution, n_steps):
        bus = execution.bus
        self._groups = [p.out_np for p in bus.ports.values() if p.n_out]
        raw_names = [(p.name, v) for p in bus.ports.values() for v in p.out_names]
        self._names = ["time"]
        self._columns = [0]
        offset = {key: 1 + j for j, key in enumerate(raw_names)}
        aliased = set()
        for name, (src, si, f, o) in bus.measurement_sources.items():
            port = next(p for p in bus.ports.values() if p.out_buf is src)
            self._names.append(name)
            self._columns.append((offset[(port.name, port.out_names[si])], f, o))
            aliased.add((port.name, port.out_names[si]))
        for key in raw_names:
            if key not in aliased:
                self._names.append(f"{key[0]}.{key[1]}")
                self._columns.append(offset[key])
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
                    width += p.n_in
        self._data = np.full((n_steps // self.every + 2, width), np.nan)
        self._n_steps = n_steps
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
        return Recorder(data=self._data.ctypes.data, width=width, every=self.every, row=0,
                        capacity=len(self._data), n_groups=len(groups),
                        groups=ctypes.addressof(self._group_pointers),
                        sizes=ctypes.addressof(self._group_sizes))

    def step_complete(self, k, t):
        if (k % self.every or self.native_records) and k != self._n_steps:
            return
        spec = self.native_spec
        row = self._data[spec.row]
        row[0] = t
        j = 1
        for g in self._groups:
            n = len(g)
            row[j:j + n] = g
            j += n
        spec.row += 1

    def results(self) -> np.ndarray:
        data = self._data[: self._rows]
        out = np.zeros(self._rows, dtype=[(n, float) for n in self._names])
        for name, col in zip(self._names, self._columns):
            if isinstance(col, tuple):
                j, f, o = col
                out[name] = data[:, j] * f + o
            else:
                out[name] = data[:, col]
        return out


class ProgressBar(Observer):
    """A one-line progress bar on stderr, redrawn at most every 0.2 s."""

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.width = width

    def simulation_initialized(self, execution, n_steps):
        self.n, self.t_last, self.start = max(n_steps, 1), 0.0, time.perf_counter()
        self.every = max(1, n_steps // 200)

    def step_complete(self, k, t):
        if k % self.every:
            return
        now = time.perf_counter()
        if now - self.t_last < 0.2 and k < self.n:
            return
        self.t_last = now
        done = int(self.width * k / self.n)
        self.stream.write(f"\r[{'#' * done}{'.' * (self.width - done)}] "
                          f"{100 * k / self.n:5.1f}%  t = {t:.4f} s")
        self.stream.flush()

    def simulation_ended(self, result):
        self.stream.write("\n")
        self.stream.flush()


class RunFilesWriter(Observer):
    """Writes results.csv, metrics.json, run.json and the plots when a run ends."""

    def __init__(self, output_dir, plots: bool = True):
        self.output_dir, self.plots = output_dir, plots
        self.files, self.metrics = [], None

    def simulation_ended(self, result):
        from .outputs import write_run_files

        self.files, self.metrics = write_run_files(result, self.output_dir, plots=self.plots)
