"""The native stepper: ``stepper.c`` compiled once, driven through ctypes.

:class:`NativeStepper` runs a stretch of communication steps in C between two
controller samples; the plan (ports, transfers, recorder layout) comes from
the same :class:`~robocosim.orchestrator.core.bus.SignalBus` the Python stepper
uses, and the results are identical (a test checks it bit for bit). Built by
``robocosim build`` (or on first use) with the system's C compiler; without
one, the master uses the Python stepper.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import subprocess
from pathlib import Path

log = logging.getLogger("robocosim")
HERE = Path(__file__).resolve().parent
SOURCE = HERE / "stepper.c"
CALLS = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "non-finite output")


class _Port(ctypes.Structure):
    _fields_ = [("comp", ctypes.c_void_p), ("get", ctypes.c_void_p), ("set", ctypes.c_void_p),
                ("step", ctypes.c_void_p), ("out_vrs", ctypes.c_void_p),
                ("out", ctypes.c_void_p), ("n_out", ctypes.c_long),
                ("in_vrs", ctypes.c_void_p), ("inp", ctypes.c_void_p), ("n_in", ctypes.c_long),
                ("tr_begin", ctypes.c_long), ("tr_end", ctypes.c_long)]


class _Transfer(ctypes.Structure):
    _fields_ = [("dst", ctypes.c_void_p), ("src", ctypes.c_void_p),
                ("factor", ctypes.c_double), ("offset", ctypes.c_double)]


class Recorder(ctypes.Structure):
    _fields_ = [("data", ctypes.c_void_p), ("width", ctypes.c_long), ("every", ctypes.c_long),
                ("row", ctypes.c_long), ("capacity", ctypes.c_long),
                ("n_groups", ctypes.c_long), ("groups", ctypes.c_void_p),
                ("sizes", ctypes.c_void_p)]


class _Failure(ctypes.Structure):
    _fields_ = [("port", ctypes.c_long), ("call", ctypes.c_int), ("status", ctypes.c_int),
                ("t", ctypes.c_double)]


class _Call(ctypes.Structure):
    _fields_ = [("algorithm", ctypes.c_int), ("ports", ctypes.c_void_p), ("np", ctypes.c_long),
                ("tr", ctypes.c_void_p), ("nt", ctypes.c_long), ("t0", ctypes.c_double),
                ("h", ctypes.c_double), ("k0", ctypes.c_long), ("n", ctypes.c_long),
                ("rec", ctypes.c_void_p), ("fail", ctypes.c_void_p)]


def library_path() -> Path:
    digest = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:12]
    return build_dir() / f"librcstepper-{digest}.so"


def build_dir() -> Path:
    """Where the compiled libraries go: ``_build/`` here in a checkout; installed, the
    per-user cache (``<cache>/native/<python-platform>-<digest of the C sources>``), never
    the install, which may be read-only (locations.py)."""
    from ...common.locations import is_checkout, keyed_cache_dir

    if is_checkout():
        return HERE / "_build"
    return keyed_cache_dir("native", [SOURCE, LOOP_SOURCE])


def build(force: bool = False) -> Path | None:
    """Compile the stepper (if needed); None when it cannot be (then the Python stepper)."""
    return build_with_reason(force)[0]


def build_with_reason(force: bool = False) -> tuple[Path | None, str]:
    """(library, "") or (None, why it is not built: no compiler, a compile error, ...)."""
    from robocosim.fmus.cfmu import c_compiler, first_error

    target = library_path()
    if target.exists() and not force:
        return target, ""
    cc, why = c_compiler()
    if cc is None:  # with --force and no compiler, the library there is still the source's
        return (target, "") if target.exists() else (None, why)
    tmp = target.with_suffix(".part")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        done = subprocess.run([*cc, "-O2", "-shared", "-fPIC", "-std=c99", "-ffp-contract=off",
                               str(SOURCE), "-o", str(tmp), "-lm"], capture_output=True,
                              text=True)
        if done.returncode != 0:
            why = f"compiling {SOURCE.name} failed: {first_error(done.stderr)}"
            log.warning("native stepper not built, using the Python stepper: %s", why)
            return None, why
        tmp.replace(target)
    except OSError as err:  # an install folder that is not writable, a compiler that vanished
        why = f"{err.filename or target.parent}: {err.strerror or err}"
        log.warning("native stepper not built, using the Python stepper: %s", why)
        return None, why
    return target, ""


_LIB = None


def load():
    """The compiled stepper's rc_run, or None (then the Python stepper is used).

    Two handles on the one library: ``lib.rc_run_call`` releases the GIL over a stretch
    (as CDLL does), ``lib.held.rc_run_call`` keeps it (PyDLL), for systems of pythonfmu
    FMUs only, whose every call would take it straight back (see bus.keeping_gil)."""
    global _LIB
    if _LIB is None:
        path = build()
        if path is None:
            _LIB = False
        else:
            lib = ctypes.CDLL(str(path))
            lib.held = ctypes.PyDLL(str(path))
            for handle in (lib, lib.held):
                handle.rc_run_call.restype = ctypes.c_long
                handle.rc_run_call.argtypes = [ctypes.c_void_p]
            lib.rc_format_csv.restype = ctypes.c_long
            lib.rc_format_csv.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long,
                                          ctypes.c_char_p, ctypes.c_long]
            _LIB = lib
    return _LIB or None


def _addr(obj, index=0):
    return ctypes.addressof(obj) + index * ctypes.sizeof(ctypes.c_double)


class NativeStepper:
    """Runs the algorithm `name` ('jacobi' or 'gauss-seidel') over the bus in C."""

    def __init__(self, lib, bus, name: str, order=None):
        self.lib = lib
        self.algorithm = 0 if name == "jacobi" else 1
        names = list(order) if (order and self.algorithm == 1) else list(bus.ports)
        self.ports_py = [bus.ports[n] for n in names]
        transfers = []
        ports = (_Port * len(names))()
        for i, p in enumerate(self.ports_py):
            begin = len(transfers)
            for dst, di, src, si, f, o in bus.transfers[p.name]:
                transfers.append((_addr(dst, di), _addr(src, si), f, o))
            c = ports[i]
            c.comp = p.component
            c.get, c.set, c.step = (ctypes.cast(fn, ctypes.c_void_p).value
                                    for fn in (p.get, p.set, p.do_step))  # the same code
            c.out_vrs, c.out, c.n_out = ctypes.addressof(p.out_vrs), _addr(p.out_buf), p.n_out
            c.in_vrs, c.inp, c.n_in = ctypes.addressof(p.in_vrs), _addr(p.in_buf), p.n_in
            c.tr_begin, c.tr_end = begin, len(transfers)
        self.ports = ports
        self.transfers = (_Transfer * max(1, len(transfers)))(*transfers)
        self.n_transfers = len(transfers)
        from ...common.call_marker import native_failure

        # in a supervised child, in memory the supervisor reads (call_marker.py)
        self.failure = native_failure(_Failure, [p.name for p in self.ports_py])
        self.recorder = None
        self.call = _Call(algorithm=self.algorithm, ports=ctypes.addressof(ports),
                          np=len(names), tr=ctypes.addressof(self.transfers),
                          nt=len(transfers), fail=ctypes.addressof(self.failure))
        self._call_ptr = ctypes.addressof(self.call)
        # every FMU a pythonfmu one: keep the GIL over the stretch (bus.keeping_gil)
        self.holds_gil = all(getattr(p, "holds_gil", False) for p in self.ports_py)
        self._run = lib.held.rc_run_call if self.holds_gil else lib.rc_run_call

    def attach_recorder(self, spec: Recorder | None):
        """Record into `spec` (a TimeSeriesRecorder's layout) at each point before its step."""
        self.recorder = spec
        self.call.rec = ctypes.addressof(spec) if spec is not None else None

    def configure(self, t0: float, h: float):
        self.call.t0, self.call.h = t0, h

    def run(self, k0: int, n: int) -> int:
        """Steps k0 .. k0 + n - 1; returns how many completed."""
        call = self.call
        call.k0 = k0
        call.n = n
        return self._run(self._call_ptr)

    def describe_failure(self, t: float) -> tuple[str, str]:
        """(message, instance) of the failure the last run() stopped on."""
        p = self.ports_py[self.failure.port]
        call = CALLS[self.failure.call]
        if self.failure.call == 3:
            import math

            bad = [n for n, v in zip(p.out_names, p.out_buf) if not math.isfinite(v)]
            return f"{p.name}: non-finite output {', '.join(bad)} at t = {t:.10g} s", p.name
        from ..algorithm import variables_of

        p.slave.note_status(self.failure.status)
        return (f"{p.slave.describe_failure(call + variables_of(p, call), self.failure.status)}"
                f" at t = {t:.10g} s", p.name)


def format_csv(table):
    """The rows of a float64 array as results.csv lines ("%.16g", commas), formatted in C
    with the GIL released: a bytes-like view of the text (no copy), or None when the
    stepper library is not available."""
    import numpy as np

    lib = load()
    if lib is None:
        return None
    table = np.ascontiguousarray(table, dtype=np.float64)
    rows, width = table.shape
    cap = rows * width * 25 + 64  # "%.16g" is at most 23 characters, and a separator
    out = ctypes.create_string_buffer(cap)
    n = lib.rc_format_csv(table.ctypes.data, rows, width, out, cap)
    if n < 0:
        raise RuntimeError("rc_format_csv: buffer too small")  # cannot happen: cap is enough
    return memoryview(out).cast("B")[:n]


LOOP_SOURCE = HERE / "rcloop.c"
_LOOP = None


def loop_path() -> Path:
    import sysconfig

    digest = hashlib.sha256(LOOP_SOURCE.read_bytes()
                            + sysconfig.get_config_var("EXT_SUFFIX").encode()).hexdigest()[:12]
    return build_dir() / f"rcloop-{digest}.so"


def build_loop(force: bool = False) -> tuple[Path | None, str]:
    """Compile the controller loop (rcloop.c, a CPython extension); (None, why) without a
    compiler or Python's headers: then execution.py's Python loop does the same work."""
    import sysconfig

    from robocosim.fmus.cfmu import c_compiler, first_error

    target = loop_path()
    if target.exists() and not force:
        return target, ""
    include = sysconfig.get_paths().get("include")
    if not include or not (Path(include) / "Python.h").is_file():
        return None, "no Python.h (python3-dev)"
    cc, why = c_compiler()
    if cc is None:  # with --force and no compiler, the library there is still the source's
        return (target, "") if target.exists() else (None, why)
    tmp = target.with_suffix(".part")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        done = subprocess.run([*cc, "-O2", "-shared", "-fPIC", "-ffp-contract=off",
                               f"-I{include}", str(LOOP_SOURCE), "-o", str(tmp)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            return None, f"compiling {LOOP_SOURCE.name} failed: {first_error(done.stderr)}"
        tmp.replace(target)
    except OSError as err:
        return None, f"{err.filename or target.parent}: {err.strerror or err}"
    return target, ""


def load_loop():
    """The compiled controller loop module, or None (then the Python loop is used)."""
    global _LOOP
    if _LOOP is None:
        path, why = build_loop()
        _LOOP = False
        if path is not None:
            import importlib.machinery
            import importlib.util

            try:
                loader = importlib.machinery.ExtensionFileLoader("_rcloop", str(path))
                spec = importlib.util.spec_from_file_location("_rcloop", str(path),
                                                              loader=loader)
                module = importlib.util.module_from_spec(spec)
                loader.exec_module(module)
                _LOOP = module
            except ImportError as err:
                log.info("controller loop not loaded, using the Python loop: %s", err)
        else:
            log.info("controller loop not built, using the Python loop: %s", why)
    return _LOOP or None
