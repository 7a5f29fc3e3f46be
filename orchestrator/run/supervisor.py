"""A run in a child process, watched by the command's own process.

An FMU is native code of unknown quality loaded into the process that steps it:
a segfault, an ``abort()``, an ``exit(0)`` or an endless loop in ``fmi2DoStep``
takes the whole process with it. So ``robocosim run`` forks: the child runs the
command's work (master, FMUs, controller, the run's files) as before, and the
parent supervises it and owns the results:

- the recorder's blocks of rows reach the parent over a socket as they are
  recorded (:class:`PipeSink` in place of the CSV writer thread); the parent
  formats and writes ``results.csv`` (on the other core), so every block sent
  is in the file whatever happens to the child;
- the child writes down where it is (:mod:`.call_marker`: the phase, and the
  native stepper's last FMU call begun), so a crash or hang is reported by
  instance, call, time and signal;
- progress is any change of that record or any message; none for
  ``step_timeout`` seconds (while FMUs are loaded, stepped, terminated or
  freed) is a hang: the child's Python stack is dumped (faulthandler, SIGUSR1)
  and it is killed;
- Ctrl-C and SIGTERM reach the parent only (the child has a process group of its
  own); the parent passes each on once, so the child stops between steps and
  writes its files as usual; one that does not end within ``grace`` seconds is
  killed (SIGKILL), its rows kept;
- a child that ends without saying its outcome (a signal, an exit from an FMU,
  a hang) gets ``metrics.json`` and ``run.json`` written by the parent from the
  rows kept, ``completed: false``, and the command exits 1.

The cut is the whole stepping in one child, not one process per FMU (libcosim's
proxyfmu): a proxy costs a round trip per FMI call (four calls an FMU a step);
this costs one socket write per block of rows, and the FMUs still call each
other's buffers directly. Standard output, standard error and log records of the
child are forwarded to the parent's, so the command reads as before.
"""

from __future__ import annotations

import io
import logging
import os
import pickle
import select
import signal
import socket
import struct
import sys
import tempfile
import time
from pathlib import Path

from ..common import call_marker

log = logging.getLogger("robocosim")

#: default of ``--step-timeout`` [s]: generous (a step of a slow FMU, a pythonfmu FMU
#: importing its packages at load); 0 disables
STEP_TIMEOUT = 120.0
#: seconds a child has to stop after Ctrl-C or SIGTERM is passed on, before SIGKILL
GRACE = 10.0

_FRAME = struct.Struct("<cQ")  # kind, payload length
_WIDTH = struct.Struct("<q")
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Channel:
    """Frames (kind, payload) over the child's end of the socket."""

    def __init__(self, sock: socket.socket):
        import threading

        self.sock = sock
        self.lock = threading.Lock()

    def send(self, kind: bytes, *parts) -> None:
        """One frame of the parts' bytes (bytes or memoryviews of bytes, not copied)."""
        with self.lock:
            self.sock.sendall(_FRAME.pack(kind, sum(len(p) for p in parts)))
            for p in parts:
                if len(p):
                    self.sock.sendall(p)

    def receive(self) -> tuple[bytes, bytes]:
        head = self._exactly(_FRAME.size)
        kind, n = _FRAME.unpack(head)
        return kind, self._exactly(n)

    def _exactly(self, n: int) -> bytes:
        parts, left = [], n
        while left:
            data = self.sock.recv(min(left, 1 << 20))
            if not data:
                raise EOFError("the supervisor closed the channel")
            parts.append(data)
            left -= len(data)
        return b"".join(parts)


# -- the child's side ---------------------------------------------------------------------
class PipeSink:
    """The recorder's stream writer in a supervised child: blocks go to the parent."""

    def __init__(self, channel: Channel, path, header: str, names, columns, booleans=()):
        self.channel, self.path, self._failure = channel, Path(path), None
        channel.send(b"H", pickle.dumps((str(self.path), header, list(booleans),
                                         list(names), list(columns))))

    def put(self, table) -> None:
        import numpy as np

        data = np.ascontiguousarray(table, dtype=np.float64)
        self.channel.send(b"B", _WIDTH.pack(data.shape[1]), memoryview(data).cast("B"))

    @property
    def failure(self) -> str | None:
        """The parent's write failure (a full disk), as soon as it said so (a frame F);
        the recorder then stops the run, as with its own CSV writer."""
        if self._failure is None and select.select([self.channel.sock], [], [], 0)[0]:
            kind, payload = self.channel.receive()
            self._failure = payload.decode() or None
        return self._failure

    def close(self) -> None:
        """The last block is in the file once this returns (the parent answers A)."""
        self.channel.send(b"E")
        kind = None
        while kind != b"A":
            kind, payload = self.channel.receive()
            if payload and self._failure is None:
                self._failure = payload.decode()


class _Forward(io.TextIOBase):
    """sys.stdout / sys.stderr of the child: written by the parent to its own."""

    def __init__(self, channel: Channel, kind: bytes, original):
        self.channel, self.kind = channel, kind
        self._tty = bool(getattr(original, "isatty", lambda: False)())
        self._encoding = getattr(original, "encoding", None) or "utf-8"

    @property
    def encoding(self):
        return self._encoding

    def isatty(self):
        return self._tty

    def writable(self):
        return True

    def write(self, text):
        self.channel.send(self.kind, text.encode("utf-8", "surrogateescape"))
        return len(text)


class _LogForward(logging.Handler):
    """The child's log records, handled by the parent's loggers."""

    def __init__(self, channel: Channel):
        super().__init__()
        self.channel = channel

    def emit(self, record):
        try:
            record.msg, record.args = record.getMessage(), None
            if record.exc_info:
                record.exc_text = logging.Formatter().formatException(record.exc_info)
                record.exc_info = None
            self.channel.send(b"L", pickle.dumps(record))
        except Exception:
            self.handleError(record)


def _die_with_parent() -> None:
    """Linux: the child gets SIGKILL if the supervisor dies (prctl PR_SET_PDEATHSIG)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _picklable(err: BaseException) -> BaseException:
    try:
        pickle.loads(pickle.dumps(err))
        return err
    except Exception:
        from ..common.errors import RobocosimError

        return RobocosimError(str(err))


def _child(work, sock: socket.socket, shared, block, traceback_file) -> None:
    code = 70  # EX_SOFTWARE: the child could not even say its outcome
    try:
        os.setpgid(0, 0)  # Ctrl-C from the terminal reaches the supervisor only
        _die_with_parent()
        signal.signal(signal.SIGINT, signal.default_int_handler)  # the run's StopRequests
        import faulthandler

        faulthandler.enable(file=traceback_file, all_threads=True)
        faulthandler.register(signal.SIGUSR1, file=traceback_file, all_threads=True)
        channel = Channel(sock)
        call_marker.SHARED, call_marker.BLOCK = shared, block
        from ..core import observers

        observers.stream_writer = lambda *layout: PipeSink(channel, *layout)
        sys.stdout = _Forward(channel, b"O", sys.stdout)
        sys.stderr = _Forward(channel, b"e", sys.stderr)
        root = logging.getLogger()
        root.handlers = [_LogForward(channel)]
        try:
            outcome = ("return", work())
        except BaseException as err:
            outcome = ("raise", _picklable(err))
        channel.send(b"D", pickle.dumps(outcome))
        code = 0
    finally:
        os._exit(code)  # no atexit hooks, no finalisers of the parent's objects


# -- the parent's side --------------------------------------------------------------------
class Outcome:
    """How the child ended: ``said`` (its own outcome: ("return", code) or ("raise", err))
    or, when it could not say it, ``reason`` (what killed it, where) and ``signum`` (a stop
    request of the user that needed SIGKILL)."""

    def __init__(self):
        self.said = None
        self.reason = None
        self.signum = None
        self.traceback = ""
        self.csv: Path | None = None
        self.wall = 0.0


class _Watch:
    def __init__(self, pid, sock, shared, block, step_timeout, grace):
        self.pid, self.sock, self.shared, self.block = pid, sock, shared, block
        self.layout = None  # the recorder's (names, columns)
        self.last_t = float("-inf")  # the time of the last row in results.csv
        self.step_timeout, self.grace = step_timeout, grace
        self.buffer = bytearray()
        self.file = None  # the CsvStreamWriter of results.csv (its own thread)
        self.told_failure = False
        self.out = Outcome()
        self.rows_closed = False
        self.requests = []  # stop signals received, not yet passed on
        self.kill_at = None
        self.hung = None

    def _note(self, signum, frame):
        self.requests.append(signum)

    def run(self) -> Outcome:
        wall0 = time.monotonic()
        previous = {}
        import threading

        if threading.current_thread() is threading.main_thread():
            for s in _SIGNALS:
                previous[s] = signal.signal(s, self._note)
        try:
            self._loop()
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
            if self.file is not None:
                self._close_file()
        self.out.wall = time.monotonic() - wall0
        return self.out

    def _loop(self):
        last_mark, last_progress = bytes(self.shared[0:48]), time.monotonic()
        status = None
        while status is None:
            try:
                ready, _, _ = select.select([self.sock], [], [], 0.2)
            except InterruptedError:
                ready = []
            data = b""
            if ready:
                try:
                    data = self.sock.recv(1 << 20)
                except OSError:
                    data = b""
                if data:
                    self.buffer += data
                    self._frames()
            now = time.monotonic()
            mark = bytes(self.shared[0:48])
            if data or mark != last_mark:
                last_mark, last_progress = mark, now
            self._said_failure()
            for signum in self.requests:  # passed on once each; then a grace time
                self._signal(signum)
                if self.out.signum is None:
                    self.out.signum = signum
                self.kill_at = self.kill_at or now + self.grace
            self.requests.clear()
            if self.kill_at is not None and now > self.kill_at and self.out.said is None:
                self._signal(signal.SIGKILL)
                self.kill_at = float("inf")
            if (self.step_timeout and not self.rows_closed and self.hung is None
                    and now - last_progress > self.step_timeout):
                self.hung = call_marker.read(self.shared)
                self._signal(signal.SIGUSR1)  # faulthandler: where its Python stack is
                time.sleep(0.5)
                self._signal(signal.SIGKILL)
            if ready and not data or not ready:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
                if pid == 0:
                    status = None
        while True:  # what the child sent before it ended
            try:
                data = self.sock.recv(1 << 20)
            except OSError:
                break
            if not data:
                break
            self.buffer += data
            self._frames()
        self._ended(status)

    def _signal(self, signum):
        try:
            os.kill(self.pid, signum)
        except ProcessLookupError:
            pass

    def _frames(self):
        buf = self.buffer
        while len(buf) >= _FRAME.size:
            kind, n = _FRAME.unpack_from(buf)
            if len(buf) < _FRAME.size + n:
                break
            payload = bytes(buf[_FRAME.size:_FRAME.size + n])
            del buf[:_FRAME.size + n]
            self._handle(kind, payload)

    def _handle(self, kind, payload):
        if kind == b"B":
            self._write_block(payload)
        elif kind == b"O":
            _write_text(sys.stdout, payload)
        elif kind == b"e":
            _write_text(sys.stderr, payload)
        elif kind == b"L":
            record = pickle.loads(payload)
            logging.getLogger(record.name).handle(record)
        elif kind == b"H":
            path, header, booleans, *self.layout = pickle.loads(payload)
            self.out.csv = Path(path)
            from ..core.observers import CsvStreamWriter

            # formatted and written on a thread of its own: the socket is read on at once
            self.file = CsvStreamWriter(Path(path), header, booleans)
        elif kind == b"E":
            failure = self._close_file() if self.file is not None else None
            self.rows_closed = True  # the FMUs are freed: the timeout is over
            self._tell(b"A", failure or "")
        elif kind == b"D":
            self.out.said = pickle.loads(payload)

    def _write_block(self, payload):
        import numpy as np

        if self.file is None:
            return
        width = _WIDTH.unpack_from(payload)[0]
        table = np.frombuffer(payload, dtype=np.float64, offset=_WIDTH.size).reshape(-1, width)
        self._write_table(table)

    def _write_table(self, table):
        if not len(table) or self.file is None:
            return
        self.file.put(table)
        self.last_t = table[-1, 0]
        self._said_failure()

    def _said_failure(self):
        """A write failure of results.csv (a full disk), told to the child at once (F): its
        recorder stops the run as with its own writer."""
        failure = self.file.failure if self.file is not None else None
        if failure and not self.told_failure:
            self.told_failure = True
            self._tell(b"F", failure)

    def _close_file(self) -> str | None:
        writer, self.file = self.file, None
        writer.close()  # waits for the rows queued
        return writer.failure

    def _tell(self, kind: bytes, text: str) -> None:
        data = text.encode()
        try:
            self.sock.sendall(_FRAME.pack(kind, len(data)) + data)
        except OSError:
            pass

    def _keep_unsent_rows(self):
        """The rows the dead child recorded but had not sent: from the shared block."""
        import numpy as np

        from ..core.observers import convert_rows

        raw = call_marker.unsent_rows(self.shared, self.block)
        if raw is None or self.layout is None or self.file is None:
            return
        names, columns = self.layout
        rows = np.empty(len(raw), dtype=[(n, np.float64) for n in names])
        convert_rows(names, columns, raw, rows)
        table = rows.view(np.float64).reshape(len(raw), len(names))
        self._write_table(table[table[:, 0] > self.last_t])  # a block sent as it died

    def _ended(self, status):
        out = self.out
        if out.said is not None:
            return
        if not self.rows_closed:
            self._keep_unsent_rows()
        where = self.hung or call_marker.read(self.shared)
        if self.hung is not None:
            how = (f"made no progress for {self.step_timeout:g} s (--step-timeout) and was "
                   "stopped")
        elif os.WIFSIGNALED(status):
            sig = os.WTERMSIG(status)
            how = f"crashed ({signal.Signals(sig).name})" if sig != signal.SIGKILL else \
                "was killed (SIGKILL)"
            if sig == signal.SIGKILL and out.signum is not None:
                how = (f"did not stop within {self.grace:g} s of "
                       f"{'Ctrl-C' if out.signum == signal.SIGINT else 'SIGTERM'} and was "
                       "killed (SIGKILL)")
        else:
            how = (f"exited (status {os.WEXITSTATUS(status)}) in the middle of the run, "
                   "without finishing it")
        out.reason = f"{_where(where, self.shared)} {how}"


def _where(found: dict, shared) -> str:
    """'motor: fmi2DoStep at t = 0.5 s', or the phase, with the time of the last point."""
    k, t = call_marker.BEAT.unpack_from(shared, 32)
    phase = found["phase"] or "starting the run"
    if phase.startswith("stepping") and found["call"]:
        return f"{found['instance']}: {found['call']} at t = {found['t']:.10g} s"
    if phase.startswith("stepping"):
        return f"the {phase} after t = {t:.10g} s"
    if phase.startswith("controller "):  # call_marker.marked_controller: a law's sample
        sample = struct.unpack_from("<d", shared, 16)[0]  # its time, noted with the phase
        return f"{phase} at t = {sample:.10g} s"
    return phase


def _write_text(stream, payload: bytes) -> None:
    text = payload.decode("utf-8", "surrogateescape")
    try:
        stream.write(text)
    except UnicodeEncodeError:  # a terminal that cannot show it: shown escaped
        enc = getattr(stream, "encoding", None) or "ascii"
        stream.write(text.encode(enc, "backslashreplace").decode(enc))
    stream.flush()


def available() -> bool:
    """Supervision needs fork (POSIX); ROBOCOSIM_IN_PROCESS=1 turns it off (benchmarks)."""
    return hasattr(os, "fork") and os.environ.get("ROBOCOSIM_IN_PROCESS", "") != "1"


def supervise(work, step_timeout: float = STEP_TIMEOUT, grace: float | None = None) -> Outcome:
    """Run ``work()`` in a supervised child; its outcome (see :class:`Outcome`). `grace`:
    default GRACE, or $ROBOCOSIM_SUPERVISOR_GRACE seconds."""
    if grace is None:
        grace = float(os.environ.get("ROBOCOSIM_SUPERVISOR_GRACE", GRACE))
    shared, block = call_marker.create()
    traceback_file = tempfile.TemporaryFile()
    parent_end, child_end = socket.socketpair()
    sys.stdout.flush()
    sys.stderr.flush()
    import gc

    # the objects made so far out of the collector's reach in the child: its collections
    # would write to every one of them and so copy every page they are on (copy-on-write)
    gc.freeze()
    pid = os.fork()
    if pid:
        gc.unfreeze()
    if pid == 0:
        parent_end.close()
        _child(work, child_end, shared, block, traceback_file)
    child_end.close()
    try:
        out = _Watch(pid, parent_end, shared, block, step_timeout, grace).run()
        traceback_file.seek(0)
        out.traceback = traceback_file.read().decode("utf-8", "backslashreplace")
        return out
    finally:
        parent_end.close()
        traceback_file.close()
        shared.close()
        block.close()


# -- what the parent does with an outcome the child could not say -------------------------
def _last_time(csv: Path | None) -> float | None:
    """The time of results.csv's last whole row (None: no row)."""
    if csv is None or not csv.is_file():
        return None
    with open(csv, "rb") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - (1 << 16)))
        lines = f.read().split(b"\n")
    for line in reversed(lines[1:] if size > (1 << 16) else lines[1:] or lines):
        field = line.split(b",", 1)[0]
        try:
            return float(field)
        except ValueError:
            continue
    return None


def keep_failed_run(scenario, out_dir: Path, outcome: Outcome) -> tuple[list, float | None]:
    """metrics.json and run.json from the rows the parent kept, ``completed: false`` with
    the outcome's reason; crash_traceback.txt with the child's last Python stack. Returns
    (files written, the time of the last row kept)."""
    import json

    from ..outputs.run_files import NPZ_ROWS, read_rows_csv, write_run_files
    from .execution import RunResult

    out_dir = Path(out_dir)
    try:
        metadata = json.loads((out_dir / "run.json").read_text())
    except (OSError, ValueError):
        metadata = None
    t_last = _last_time(outcome.csv)
    h, t0 = scenario.step_size, scenario.start_time
    kept = t_last is not None
    npz = outcome.csv is not None and outcome.csv.name == NPZ_ROWS  # --format npz
    rows = read_rows_csv(outcome.csv) if npz and kept else None
    result = RunResult(
        scenario=scenario, results=rows if rows is not None else None if kept else _no_rows(),
        completed=False, stop_reason=outcome.reason, stop_time_reached=t_last if kept else t0,
        steps=int(round((t_last - t0) / h)) if kept and h else 0, wall_time=outcome.wall,
        results_file=outcome.csv if kept and not npz else None)
    files, _ = write_run_files(result, out_dir, plots=False, metadata=metadata,
                               result_format="npz" if npz else "csv")
    if npz and outcome.csv.is_file() and (out_dir / "results.npz").is_file():
        outcome.csv.unlink()  # its rows are in results.npz
    if outcome.traceback.strip():
        trace = out_dir / "crash_traceback.txt"
        trace.write_text(outcome.traceback)
        files.append(trace)
    return files, t_last


def _no_rows():
    import numpy as np

    return np.zeros(0, dtype=[("time", np.float64)])


def finish(outcome: Outcome, scenario, out_dir: Path) -> int:
    """The command's exit code: the child's own (its exception raised again), or, for a
    child that could not say it, 1 (128 + the signal for a stop request that needed
    SIGKILL) after its run's files are written from the rows kept."""
    if outcome.said is not None:
        how, value = outcome.said
        if how == "raise":
            raise value
        return value
    files, t_last = keep_failed_run(scenario, out_dir, outcome)
    kept = (f"results up to t = {t_last:.6g} s kept in {out_dir}" if t_last is not None
            else f"no row was recorded; metrics.json and run.json in {out_dir} say why")
    print(f"robocosim: run stopped: {outcome.reason}; {kept}", file=sys.stderr)
    if outcome.signum is not None:
        return 128 + int(outcome.signum)
    return 1
