"""Ctrl-C and SIGTERM during a run: a request to stop between two steps.

The FMUs made with pythonfmu run their Python code in this interpreter, so a
KeyboardInterrupt raised by Python's default handler would land inside an
FMU call and be reported by the FMU as a fatal error. While a run is in the
main thread, :class:`StopRequests` replaces the SIGINT and SIGTERM handlers
by one that only notes the signal; the stepping loop looks at the note
between steps and ends the run as usual (terminate, free, temporary folders
removed, results kept). A second Ctrl-C raises KeyboardInterrupt at once, for
an FMU that never returns. The previous handlers are restored afterwards.
"""

from __future__ import annotations

import signal
import threading

NAMES = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}


class StopRequests:
    """Context manager; ``signum`` is the first stop signal received, or None."""

    def __init__(self):
        self.signum = None
        self._previous = {}

    def _note(self, signum, frame):
        if self.signum == signal.SIGINT and signum == signal.SIGINT:
            raise KeyboardInterrupt  # the second Ctrl-C: the user insists
        if self.signum is None:
            self.signum = signum

    def describe(self) -> str:
        return NAMES.get(self.signum, f"signal {self.signum}")

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in NAMES:
                if signal.getsignal(s) is signal.SIG_IGN:  # nohup, a background job: ignored
                    continue
                try:
                    self._previous[s] = signal.signal(s, self._note)
                except (ValueError, OSError):  # not settable here (embedded interpreter)
                    pass
        return self

    def __exit__(self, *exc):
        for s, handler in self._previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        self._previous.clear()
        return False
