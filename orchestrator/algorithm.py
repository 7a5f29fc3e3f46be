"""How one communication step is ordered: swappable, as in libcosim.

``JacobiAlgorithm``: every slave steps from the exchange at t_k.
``GaussSeidelAlgorithm``: slaves step one after another in a given order,
each from the freshest outputs of those before it.
Both leave the bus holding every output at t_k + h; neither records
anything (observers do).
"""

from __future__ import annotations

import math

from .bus import SignalBus
from .errors import ScenarioError, SimulationError


class StepFailure(SimulationError):
    """An FMU call failed or returned non-finite values during stepping."""

    def __init__(self, message: str, instance: str):
        super().__init__(message)
        self.instance = instance


def _fail(port, call, status, t):
    port.slave.note_status(status)
    raise StepFailure(f"{port.slave.describe_failure(call, status)} at t = {t:.10g} s",
                      port.name)


def read_outputs(port, t):
    """Fetch a port's outputs into its buffer and check they are finite."""
    if port.n_out:
        status = port.get(port.component, port.out_vrs, port.n_out, port.out_buf)
        if status > 1:
            _fail(port, "fmi2GetReal", status, t)
        if not math.isfinite(sum(port.out_buf)):
            bad = [n for n, v in zip(port.out_names, port.out_buf) if not math.isfinite(v)]
            raise StepFailure(f"{port.name}: non-finite output {', '.join(bad)} at "
                              f"t = {t:.10g} s", port.name)


class JacobiAlgorithm:
    name = "jacobi"

    def __init__(self, bus: SignalBus, order=None):
        self.ports = list(bus.ports.values())
        self.transfers = [tr for p in self.ports for tr in bus.transfers[p.name]]

    def step(self, t: float, h: float) -> None:
        for dst, di, src, si, f, o in self.transfers:
            dst[di] = src[si] * f + o
        for p in self.ports:
            if p.n_in:
                status = p.set(p.component, p.in_vrs, p.n_in, p.in_buf)
                if status > 1:
                    _fail(p, "fmi2SetReal", status, t)
        for p in self.ports:
            status = p.do_step(p.component, t, h, 1)
            if status > 1:
                _fail(p, "fmi2DoStep", status, t)
        t_next = t + h
        for p in self.ports:
            read_outputs(p, t_next)


class GaussSeidelAlgorithm:
    name = "gauss-seidel"

    def __init__(self, bus: SignalBus, order=None):
        names = list(order) if order else list(bus.ports)
        unknown = [n for n in names if n not in bus.ports]
        if unknown or sorted(names) != sorted(bus.ports):
            raise ScenarioError(f"Gauss-Seidel order {names} must list each instance once: "
                                f"{', '.join(bus.ports)}")
        self.sequence = [(bus.ports[n], bus.transfers[n]) for n in names]

    def step(self, t: float, h: float) -> None:
        t_next = t + h
        for p, transfers in self.sequence:
            for dst, di, src, si, f, o in transfers:
                dst[di] = src[si] * f + o
            if p.n_in:
                status = p.set(p.component, p.in_vrs, p.n_in, p.in_buf)
                if status > 1:
                    _fail(p, "fmi2SetReal", status, t)
            status = p.do_step(p.component, t, h, 1)
            if status > 1:
                _fail(p, "fmi2DoStep", status, t)
            read_outputs(p, t_next)


ALGORITHMS = {cls.name: cls for cls in (JacobiAlgorithm, GaussSeidelAlgorithm)}
