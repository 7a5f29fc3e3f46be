"""The signal bus: every value the master moves, in preallocated ctypes arrays.

Built once from the system structure; the stepping loop then only indexes
these arrays. Per slave: one output array (all of its outputs anybody
reads), one input array (all of its connected inputs). Connections become
``transfers`` (input slot <- output slot, with the SSP linear transformation),
system inputs become command targets, system outputs become measurement
sources, system parameters become start-value targets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..common.errors import ScenarioError, SystemError_
from .structure import SystemStructure


def is_python_fmu(slave) -> bool:
    """A pythonfmu FMU (its resources name the Python slave module): every FMI call of it
    runs Python, so it takes the GIL itself."""
    from pathlib import Path

    folder = getattr(slave, "_unzip_dir", None)
    return folder is not None and (Path(folder) / "resources" / "slavemodule.txt").is_file()


def keeping_gil(fn):
    """The ctypes function `fn` called without releasing the GIL around it (PYFUNCTYPE).

    fmpy binds the FMI functions as a CDLL does: each call releases the GIL, and a pythonfmu
    FMU takes it straight back (PyGILState_Ensure) -- two hand-offs a call for nothing. Only
    for pythonfmu FMUs: a C FMU whose threads call back into Python while a call waits for
    them would deadlock with the GIL held."""
    import ctypes

    if not isinstance(fn, ctypes._CFuncPtr) or fn.argtypes is None:
        return fn  # a Python wrapper (FMI 3.0): leave it
    proto = ctypes.PYFUNCTYPE(fn.restype, *fn.argtypes)
    held = proto(ctypes.cast(fn, ctypes.c_void_p).value)
    held._source = fn  # the library stays referenced through fmpy's function
    return held


@dataclass
class Port:
    """One slave's side of the bus."""

    name: str
    slave: object
    out_names: list[str] = field(default_factory=list)
    in_names: list[str] = field(default_factory=list)

    def allocate(self):
        s = self.slave
        self.component = s.component
        self.get, self.set, self.do_step = s.raw_get_real, s.raw_set_real, s.raw_do_step
        self.holds_gil = is_python_fmu(s)
        if self.holds_gil:  # its every call takes the GIL: keep it over the call
            self.get, self.set, self.do_step = (keeping_gil(f) for f in (self.get, self.set,
                                                                          self.do_step))
        self.out_vrs, self.out_buf = s.real_port(self.out_names)
        self.in_vrs, self.in_buf = s.real_port(self.in_names)
        self.n_out, self.n_in = len(self.out_names), len(self.in_names)
        self.out_np = np.ctypeslib.as_array(self.out_buf) if self.n_out else np.zeros(0)
        self.in_np = np.ctypeslib.as_array(self.in_buf) if self.n_in else np.zeros(0)

    def load_inputs(self):
        """Fill the input array with the FMU's current input values (its start values)."""
        if self.n_in:
            status = self.get(self.component, self.in_vrs, self.n_in, self.in_buf)
            if status > 1:
                self.slave._check("fmi2GetReal of inputs", status)


class SignalBus:
    def __init__(self, system: SystemStructure, slaves: dict, extra_outputs=()):
        self.system = system
        self.ports = {name: Port(name, slave) for name, slave in slaves.items()}
        self._out_index: dict[tuple[str, str], int] = {}
        # collect the outputs each port must deliver and the inputs it receives
        component_links, command_links, measurement_links, parameter_links = [], [], [], []
        for c in system.connections:
            if c.start.element and c.end.element:
                component_links.append(c)
            elif c.start.element is None and c.end.element:
                kind = system.connectors[c.start.connector]
                (command_links if kind == "input" else parameter_links).append(c)
            elif c.start.element and c.end.element is None:
                measurement_links.append(c)
            else:
                raise SystemError_(f"{system.path}: connection {c.start} -> {c.end} joins two "
                                   "system connectors")
        for name in extra_outputs:
            inst, _, var = name.partition(".")
            if inst not in self.ports or not var:
                raise ScenarioError(f"output variable '{name}': expected instance.variable "
                                    f"with instance one of {', '.join(self.ports)}")
            v = self.ports[inst].slave.variable(var)
            if v.causality not in ("output", "local", "parameter", "calculatedParameter"):
                raise ScenarioError(f"output variable '{name}' is {v.causality}, not readable")
            self._output_slot(inst, var)
        for c in component_links + measurement_links:
            self._output_slot(c.start.element, c.start.connector)
        for c in component_links + command_links:
            port = self.ports[c.end.element]
            if c.end.connector not in port.in_names:
                port.in_names.append(c.end.connector)
        for port in self.ports.values():
            port.allocate()

        def in_slot(c):
            port = self.ports[c.end.element]
            return port.in_buf, port.in_names.index(c.end.connector)

        def out_slot(c):
            port = self.ports[c.start.element]
            return port.out_buf, self._out_index[(c.start.element, c.start.connector)]

        #: per destination port: (dst, di, src, si, factor, offset)
        self.transfers = {name: [] for name in self.ports}
        self.transfer_sources = {name: set() for name in self.ports}
        for c in component_links:
            dst, di = in_slot(c)
            src, si = out_slot(c)
            self.transfers[c.end.element].append((dst, di, src, si, c.factor, c.offset))
            self.transfer_sources[c.end.element].add(c.start.element)
        #: system input name -> [(dst, di, factor, offset)]
        self.command_targets = {n: [] for n in system.inputs_of_system()}
        for c in command_links:
            dst, di = in_slot(c)
            self.command_targets[c.start.connector].append((dst, di, c.factor, c.offset))
        #: system output name -> (src, si, factor, offset)
        self.measurement_sources = {}
        for c in measurement_links:
            src, si = out_slot(c)
            self.measurement_sources[c.end.connector] = (src, si, c.factor, c.offset)
        self._command_links = command_links
        #: system parameter -> [(instance, variable, factor, offset)]
        self.parameter_targets = {}
        for c in parameter_links:
            self.parameter_targets.setdefault(c.start.connector, []).append(
                (c.end.element, c.end.connector, c.factor, c.offset))

    def input_targets_by_name(self) -> dict:
        """system input -> [(instance, variable, factor, offset)], for start values."""
        targets = {}
        for c in self._command_links:
            targets.setdefault(c.start.connector, []).append(
                (c.end.element, c.end.connector, c.factor, c.offset))
        return targets

    def _output_slot(self, inst: str, var: str) -> int:
        key = (inst, var)
        if key not in self._out_index:
            port = self.ports[inst]
            self._out_index[key] = len(port.out_names)
            port.out_names.append(var)
        return self._out_index[key]

    def _require(self, names, table, what):
        missing = [n for n in names if n not in table]
        if missing:
            raise ScenarioError(f"system {self.system.path} has no {what} connector(s) "
                                f"{', '.join(missing)} the controller needs "
                                f"(it has: {', '.join(table) or 'none'})")

    def measurement_reader(self, names):
        """A function returning the system outputs `names` as a tuple of floats.

        Without conversions (factor 1, offset 0) it slices each source array once and
        picks the values out (itemgetter): no per-value indexing in Python."""
        from operator import itemgetter

        self._require(names, self.measurement_sources, "output")
        sources = [self.measurement_sources[n] for n in names]
        if all(f == 1.0 and o == 0.0 for _, _, f, o in sources):
            buffers, base = [], {}
            for src, _, _, _ in sources:
                if id(src) not in base:
                    base[id(src)] = sum(len(b) for b in buffers)
                    buffers.append(src)
            positions = [base[id(src)] + si for src, si, _, _ in sources]
            if len(positions) == 1:
                (src, si, _, _), = sources
                return lambda: (src[si],)
            pick = itemgetter(*positions)
            if len(buffers) == 1:
                (only,) = buffers
                return lambda: pick(only[:])
            if len(buffers) == 2:
                first, second = buffers
                return lambda: pick(first[:] + second[:])
            return lambda: pick([v for b in buffers for v in b[:]])
        return lambda: tuple([src[si] * f + o for src, si, f, o in sources])

    def command_writer(self, names):
        """A function writing the system inputs `names` from a sequence of floats."""
        self._require(names, self.command_targets, "input")
        targets = [(j, dst, di, f, o) for j, n in enumerate(names)
                   for dst, di, f, o in self.command_targets[n]]

        def write(values):
            for j, dst, di, f, o in targets:
                dst[di] = values[j] * f + o

        return write
