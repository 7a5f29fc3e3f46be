"""One FMU instance, as the master sees it.

:class:`Fmi2Slave` wraps fmpy's ``FMU2Slave``: fmpy loads the library and
binds the FMI functions; this class resolves value references once and
hands the stepping loop fmpy's raw ctypes functions with preallocated
arrays, so a step makes no Python lists and no dict look-ups.
FMU log messages go to Python logging, under ``robocosim.fmu.<instance>``.
"""

from __future__ import annotations

import ctypes
import difflib
import logging
import shutil
import weakref
from collections import defaultdict, deque
from pathlib import Path

from ..common.errors import FmuError, ScenarioError
from .declared_starts import check_parameter_starts
from .fmu_check import check_fmu
from .pythonfmu_finaliser import Finaliser

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVELS = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
           logging.INFO)

#: the last messages each instance logged, to explain a failing call
recent_messages: dict[str, deque] = defaultdict(lambda: deque(maxlen=5))
#: how many messages of status error or fatal each instance logged: a discarded step with
#: fmi2Terminated after one is a failure, not the FMU's end (pythonfmu reports every
#: refused step so)
errors_logged: dict[str, int] = defaultdict(int)


#: what pythonfmu logs after the exception's own message (nothing a user needs)
_PYTHONFMU_TRAILER = "Fatal py exception encountered"


def _log_message(env, instance_name, status, category, message):
    name = instance_name.decode("utf-8", "replace") if instance_name else "?"
    text = message.decode("utf-8", "replace") if message else ""
    level = _LEVELS[status] if 0 <= status < len(_LEVELS) else logging.ERROR
    if status >= ERROR:  # the failing call's one-line error quotes it (describe_failure)
        level = logging.DEBUG
        errors_logged[name] += 1
    logging.getLogger(f"robocosim.fmu.{name}").log(level, "%s", text)
    if status >= WARNING and not (text.startswith(_PYTHONFMU_TRAILER) and recent_messages[name]):
        recent_messages[name].append(text)


def _make_callbacks():
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(_log_message)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(cb))  # formats the printf-style varargs
    return cb


_CALLBACKS = None  # created on first use, kept alive for the process
_ONCE_PER_PROCESS: dict[str, str] = {}  # guid -> live instance, canBeInstantiatedOnlyOnce...

#: pythonfmu imports an FMU's slave module (resources/slavemodule.txt) and the packages it
#: bundles by name, once per process: a second build of the same module name in the same
#: process would run the first build's code. module or package -> (digest, FMU file)
_PYTHON_MODULES: dict[str, tuple[str, str]] = {}


def _check_python_modules(fmu_path: Path, unzip_dir: Path) -> None:
    """Refuse a pythonfmu FMU whose slave module or bundled packages this process already
    imported from other code (a rebuilt FMU in a long-lived process, a Dask worker behind
    --scheduler): pythonfmu cannot reload them, the run would be the old build's."""
    import hashlib

    resources = unzip_dir / "resources"
    marker = resources / "slavemodule.txt"
    if not marker.is_file():
        return
    names = {marker.read_text().strip()} | {
        p.name for p in resources.iterdir() if p.is_dir() and (p / "__init__.py").is_file()
        and p.name != "pythonfmu"}  # pythonfmu's own runtime: the same for every build
    for name in sorted(names):
        files = ([resources / f"{name}.py"] if (resources / f"{name}.py").is_file()
                 else sorted((resources / name).rglob("*.py")))
        h = hashlib.sha256()
        for f in files:
            h.update(str(f.relative_to(resources)).encode() + b"\0" + f.read_bytes())
        digest = h.hexdigest()
        seen = _PYTHON_MODULES.setdefault(name, (digest, str(fmu_path)))
        if seen[0] != digest:
            raise FmuError(
                f"{fmu_path}: its Python module '{name}' differs from the one this process "
                f"already imported (from {seen[1]}); pythonfmu cannot import it again, so the "
                "run would use the old code: run it in a new process (restart Dask workers "
                "after rebuilding an FMU)")



def _extract(path: Path) -> str:
    """The FMU unpacked into a folder of its own, named so that a user sees whose it is."""
    import tempfile

    from .fmu_cache import unpack

    folder = tempfile.mkdtemp(prefix=f"robocosim_{path.stem}_")
    try:
        return unpack(path, folder)  # hard links into a copy unpacked once, by content
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise


#: ELF e_machine -> the architecture's name (the System V ABI's table, the common ones)
_ELF_MACHINES = {3: "x86 (32-bit)", 62: "x86-64", 40: "ARM (32-bit)", 183: "AArch64",
                 243: "RISC-V", 8: "MIPS", 21: "PowerPC 64"}
_HOST_MACHINES = {"x86_64": 62, "amd64": 62, "i386": 3, "i686": 3, "aarch64": 183,
                  "arm64": 183, "armv7l": 40, "riscv64": 243, "ppc64le": 21}


def _binary_mismatch(unzip_dir, identifier: str) -> str:
    """Why the FMU's library cannot load when it is built for another architecture (the
    loader says only "cannot open shared object file" or "wrong ELF class"); "" if not."""
    import platform as host

    from fmpy import platform, sharedLibraryExtension

    lib = Path(unzip_dir) / "binaries" / platform / f"{identifier}{sharedLibraryExtension}"
    try:
        head = lib.read_bytes()[:20]
    except OSError:
        return ""
    if len(head) < 20 or head[:4] != b"\x7fELF":
        return ""
    machine = int.from_bytes(head[18:20], "little" if head[5] == 1 else "big")
    bits = {1: 32, 2: 64}.get(head[4], 0)
    here = _HOST_MACHINES.get(host.machine().lower())
    if here is None or (machine == here and bits == (64 if "64" in host.machine() else 32)):
        return ""
    return (f"binaries/{platform}/{lib.name} is built for "
            f"{_ELF_MACHINES.get(machine, f'ELF machine {machine}')} ({bits}-bit), this "
            f"machine is {host.machine()}")


def close_matches(name: str, candidates) -> str:
    near = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.5)
    return f" (close: {', '.join(near)})" if near else ""


def _unpack(slave, path: Path, guid: str) -> str:
    """The FMU unpacked for `slave` (removed with it, at exit at the latest), its Python
    modules checked against what this process already imported (_check_python_modules)."""
    unzip_dir = _extract(path)
    weakref.finalize(slave, shutil.rmtree, unzip_dir, True)
    try:
        _check_python_modules(path, Path(unzip_dir))
    except FmuError:
        shutil.rmtree(unzip_dir, ignore_errors=True)
        _ONCE_PER_PROCESS.pop(guid, None)
        raise
    return unzip_dir


class Fmi2Slave:
    """An instantiated FMI 2.0 co-simulation FMU."""

    fmi_version = "2.0"
    _STATE_CALLS = ("getFMUstate", "setFMUstate", "freeFMUstate")

    def __init__(self, path, instance_name: str, logging_on: bool = True):
        global _CALLBACKS
        from fmpy.fmi2 import FMU2Slave

        self.path = Path(path)
        self.name = instance_name
        recent_messages.pop(instance_name, None)  # messages of an earlier instance of that name
        errors_logged.pop(instance_name, None)
        self.model_description = md = check_fmu(self.path)
        self.variables = {v.name: v for v in md.modelVariables}
        self.capabilities = md.coSimulation
        if md.coSimulation.canBeInstantiatedOnlyOncePerProcess:
            if md.guid in _ONCE_PER_PROCESS:
                raise FmuError(f"{self.path}: can be instantiated only once per process, and "
                               f"instance '{_ONCE_PER_PROCESS[md.guid]}' is alive; "
                               f"'{instance_name}' cannot be made")
            _ONCE_PER_PROCESS[md.guid] = instance_name
        self._unzip_dir = _unpack(self, self.path, md.guid)
        self._finaliser = Finaliser(None)
        try:
            self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip_dir,
                                  modelIdentifier=md.coSimulation.modelIdentifier,
                                  instanceName=instance_name)
            self._finaliser = Finaliser(self._fmu.dll)
            if _CALLBACKS is None:
                _CALLBACKS = _make_callbacks()
            self._fmu.instantiate(callbacks=_CALLBACKS, loggingOn=logging_on)
        except Exception as err:
            self._finaliser.run()  # fmpy keeps the library of a failed instantiation loaded
            why = _binary_mismatch(self._unzip_dir, md.coSimulation.modelIdentifier)
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            _ONCE_PER_PROCESS.pop(md.guid, None)
            said = "; ".join(" ".join(m.split()) for m in recent_messages.get(instance_name, ()))
            raise FmuError(f"{self.path}: cannot instantiate '{instance_name}': {err}"
                           + (f" (the FMU said: {said})" if said else "")
                           + (f" ({why})" if why else "")) from None
        f = self._fmu._functions
        self.component = self._fmu.component
        # raw ctypes functions for the stepping loop: they return the status
        self.raw_get_real = f["fmi2GetReal"]
        self.raw_set_real = f["fmi2SetReal"]
        self.raw_do_step = f["fmi2DoStep"]
        self._freed = False
        self.fatal = False
        self.values_set: set[str] = set()  # names set by the master (set_value)

    # -- variables -------------------------------------------------------------
    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise ScenarioError(f"{self.name}: no variable '{name}' in {self.path.name}"
                                + close_matches(name, self.variables)) from None

    #: kind -> (getter, setter, ctypes element) of the FMI functions of a discrete signal
    _DISCRETE = {"Integer": ("fmi2GetInteger", "fmi2SetInteger", ctypes.c_int),
                 "Enumeration": ("fmi2GetInteger", "fmi2SetInteger", ctypes.c_int),
                 "Boolean": ("fmi2GetBoolean", "fmi2SetBoolean", ctypes.c_int)}
    _REAL_KINDS = ("Real", "Float64")

    def signal_kind(self, name: str) -> str:
        """'Real', or the discrete type of a variable the bus can carry; else refused."""
        v = self.variable(name)
        if v.type in self._REAL_KINDS:
            return "Real"
        if v.type in self._DISCRETE:
            return v.type
        raise ScenarioError(f"{self.name}.{name} is {v.type}: robocosim exchanges Real, "
                            f"{', '.join(k for k in self._DISCRETE if k != 'Enumeration')} "
                            "and Enumeration signals, not strings or binaries")

    def discrete_functions(self, kind: str):
        """(get, set, ctypes element) of `kind`, FMI 2.0's shapes: f(c, vrs, n, values)."""
        get, set_, ctype = self._DISCRETE[kind]
        f = self._fmu._functions
        return f[get], f[set_], ctype

    def real_port(self, names):
        """(value references, values) ctypes arrays for the Real variables `names`."""
        for n in names:
            v = self.variable(n)
            if v.type not in ("Real", "Float64"):
                raise ScenarioError(f"{self.name}.{n} is {v.type}, expected Real")
        vrs = (ctypes.c_uint * len(names))(*[self.variables[n].valueReference for n in names])
        values = (ctypes.c_double * len(names))()
        return vrs, values

    # -- FMI calls with status checks (setup, not the hot loop) ------------------
    def _check(self, what, status):
        if status > WARNING:
            self.note_status(status)
            raise FmuError(self.describe_failure(what, status))

    def note_status(self, status: int) -> None:
        """Remember a fatal status: FMI 2.0 then allows no further call, not even free."""
        if status == FATAL:
            self.fatal = True

    def describe_failure(self, what: str, status: int) -> str:
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        said = "; ".join(" ".join(m.split()) for m in recent_messages.get(self.name, ()))
        return f"{self.name}: {what} returned {label}" + (f" ({said})" if said else "")

    def _call(self, what, fname, *args):
        try:
            return self._fmu._functions[fname](self.component, *args)
        except OSError as err:  # a crash inside the FMU surfaces here on some platforms
            raise FmuError(f"{self.name}: {what} crashed: {err}") from None

    def setup(self, start_time: float, stop_time: float | None = None):
        self._check("fmi2SetupExperiment",
                    self._call("fmi2SetupExperiment", "fmi2SetupExperiment", 0, 0.0,
                               start_time, stop_time is not None, stop_time or 0.0))

    def enter_initialization_mode(self):
        """Enter initialization mode, then refuse an FMU whose parameters are not where its
        model description starts them (declared_starts.py): the first moment FMI allows
        reading them, and before the master sets any."""
        self._check("fmi2EnterInitializationMode",
                    self._call("fmi2EnterInitializationMode", "fmi2EnterInitializationMode"))
        check_parameter_starts(self)

    #: getter kind (declared_starts.GETTER) -> (FMI 2.0 function, ctypes element type)
    _GETTERS2 = {"Real": ("fmi2GetReal", ctypes.c_double),
                 "Integer": ("fmi2GetInteger", ctypes.c_int),
                 "Enumeration": ("fmi2GetInteger", ctypes.c_int),
                 "Boolean": ("fmi2GetBoolean", ctypes.c_int)}

    def read_parameters(self, kind: str, vrs: list[int]) -> list:
        """The values of the variables `vrs`, all of getter kind `kind` (one FMI call)."""
        if kind not in self._GETTERS2:  # FMI 3.0 names in an FMI 2.0 model description
            raise FmuError(f"{self.path}: FMI 2.0 has no variable type {kind}")
        fname, ctype = self._GETTERS2[kind]
        refs, values = (ctypes.c_uint * len(vrs))(*vrs), (ctype * len(vrs))()
        self._check(f"{fname} of its parameters in initialization mode",
                    self._call(fname, fname, refs, len(vrs), values))
        return list(values)

    def exit_initialization_mode(self):
        self._check("fmi2ExitInitializationMode",
                    self._call("fmi2ExitInitializationMode", "fmi2ExitInitializationMode"))

    def set_value(self, name: str, value):
        """Set one variable of any type by name (start values, parameters)."""
        v = self.variable(name)
        vr = (ctypes.c_uint * 1)(v.valueReference)
        try:
            if v.type == "Real":
                arr, fname = (ctypes.c_double * 1)(float(value)), "fmi2SetReal"
            elif v.type in ("Integer", "Enumeration"):
                if isinstance(value, float) and not value.is_integer():
                    raise ScenarioError(f"{self.name}.{name} is {v.type}, got {value!r}")
                arr, fname = (ctypes.c_int * 1)(int(value)), "fmi2SetInteger"
            elif v.type == "Boolean":
                arr, fname = (ctypes.c_int * 1)(1 if value else 0), "fmi2SetBoolean"
            elif v.type == "String" and isinstance(value, str):  # e.g. Controller.fmu's name
                arr, fname = (ctypes.c_char_p * 1)(value.encode("utf-8")), "fmi2SetString"
            else:
                raise ScenarioError(f"{self.name}.{name}: cannot set a {v.type} variable")
        except (TypeError, ValueError):
            raise ScenarioError(f"{self.name}.{name} is {v.type}, got {value!r}") from None
        self.values_set.add(name)
        self._check(f"setting {name} = {value!r}", self._call(fname, fname, vr, 1, arr))

    def get_real(self, names) -> list[float]:
        vrs, values = self.real_port(names)
        self._check("getting " + ", ".join(names),
                    self.raw_get_real(self.component, vrs, len(names), values))
        return list(values)

    def do_step(self, t: float, h: float) -> int:
        return self.raw_do_step(self.component, t, h, 1)

    def stop_status(self, t: float) -> tuple[bool, float]:
        """(terminated, last successful time) after fmi2DoStep from `t` returned fmi2Discard
        (FMI 2.0 section 4.2.3: fmi2GetBooleanStatus(fmi2Terminated) and
        fmi2GetRealStatus(fmi2LastSuccessfulTime)); a query the FMU refuses counts as not
        terminated at `t`."""
        flag, last = ctypes.c_int(0), ctypes.c_double(t)
        f = self._fmu._functions
        try:
            if f["fmi2GetBooleanStatus"](self.component, 3, ctypes.byref(flag)) > WARNING:
                flag.value = 0  # fmi2Terminated = 3 in fmi2StatusKind
            if f["fmi2GetRealStatus"](self.component, 2, ctypes.byref(last)) > WARNING:
                last.value = t  # fmi2LastSuccessfulTime = 2
        except (KeyError, OSError):
            return False, t
        return bool(flag.value), float(last.value)

    # -- state (fmpy spells it FMUstate for FMI 2.0, FMUState for 3.0) ----------------
    def get_state(self):
        if not self.capabilities.canGetAndSetFMUstate:
            raise FmuError(f"{self.name}: FMU cannot get and set its state")
        return getattr(self._fmu, self._STATE_CALLS[0])()

    def set_state(self, state):
        getattr(self._fmu, self._STATE_CALLS[1])(state)

    def free_state(self, state):
        getattr(self._fmu, self._STATE_CALLS[2])(state)

    # -- end --------------------------------------------------------------------
    def terminate(self):
        if not (self._freed or self.fatal):
            name = f"fmi{self.fmi_version[0]}Terminate"
            self._check(name, self._call(name, name))  # its status too: an error is said

    def free(self):
        """Free the instance and unload its library; after fmi2Fatal the instance is left
        alone as FMI 2.0 requires (freeing a corrupted instance can crash the process).

        fmpy's ``freeInstance`` is done in its two steps, to run a pythonfmu library's
        finaliser between them, while the library is surely loaded: see
        :mod:`.pythonfmu_finaliser` for the heap corruption at exit this prevents."""
        if self._freed:
            return
        self._freed = True
        try:
            if not self.fatal:
                getattr(self._fmu, f"fmi{self.fmi_version[0]}FreeInstance")(self.component)
                self._finaliser.run()
                self._fmu.freeLibrary()  # dlclose
        finally:
            self._finaliser.run()  # after fmi2Fatal, or a failing free: the library stays
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            if _ONCE_PER_PROCESS.get(self.model_description.guid) == self.name:
                del _ONCE_PER_PROCESS[self.model_description.guid]


class Fmi3Slave(Fmi2Slave):
    """An instantiated FMI 3.0 co-simulation FMU, with the FMI 2.0 slave's interface.

    Float64 variables play the part of Real ones. The raw functions handed to the
    stepping loop keep the FMI 2.0 shapes (get, set, doStep); the native stepper
    is not used with FMI 3.0 FMUs.
    """

    fmi_version = "3.0"
    _STATE_CALLS = ("getFMUState", "setFMUState", "freeFMUState")

    def __init__(self, path, instance_name: str, logging_on: bool = True):
        from fmpy.fmi3 import FMU3Slave

        self.path = Path(path)
        self.name = instance_name
        recent_messages.pop(instance_name, None)
        errors_logged.pop(instance_name, None)
        self.model_description = md = check_fmu(self.path)
        self.variables = {v.name: v for v in md.modelVariables}
        self.capabilities = md.coSimulation
        self._unzip_dir = _unpack(self, self.path, md.guid)
        self._finaliser = Finaliser(None)
        try:
            self._fmu = FMU3Slave(guid=md.guid, unzipDirectory=self._unzip_dir,
                                  modelIdentifier=md.coSimulation.modelIdentifier,
                                  instanceName=instance_name)
            self._finaliser = Finaliser(self._fmu.dll)
            label = instance_name.encode()  # fmpy passes no instance environment: bind the name

            def log_message(env, status, category, message):
                _log_message(env, label, status, category, message)

            self._fmu.instantiate(loggingOn=logging_on, logMessage=log_message)
        except Exception as err:
            self._finaliser.run()
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            raise FmuError(f"{self.path}: cannot instantiate '{instance_name}': {err}") from None
        f = self._fmu._functions
        self.component = self._fmu.component
        get, set_, step = f["fmi3GetFloat64"], f["fmi3SetFloat64"], f["fmi3DoStep"]
        flags = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()]
        last = ctypes.c_double()
        refs = [ctypes.byref(x) for x in (*flags, last)]
        self.raw_get_real = lambda c, vrs, n, values: get(c, vrs, n, values, n)
        self.raw_set_real = lambda c, vrs, n, values: set_(c, vrs, n, values, n)
        self._step_flags, self._last_time = flags, last

        def do_step(c, t, h, new):
            # FMI 3.0 4.2.1: terminateSimulation, or an early return before t + h, is the
            # FMU stopping: reported as FMI 2.0's discard, explained by stop_status
            status = self.last_step_status = step(c, t, h, True, *refs)
            if status <= WARNING and (flags[1].value or (flags[2].value
                                                         and last.value < t + h)):
                return DISCARD
            return status

        self.raw_do_step = do_step
        self._freed = False
        self.fatal = False
        self.values_set: set[str] = set()
        self._times = (0.0, None)

    _DISCRETE = {"Int32": ("fmi3GetInt32", "fmi3SetInt32", ctypes.c_int32),
                 "Int64": ("fmi3GetInt64", "fmi3SetInt64", ctypes.c_int64),
                 "Enumeration": ("fmi3GetInt64", "fmi3SetInt64", ctypes.c_int64),
                 "Boolean": ("fmi3GetBoolean", "fmi3SetBoolean", ctypes.c_bool)}

    def discrete_functions(self, kind: str):
        """FMI 3.0's getters and setters take the number of values too: bound here to
        FMI 2.0's shapes."""
        get, set_, ctype = self._DISCRETE[kind]
        f = self._fmu._functions
        g, s = f[get], f[set_]
        return (lambda c, vrs, n, values: g(c, vrs, n, values, n),
                lambda c, vrs, n, values: s(c, vrs, n, values, n), ctype)

    def setup(self, start_time: float, stop_time: float | None = None):
        self._times = (start_time, stop_time)

    def stop_status(self, t: float) -> tuple[bool, float]:
        """(terminateSimulation, lastSuccessfulTime) of the last fmi3DoStep."""
        return bool(self._step_flags[1].value), float(self._last_time.value)

    def enter_initialization_mode(self):
        t0, t1 = self._times
        self._check("fmi3EnterInitializationMode", self._call(
            "fmi3EnterInitializationMode", "fmi3EnterInitializationMode", False, 0.0, t0,
            t1 is not None, t1 or 0.0))
        check_parameter_starts(self)

    def read_parameters(self, kind: str, vrs: list[int]) -> list:
        if kind in ("Real", "Integer"):  # FMI 2.0 names in an FMI 3.0 model description
            raise FmuError(f"{self.path}: FMI 3.0 has no variable type {kind}")
        getter = getattr(self._fmu, "getInt64" if kind == "Enumeration" else f"get{kind}")
        try:
            return list(getter(vrs))
        except Exception as err:  # fmpy raises on a failing status
            raise FmuError(f"{self.name}: reading its parameters in initialization mode "
                           f"failed: {err}") from None

    def exit_initialization_mode(self):
        self._check("fmi3ExitInitializationMode",
                    self._call("fmi3ExitInitializationMode", "fmi3ExitInitializationMode"))

    def set_value(self, name: str, value):
        v = self.variable(name)
        self.values_set.add(name)
        try:
            if v.type in ("Float64", "Float32"):  # each by its own setter
                setter = self._fmu.setFloat64 if v.type == "Float64" else self._fmu.setFloat32
                setter([v.valueReference], [float(value)])
            elif v.type in ("Int32", "Int64", "Enumeration"):
                setter = self._fmu.setInt32 if v.type == "Int32" else self._fmu.setInt64
                setter([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self._fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                raise ScenarioError(f"{self.name}.{name}: cannot set a {v.type} variable")
        except (TypeError, ValueError):
            raise ScenarioError(f"{self.name}.{name} is {v.type}, got {value!r}") from None
        except Exception as err:  # fmpy raises on a failing status
            self.note_status(FATAL if "fatal" in str(err) else ERROR)
            raise FmuError(f"{self.name}: setting {name} = {value!r} failed: {err}") from None



def open_slave(path, instance_name: str, logging_on: bool = True):
    """The slave for the FMU at `path`: FMI 2.0 or 3.0, as its model description says."""
    from .fmu_check import _declared_version

    path = Path(path)
    if path.is_file() and _declared_version(path).startswith("3"):
        return Fmi3Slave(path, instance_name, logging_on)
    return Fmi2Slave(path, instance_name, logging_on)
