"""Run a pythonfmu FMU library's finaliser while the interpreter is alive.

Why (issue 9, item 11): the C++ wrapper of pythonfmu (0.6.x to 0.7.0, and pythonfmu3 0.3)
keeps a static ``std::shared_ptr<PyState> pyState`` and resets it in its exported
``finalizePythonInterpreter``, which the library also runs from an
``__attribute__((destructor))``. When such a library is still loaded at ``exit``, glibc
runs the C++ static destructors first (``__cxa_atexit`` handlers, registered when the
library was loaded, after ``_dl_fini``, so called before it): ``~shared_ptr`` frees the
PyState. ``_dl_fini`` then runs the destructor, whose ``pyState = nullptr`` reads and
decrements the freed control block, and calls through its vtable if the count happens to
read 1. Whether that aborts ("corrupted double-linked list") depends on where the freed
block went; valgrind reports the invalid read every time.

A library is still loaded at exit although fmpy dlcloses it: the first pythonfmu library
a process loads defines libstdc++'s ``<regex>`` statics as STB_GNU_UNIQUE symbols, which
makes glibc keep it (later copies bind to those symbols and unload normally, their
destructor running before their static destructors); an instance that is never freed
also keeps its library.

The remedy: call ``finalizePythonInterpreter`` after ``fmi2FreeInstance`` and before the
library is closed (:meth:`Finaliser.run`), and, for libraries whose instance was never
freed, from an :mod:`atexit` hook (Python runs it before ``exit``). The call leaves the
shared_ptr empty, so both destructors at exit find nothing to free. With Python as the
host the PyState holds nothing: its thread saw ``Py_IsInitialized()`` and returned, so
destroying it joins a finished thread, and a later instantiation makes a new one.
"""

from __future__ import annotations

import atexit
import ctypes
import logging

log = logging.getLogger(__name__)

SYMBOL = "finalizePythonInterpreter"

#: finalisers of libraries that are loaded and not yet finalised
_pending: set[Finaliser] = set()


class Finaliser:
    """The pythonfmu finaliser of one loaded FMU library; does nothing for other FMUs."""

    def __init__(self, dll: ctypes.CDLL | None):
        self.library = getattr(dll, "_name", None)
        try:
            self._function = getattr(dll, SYMBOL) if dll is not None else None
        except AttributeError:  # not a pythonfmu FMU
            self._function = None
        if self._function is not None:
            self._function.argtypes, self._function.restype = [], None
            _pending.add(self)

    @property
    def pending(self) -> bool:
        return self in _pending

    def run(self) -> None:
        """Reset the library's PyState now; call it while the library is loaded, once is
        enough (later calls do nothing)."""
        if self in _pending:
            _pending.discard(self)
            log.debug("%s: %s", self.library, SYMBOL)
            self._function()


@atexit.register
def _finalise_loaded_libraries() -> None:
    """Libraries whose instance was never freed (a run cut short, a caller that forgot)."""
    for finaliser in list(_pending):
        finaliser.run()
