"""How one communication step is ordered: swappable, as in libcosim.

``JacobiAlgorithm``: every slave steps from the exchange at t_k.
``GaussSeidelAlgorithm``: slaves step one after another in a given order,
each from the freshest outputs of those before it.
Both leave the bus holding every output at t_k + h; neither records
anything (observers do).
"""

from __future__ import annotations

import math

from ..common.errors import ScenarioError, SimulationError
from .bus import SignalBus
from .slave import DISCARD


class StepFailure(SimulationError):
    """An FMU call failed or returned non-finite values during stepping."""

    def __init__(self, message: str, instance: str):
        super().__init__(message)
        self.instance = instance


class StepDiscarded(StepFailure):
    """fmi2DoStep returned fmi2Discard (FMI 2.0 section 4.2.3), or an FMI 3.0 step returned
    early or asked to end: the FMU stopped at ``last_time``. ``terminated``: it asks the
    master to end the simulation there (fmi2Terminated, terminateSimulation), which ends the
    run as completed; else the step could not be done and the run stops."""

    def __init__(self, message: str, instance: str, last_time: float, terminated: bool):
        super().__init__(message, instance)
        self.last_time, self.terminated = last_time, terminated


def discarded(port, t: float) -> StepDiscarded:
    """What a discarded step from t means, from the FMU's status queries."""
    from .slave import errors_logged

    terminated, last = port.slave.stop_status(t)
    fmi3 = port.slave.fmi_version.startswith("3")
    call = "fmi3DoStep" if fmi3 else "fmi2DoStep"
    if terminated and errors_logged.get(port.name):  # an error, whatever the flag says
        return StepDiscarded(f"{port.slave.describe_failure(call, DISCARD)} at "
                             f"t = {t:.10g} s", port.name, last, False)
    if terminated:
        flag = "terminateSimulation" if fmi3 else "fmi2Terminated"
        return StepDiscarded(f"{port.name} ended the simulation at t = {last:.10g} s "
                             f"({flag} in the step from t = {t:.10g} s)", port.name, last,
                             True)
    early = fmi3 and getattr(port.slave, "last_step_status", DISCARD) != DISCARD
    said = (f"{port.name}: fmi3DoStep returned early" if early
            else port.slave.describe_failure(call, DISCARD))
    return StepDiscarded(f"{said} in the step from t = {t:.10g} s; its last successful time "
                         f"is {last:.10g} s and it does not ask to end the simulation",
                         port.name, last, False)


def _fail(port, call, status, t):
    if call == "fmi2DoStep" and status == DISCARD:
        raise discarded(port, t)
    port.slave.note_status(status)
    raise StepFailure(f"{port.slave.describe_failure(call + variables_of(port, call), status)}"
                      f" at t = {t:.10g} s", port.name)


def variables_of(port, call: str) -> str:
    """' of i1, i2' for a get or set of a port's variables (the call names no more)."""
    names = port.out_names if "Get" in call else port.in_names if "Set" in call else ()
    if not names:
        return ""
    shown = ", ".join(names[:6]) + (f" and {len(names) - 6} more" if len(names) > 6 else "")
    return f" of {shown}"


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


def order_stages(order) -> list[list[str]]:
    """A Gauss-Seidel order as stages: an instance name is a stage of its own; a list of
    names is one stage whose members step together (Jacobi) from the outputs before it,
    e.g. ``["controller", ["motor", "arm"]]``: the controller first, then the plant."""
    return [[n] if isinstance(n, str) else list(n) for n in order]


class GaussSeidelAlgorithm:
    name = "gauss-seidel"

    def __init__(self, bus: SignalBus, order=None):
        stages = order_stages(order) if order else [[n] for n in bus.ports]
        names = [n for stage in stages for n in stage]
        unknown = [n for n in names if n not in bus.ports]
        if unknown or sorted(names) != sorted(bus.ports):
            raise ScenarioError(f"Gauss-Seidel order {order or names} must list each instance "
                                f"once: {', '.join(bus.ports)}")
        self.sequence = [(bus.ports[n], bus.transfers[n]) for n in names]
        self.stages = [[(bus.ports[n], bus.transfers[n]) for n in stage] for stage in stages]
        if any(len(stage) > 1 for stage in stages):
            self.step = self._step_stages

    def _step_stages(self, t: float, h: float) -> None:
        t_next = t + h
        for stage in self.stages:  # members: inputs from the outputs before the stage
            for _, transfers in stage:
                for dst, di, src, si, f, o in transfers:
                    dst[di] = src[si] * f + o
            for p, _ in stage:
                if p.n_in:
                    status = p.set(p.component, p.in_vrs, p.n_in, p.in_buf)
                    if status > 1:
                        _fail(p, "fmi2SetReal", status, t)
                status = p.do_step(p.component, t, h, 1)
                if status > 1:
                    _fail(p, "fmi2DoStep", status, t)
            for p, _ in stage:
                read_outputs(p, t_next)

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




class RefinedJacobiAlgorithm:
    """Jacobi with better coupling, for the communication-step study.

    ``coupling``:
    - ``"zoh"``: the value at t_k held over the step (as :class:`JacobiAlgorithm`);
    - ``"extrapolate"``: the linear extrapolation of the last two exchanges to the
      middle of the step, y_k + (y_k - y_{k-1}) / 2, held over the step;
    - ``"input-derivatives"``: y_k with its slope (y_k - y_{k-1}) / h given through
      ``fmi2SetRealInputDerivatives`` to FMUs that declare ``canInterpolateInputs``
      (the others get the value held).
    ``step_rejection``: each step starts from saved FMU states; a step on which an
    FMU returns discard or error, an output turns non-finite, or a coupled output
    changes by more than ``max_change`` x (1 + |value|), is undone and done again
    as two half steps (to ``max_depth`` halvings). ``rejected`` counts them.
    """

    name = "refined-jacobi"

    def __init__(self, bus: SignalBus, coupling: str = "zoh", step_rejection: bool = False,
                 max_change: float = float("inf"), max_depth: int = 4):
        import ctypes

        self.ports = list(bus.ports.values())
        self.transfers = [tr for p in self.ports for tr in bus.transfers[p.name]]
        self.coupling, self.step_rejection = coupling, step_rejection
        self.max_change, self.max_depth = max_change, max_depth
        self.rejected = 0
        self.previous = None  # source values of the last exchange
        self.derivative_ports = []
        if coupling == "input-derivatives":
            for p in self.ports:
                if not p.slave.capabilities.canInterpolateInputs:
                    continue
                slots = [(j, di) for j, (dst, di, *_rest) in enumerate(self.transfers)
                         if dst is p.in_buf and p.in_kinds[di] == "Real"]  # no Integer
                if not slots:
                    continue
                n = len(slots)
                vrs = (ctypes.c_uint * n)(*[p.in_vrs[di] for _, di in slots])
                order = (ctypes.c_int * n)(*([1] * n))
                values = (ctypes.c_double * n)()
                fn = p.slave._fmu._functions["fmi2SetRealInputDerivatives"]
                self.derivative_ports.append((p, [j for j, _ in slots], vrs, order, values, fn))

    def _exchange(self, h):
        sources = [src[si] for _, _, src, si, _, _ in self.transfers]
        prev = self.previous if self.previous is not None else sources
        for (dst, di, _src, _si, f, o), y, y0 in zip(self.transfers, sources, prev):
            if self.coupling == "extrapolate":
                y = y + 0.5 * (y - y0)
            dst[di] = y * f + o
        for _p, idx, _vrs, _order, values, _fn in self.derivative_ports:
            for m, j in enumerate(idx):
                f = self.transfers[j][4]
                values[m] = f * (sources[j] - prev[j]) / h
        self.previous = sources

    def _attempt(self, t, h) -> str | None:
        """One plain Jacobi step from the current bus; the reason it must be undone, or None."""
        self._exchange(h)
        for p in self.ports:
            if p.n_in:
                status = p.set(p.component, p.in_vrs, p.n_in, p.in_buf)
                if status > 1:
                    _fail(p, "fmi2SetReal", status, t)
        for p, _idx, vrs, order, values, fn in self.derivative_ports:
            status = fn(p.component, vrs, len(values), order, values)
            if status > 1:
                _fail(p, "fmi2SetRealInputDerivatives", status, t)
        before = ([list(p.out_buf) for p in self.ports]
                  if self.step_rejection and self.max_change < float("inf") else None)
        for p in self.ports:
            status = p.do_step(p.component, t, h, 1)
            if status in (2, 3) and self.step_rejection:  # discard, error: try smaller
                return f"{p.name}: fmi2DoStep returned status {status}"
            if status > 1:
                _fail(p, "fmi2DoStep", status, t)
        for p in self.ports:
            try:
                read_outputs(p, t + h)
            except StepFailure:
                if not self.step_rejection:
                    raise
                return f"{p.name}: non-finite output"
        if before is not None:
            for p, old in zip(self.ports, before):
                for y0, y1 in zip(old, p.out_buf):
                    if abs(y1 - y0) > self.max_change * (1.0 + abs(y0)):
                        return f"{p.name}: output jumped from {y0:.4g} to {y1:.4g}"
        return None

    def step(self, t: float, h: float, depth: int = 0) -> None:
        if not self.step_rejection:
            self._attempt(t, h)
            return
        states = [p.slave.get_state() for p in self.ports]
        saved_outputs = [list(p.out_buf) for p in self.ports]
        saved_previous = self.previous
        try:
            reason = self._attempt(t, h)
            if reason is None:
                return
            if depth >= self.max_depth:
                raise StepFailure(f"step rejected {depth} times down to h = {h:.3g} s: {reason} "
                                  f"at t = {t:.10g} s", reason.split(":")[0])
            self.rejected += 1
            for p, s, out in zip(self.ports, states, saved_outputs):
                p.slave.set_state(s)
                p.out_buf[:] = out
            self.previous = saved_previous
            self.step(t, h / 2, depth + 1)
            self.step(t + h / 2, h / 2, depth + 1)
        finally:
            for p, s in zip(self.ports, states):
                p.slave.free_state(s)
