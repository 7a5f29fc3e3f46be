"""Where a supervised run is: memory the child writes and the supervisor reads.

A crashed or hung child cannot say what it was doing, so it writes it down
beforehand, into an anonymous shared mapping made by the supervisor before the
fork (:mod:`.supervisor`): the phase of the run (loading, initialising, stepping,
"motor: fmi2Terminate", ...), the names of the native stepper's ports, and the
native stepper's failure record, which its C code fills before every FMU call
(``stepper.c``: port, call, status -1 = begun, time; the Python stepper's calls through
:func:`mark_calls`). Outside a supervised run
:data:`SHARED` is None and every function here does nothing.

Layout (bytes): 0-23 the stepper's ``rc_failure`` (long port, int call, int status,
double t); 32-47 the heartbeat's last point (long k, double t); 64-447 the phase, UTF-8,
NUL-ended; 448-511 the recorder's ``Recorder`` (its row count: the rows in
:data:`BLOCK` not yet sent); 512-4095 the port names, "\\n"-joined.
"""

from __future__ import annotations

import mmap
import struct

SIZE = 4096
_PHASE, _RECORDER, _PORTS = slice(64, 448), 448, slice(512, SIZE)
SHARED: mmap.mmap | None = None
#: the time-series recorder's block when supervised (its rows, before they are sent)
BLOCK: mmap.mmap | None = None
BLOCK_SIZE = 1 << 20  # observers.TimeSeriesRecorder.BLOCK_BYTES
_block_address = None  # the block's address once handed out
BEAT = struct.Struct("<qd")

#: the calls of stepper.c's enum, by number
CALLS = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "non-finite output")


def create() -> tuple[mmap.mmap, mmap.mmap]:
    """The shared mappings, record and block (before the fork; the child inherits them)."""
    return (mmap.mmap(-1, SIZE, flags=mmap.MAP_SHARED),
            mmap.mmap(-1, BLOCK_SIZE, flags=mmap.MAP_SHARED))


def block_array(shape):
    """The recorder's block (NaN-filled) in :data:`BLOCK`, once a process; None when not
    supervised, taken, or too small."""
    global _block_address
    import numpy as np

    rows, width = shape
    if BLOCK is None or _block_address is not None or rows * width * 8 > len(BLOCK):
        return None
    block = np.frombuffer(BLOCK, dtype=np.float64, count=rows * width).reshape(rows, width)
    block[:] = np.nan
    _block_address = block.ctypes.data
    return block


def recorder_struct(cls, data, **fields):
    """The recorder's layout struct; in the shared record when its block is :data:`BLOCK`."""
    if _block_address is None or data != _block_address:
        return cls(data=data, **fields)
    spec = cls.from_buffer(SHARED, _RECORDER)
    spec.data = data
    for name, value in fields.items():
        setattr(spec, name, value)
    return spec


def unsent_rows(shared: mmap.mmap, block: mmap.mmap):
    """The rows in the block the child had not sent yet (a copy), or None."""
    import numpy as np

    width, _, row = struct.unpack_from("<qqq", shared, _RECORDER + 8)
    if width <= 0 or row <= 0 or row * width * 8 > len(block):
        return None
    return np.frombuffer(block, dtype=np.float64, count=row * width).reshape(row, width).copy()


def _put(where: slice, text: str) -> None:
    data = text.encode("utf-8", "backslashreplace")[:where.stop - where.start - 1] + b"\0"
    SHARED[where.start:where.start + len(data)] = data


def phase(text: str) -> None:
    """Note what the run does now (a phase, or one FMI call outside the stepping loop)."""
    if SHARED is not None:
        _put(_PHASE, text)
        SHARED[0:24] = bytes(24)  # no stepper call begun in this phase yet
        SHARED[8:16] = (0).to_bytes(4, "little") + (-2).to_bytes(4, "little", signed=True)


def marked_controller(step, name: str):
    """The controller's step, noting while it runs that the controller (not an FMU) is
    what the run waits on, and the sample's time: a law that hangs is then named, not the
    FMU call before it. Three stores a sample, and only in a supervised child."""
    if SHARED is None:
        return step
    shared = SHARED
    inside = f"controller '{name}': its step (Python code)".encode(
        "utf-8", "backslashreplace")[:_PHASE.stop - _PHASE.start - 1] + b"\0"
    at, end = _PHASE.start, _PHASE.start + len(inside)
    mark = struct.Struct("<id").pack_into  # status -2 (no FMU call in progress), t
    phase_then = []  # the stepping loop's phase, read at the first sample

    def control(t, y):
        if not phase_then:
            phase_then.append(shared[at:end])
        mark(shared, 12, -2, t)
        shared[at:end] = inside
        result = step(t, y)
        shared[at:end] = phase_then[0]
        return result

    return control


def native_failure(cls, port_names):
    """The native stepper's failure record: in the shared memory when supervised."""
    if SHARED is None:
        return cls()
    _put(_PORTS, "\n".join(port_names))
    return cls.from_buffer(SHARED, 0)


class Heartbeat:
    """An observer of a supervised run: k and t of each point it sees, into the shared
    record (a store, no message). Coarse (every_step False): the compiled loops keep
    their stretches, and the native stepper's own per-call record shows their progress."""

    every_step = False

    def simulation_initialized(self, execution, n_steps):
        pass

    def step_complete(self, k, t):
        BEAT.pack_into(SHARED, 32, k, t)

    def simulation_ended(self, result):
        pass


def observers() -> list:
    """What every run of a supervised child gets: its heartbeat."""
    return [Heartbeat()] if SHARED is not None else []


def mark_calls(ports) -> None:
    """The Python stepper's counterpart of stepper.c's record: each port's doStep (where
    an FMU does its work, and so crashes or hangs) wrapped to note the call it begins
    (port, call, status -3: begun, at the time of the heartbeat's point) before making
    it, and that it returned (status -2: none in progress) after: two stores a step, and
    only in a supervised child. A crash inside fmi2DoStep then names the FMU and the
    call; one elsewhere (fmi2GetReal, Python code), the phase and the last point."""
    if SHARED is None:
        return
    _put(_PORTS, "\n".join(p.name for p in ports))
    shared, done = SHARED, struct.pack("<i", -2)

    def marked(call, begun):
        def wrapper(*args):
            shared[0:16] = begun
            status = call(*args)
            shared[12:16] = done
            return status
        return wrapper

    for i, p in enumerate(ports):  # doStep only: get and set marked too cost +18 % on
        # Simulation 2's Python stepper (a Python call each), doStep alone about 5 %
        p.do_step = marked(p.do_step, struct.pack("<qii", i, 2, -3))


def read(shared: mmap.mmap) -> dict:
    """What the child wrote: {phase, call (the stepper's call begun or failed, or None),
    instance, t}."""
    def text(where):
        return shared[where].split(b"\0", 1)[0].decode("utf-8", "backslashreplace")

    port, call, status, t = struct.unpack("<qiid", shared[0:24])
    ports = text(_PORTS).split("\n")
    found = {"phase": text(_PHASE), "call": None, "instance": None, "t": None}
    if status != -2 and 0 <= call < len(CALLS) and 0 <= port < len(ports) and ports[port]:
        if status == -3:  # the Python stepper's: the time is the heartbeat's point
            t = BEAT.unpack_from(shared, 32)[1]
        found.update(call=CALLS[call], instance=ports[port], t=t)
    return found
