"""Where a supervised run is: memory the child writes and the supervisor reads.

A crashed or hung child cannot say what it was doing, so it writes it down
beforehand, into an anonymous shared mapping made by the supervisor before the
fork (:mod:`.supervisor`): the phase of the run (loading, initialising, stepping,
"motor: fmi2Terminate", ...), the names of the native stepper's ports, and the
native stepper's failure record, which its C code fills before every FMU call
(``stepper.c``: port, call, status -1 = begun, time). Outside a supervised run
:data:`SHARED` is None and every function here does nothing.

Layout (bytes): 0-23 the stepper's ``rc_failure`` (long port, int call, int status,
double t); 32-47 the heartbeat's last point (long k, double t); 64-511 the phase, UTF-8, NUL-ended; 512-4095 the port names, "\\n"-joined.
"""

from __future__ import annotations

import mmap
import struct

SIZE = 4096
_PHASE, _PORTS = slice(64, 512), slice(512, SIZE)
SHARED: mmap.mmap | None = None
BEAT = struct.Struct("<qd")

#: the calls of stepper.c's enum, by number
CALLS = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "non-finite output")


def create() -> mmap.mmap:
    """The shared mapping (before the fork; the child inherits it)."""
    return mmap.mmap(-1, SIZE, flags=mmap.MAP_SHARED)


def _put(where: slice, text: str) -> None:
    data = text.encode("utf-8", "backslashreplace")[:where.stop - where.start - 1] + b"\0"
    SHARED[where.start:where.start + len(data)] = data


def phase(text: str) -> None:
    """Note what the run does now (a phase, or one FMI call outside the stepping loop)."""
    if SHARED is not None:
        _put(_PHASE, text)
        SHARED[0:24] = bytes(24)  # no stepper call begun in this phase yet
        SHARED[8:16] = (0).to_bytes(4, "little") + (-2).to_bytes(4, "little", signed=True)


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


def read(shared: mmap.mmap) -> dict:
    """What the child wrote: {phase, call (the stepper's call begun or failed, or None),
    instance, t}."""
    def text(where):
        return shared[where].split(b"\0", 1)[0].decode("utf-8", "backslashreplace")

    port, call, status, t = struct.unpack("<qiid", shared[0:24])
    ports = text(_PORTS).split("\n")
    found = {"phase": text(_PHASE), "call": None, "instance": None, "t": None}
    if status != -2 and 0 <= call < len(CALLS) and 0 <= port < len(ports) and ports[port]:
        found.update(call=CALLS[call], instance=ports[port], t=t)
    return found
