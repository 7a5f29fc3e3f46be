"""Scenario files (TOML): what to run on which system.

```toml
name = "sim2_task_space"
system = "systems/motor_arm"          # .ssd, .ssp or folder, relative to this file
# outputs = ["arm.q1", "motor.*"]     # what to record (orchestrator/run/recording.py)
# strict_units = false                # true: refuse a unit on one side of a connection only

[simulation]
start_time = 0.0
stop_time = 2.0
step_size = 1e-4                      # communication step [s]
algorithm = "jacobi"                  # or "gauss-seidel", "implicit", "ecco"
order = ["motor", "arm"]              # Gauss-Seidel order (default: SSD order)
coupling = "zoh"                      # or "extrapolate", "input-derivatives" (jacobi)
step_rejection = false                # undo and halve a failing step (needs FMU state)
rejection_max_change = 10.0           # also reject when an output jumps by 10 x (1 + |y|)
# order = ["controller", ["motor", "arm"]]   # a list: a stage stepped together (Jacobi)
power_bonds = [["motor.tau1", "arm.qd1"]]  # effort and flow outputs: energy residual
ecco_abs_tolerance = 1e-6             # ecco_*: algorithm "ecco" (orchestrator/core/energy.py)
# with algorithm = "implicit" only (the defaults shown):
# implicit_tolerance = 1e-6           # max relative change of the coupled signals
# implicit_max_iterations = 20        # iterations of a step at most
# implicit_inner = "gauss-seidel"     # or "jacobi"
# implicit_hold = "mean"              # or "end" (what is held over the step)
# implicit_nonconvergence = "fail"    # or "accept" (counted in the metrics)
# implicit_first_guess = "extrapolate"  # or "start" (the value at the step's start)

[controller]
name = "task_space"                   # see robocosim.controllers
period = 1e-4                         # [s], a whole multiple of step_size
parameters = { beta = 100.0 }
# replaces = "controller"             # stand in for the SSD's controller FMU (closed loop)

[initial_state]                       # zero initial tracking error (docs/physics.md)
from_controller = true
link_lengths = [0.75, 0.75]           # true lengths, for the task-space laws

[plant]                               # where the controller's plant quantities come from
link_lengths = ["arm.l1", "arm.l2"]   # FMU parameters, system parameter connectors or numbers

[controller_fmu]                      # a component that is a sampled controller (its role)
instance = "controller"               # its outputs are held samples (metrics align them)
period = "period"                     # its parameter holding the sample period [s]
checks = "task_space"                 # this law's plant checks, with the FMU's parameters

[start_values]                        # FMU variables or system parameters
"arm.disturbance_scale" = 1.0

[output]
variables = ["arm.energy"]            # extra FMU outputs to record
record_every = 1                      # record every n-th communication step

[replace]                             # swap a component's FMU (a vendor's), no code
motor = "../fmus/build/VendorMotor.fmu"

[ports]                               # SSD connector -> the new FMU's variable
"motor.u1" = "V_a1"
"motor.qd1" = { variable = "n_1", unit = "rpm" }            # states the variable's unit
"motor.i1" = { variable = "cur", factor = 1e-3, offset = 0.0 }  # connector = f * var + o
```

Times and the step a scenario leaves out come from the SSD's
``DefaultExperiment`` (``startTime``, ``stopTime``, OSP's ``baseStepSize``);
with neither, the run is refused. Every key is checked: an unknown key or a
wrong type is an error naming the file and line; the implicit_* keys are taken with
algorithm = "implicit" only.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from robocosim.fmus.build import shipped_fmu

from ..common.errors import ScenarioError
from ..common.locations import scenarios_dir
from ..core.energy import ECCO_KEYS, check_settings
from ..core.slave import close_matches

ALGORITHMS = ("jacobi", "gauss-seidel", "implicit", "ecco")
MAX_STEPS = 1e12  # communication steps of one run (months at 10 us a step)
COUPLINGS = ("zoh", "extrapolate", "input-derivatives")

# section -> key -> accepted types
SCHEMA = {
    "": {"name": str, "description": str, "system": str, "simulation": dict,
         "controller": dict, "initial_state": dict, "start_values": dict, "output": dict,
         "replace": dict, "ports": dict, "plant": dict, "controller_fmu": dict,
         "outputs": list, "strict_units": bool},
    "simulation": {"start_time": (int, float), "stop_time": (int, float),
                   "step_size": (int, float), "algorithm": str, "order": list,
                   "coupling": str, "step_rejection": bool,
                   "rejection_max_change": (int, float),
                   "power_bonds": list, **{k: (int, float) for k in ECCO_KEYS},  # energy.py
                   # implicit coupling (orchestrator/implicit.py checks the values)
                   "implicit_tolerance": (int, float), "implicit_max_iterations": int,
                   "implicit_inner": str, "implicit_hold": str, "implicit_nonconvergence": str,
                   "implicit_first_guess": str},
    "controller": {"name": str, "period": (int, float), "parameters": dict, "replaces": str},
    "initial_state": {"from_controller": bool, "link_lengths": list},
    "controller_fmu": {"instance": str, "period": str, "checks": str},
    "output": {"variables": list, "record_every": int},
}

#: section.key -> what it sets, and its default in words where the default is not a value
#: of :class:`Scenario` (docs/scenario-format.md is made from these, SCHEMA and the
#: defaults: ``bash dev/scenario-format``; tests/test_docs.py checks that it is)
KEY_DOCS = {
    "name": ("the run's name: the output folder `out/<name>`", "the file's stem"),
    "description": ("free text, shown in reports", None),
    "system": ("the plant: an SSP .ssd, .ssp or folder, relative to this file", "required"),
    "simulation": ("times, step, algorithm and coupling", None),
    "controller": ("the Python controller and its parameters; none: open loop", None),
    "initial_state": ("the plant's initial state", None),
    "start_values": ("FMU variables (instance.variable) or system parameters -> value",
                     None),
    "output": ("what is recorded", None),
    "outputs": ("what to record: system connectors and component variables "
                "`instance.variable`, `*` and `?` as in shell patterns (`[\"motor.*\", "
                "\"*.tau*\"]`); `--record PATTERN` adds to it",
                "the system's connectors; without system output connectors, every "
                "component output"),
    "strict_units": ("refuse a connection between a connector with a unit and one "
                     "without (SSP 1.0 passes the value unconverted: a warning); "
                     "`--strict-units` sets it", None),
    "replace": ("instance -> FMU file (relative to this file): a vendor's FMU swapped in",
                None),
    "ports": ("instance.connector -> the new FMU's variable, or a table (below)", None),
    "plant": ("a controller's plant quantity (its PLANT: `link_lengths` for the paper's laws) "
              "-> its sources: FMU parameters `instance.variable` (converted from their "
              "unit), system parameter connectors or numbers", "the law's declared sources "
              "(`arm.l1`, `arm.l2`)"),
    "controller_fmu": ("the component that is a sampled controller, declared (below)",
                       "none: no component is one"),
    "controller_fmu.instance": ("the component: its outputs are held samples, the metrics "
                                "compare its sample at t_k with the plant at t_k", "required"),
    "controller_fmu.period": ("its parameter holding the sample period [s]: a step must "
                              "divide it", "none: not checked"),
    "controller_fmu.checks": ("a built-in law whose plant checks (path in reach) apply, with "
                              "the FMU's parameters of the same names", "none"),
    "simulation.start_time": ("start time [s]", "the SSD's DefaultExperiment startTime, "
                                                "else 0"),
    "simulation.stop_time": ("stop time [s]", "the SSD's DefaultExperiment stopTime; "
                                              "with neither, the run is refused"),
    "simulation.step_size": ("communication step [s]", "the SSD's OSP baseStepSize; with "
                                                       "neither, the run is refused"),
    "simulation.algorithm": ("the master algorithm", None),
    "simulation.order": ("Gauss-Seidel order of instances; a list in it is a stage stepped "
                         "together", "the SSD's component order"),
    "simulation.coupling": ("how inputs are held over a step (jacobi only)", None),
    "simulation.step_rejection": ("undo and halve a failing step (needs FMU state)", None),
    "simulation.rejection_max_change": ("also reject a step when an output jumps by this "
                                        "times (1 + |y|)", None),
    "simulation.power_bonds": ("`[[\"X.effort\", \"Y.flow\"], ...]`: the energy residual "
                               "of each exchange (ecco needs them)", None),
    "simulation.implicit_tolerance": ("max relative change of the coupled signals", None),
    "simulation.implicit_max_iterations": ("iterations of a step at most", None),
    "simulation.implicit_inner": ("how the FMUs step inside an iteration", None),
    "simulation.implicit_hold": ("what is held over the step (end: backward-Euler-like; "
                                 "mean: trapezoidal)", None),
    "simulation.implicit_nonconvergence": ("a step still apart after max iterations: stop "
                                           "the run, or accept it and count it", None),
    "simulation.implicit_first_guess": ("the first guess of the end-of-step values", None),
    "controller.name": ("the control law (the table below), `module:Class` or "
                        "`file.py:Class` (relative to this file)", "none: open loop"),
    "controller.period": ("sample period [s], a whole multiple of step_size",
                          "the step: it samples every step"),
    "controller.parameters": ("the law's parameters (the tables below)", None),
    "controller.replaces": ("the SSD's controller FMU this Python controller stands in for",
                            None),
    "initial_state.from_controller": ("start the plant at the controller's desired state "
                                      "(zero initial tracking error)", None),
    "initial_state.link_lengths": ("the true link lengths [m], for the task-space laws; "
                                   "used when the system has no arm parameters to read",
                                   "the arm FMU's own"),
    "output.variables": ("extra FMU outputs to record (instance.variable)", None),
    "output.record_every": ("record every n-th communication step", None),
}


@dataclass
class Scenario:
    path: Path | None
    system: Path
    name: str = "run"
    description: str = ""
    start_time: float = 0.0
    stop_time: float = 2.0
    step_size: float = 1e-4
    algorithm: str = "jacobi"
    order: list[str] | None = None
    controller: str | None = None
    controller_period: float | None = None
    controller_parameters: dict = field(default_factory=dict)
    #: the SSD component the Python controller stands in for (orchestrator/python_controller)
    controller_replaces: str | None = None
    initial_from_controller: bool = True
    link_lengths: tuple[float, float] = (0.75, 0.75)
    #: link_lengths given in the scenario ([initial_state]); else the arm's own are used
    link_lengths_given: bool = False
    #: [plant]: PLANT quantity -> its sources (names or numbers), run/plant.py resolves them
    plant: dict = field(default_factory=dict)
    #: [controller_fmu]: the component that is a sampled controller, and how to check it
    controller_fmu: dict = field(default_factory=dict)
    start_values: dict = field(default_factory=dict)
    output_variables: list[str] = field(default_factory=list)
    #: what to record: system connectors and component variables, fnmatch patterns
    #: ("arm.q1", "motor.*", "*.tau*"); empty: the default (orchestrator/run/recording.py)
    outputs: list[str] = field(default_factory=list)
    #: refuse a connection between a connector with a unit and one without (SSP 1.0 passes
    #: the value unconverted: a warning otherwise)
    strict_units: bool = False
    record_every: int = 1
    replace: dict = field(default_factory=dict)  # instance -> FMU path (relative to file)
    ports: dict = field(default_factory=dict)  # "instance.connector" -> PortEntry or variable
    coupling: str = "zoh"
    step_rejection: bool = False
    rejection_max_change: float = float("inf")  # relative jump of an output that rejects
    power_bonds: list = field(default_factory=list)  # [["X.effort", "Y.flow"], ...]: energy.py
    ecco: dict = field(default_factory=dict)  # the ecco_* keys given (energy.ECCO_KEYS)
    implicit: dict = field(default_factory=dict)  # the implicit_* keys given (implicit.py)
    #: "start_values.KEY" -> ", line N" in the scenario file, for messages
    lines: dict = field(default_factory=dict)

    @property
    def base_dir(self) -> Path | None:
        """The folder a scenario's relative names (a controller's file.py) start from."""
        return self.path.parent if self.path is not None else None

    def copy(self, **changes) -> Scenario:
        new = copy.deepcopy(self)
        for k, v in changes.items():
            if not hasattr(new, k):
                raise ScenarioError(f"scenario has no setting '{k}'")
            setattr(new, k, v)
        return new

    def check(self) -> None:
        """Refuse settings no run can have; names the setting and the value."""
        where = self.path or "scenario"
        for key, what in (("stop_time", "stopTime"), ("step_size", "OSP baseStepSize")):
            if getattr(self, key) is None:
                raise ScenarioError(f"{where}: no {key}: set [simulation] {key} (or the SSD's "
                                    f"DefaultExperiment {what}), or give "
                                    f"--{key.replace('_', '-')}")
        for key in ("start_time", "stop_time", "step_size", "controller_period"):
            value = getattr(self, key)
            if value is not None and not (isinstance(value, (int, float))
                                          and math.isfinite(value)):
                raise ScenarioError(f"{where}: {key} = {value} must be a finite number")
        if not self.step_size > 0:
            raise ScenarioError(f"{where}: step_size = {self.step_size} must be > 0")
        if self.controller_period is not None and not self.controller_period > 0:
            raise ScenarioError(f"{where}: controller_period = {self.controller_period} must "
                                "be > 0")
        if not self.stop_time > self.start_time:
            raise ScenarioError(f"{where}: stop_time = {self.stop_time} must be after "
                                f"start_time = {self.start_time}")
        if self.algorithm not in ALGORITHMS:
            raise ScenarioError(f"{where}: algorithm '{self.algorithm}' is not one of "
                                f"{', '.join(ALGORITHMS)}" + close_matches(self.algorithm,
                                                                          ALGORITHMS))
        if self.coupling not in COUPLINGS:
            raise ScenarioError(f"{where}: coupling '{self.coupling}' is not one of "
                                f"{', '.join(COUPLINGS)}" + close_matches(self.coupling,
                                                                         COUPLINGS))
        if self.record_every < 1:
            raise ScenarioError(f"{where}: record_every = {self.record_every} must be >= 1")
        steps = (self.stop_time - self.start_time) / self.step_size
        if not steps < MAX_STEPS:  # beyond: a run that never ends (and int() overflows)
            raise ScenarioError(f"{where}: {steps:.3g} steps of {self.step_size:g} s from "
                                f"{self.start_time:g} s to {self.stop_time:g} s; at most "
                                f"{MAX_STEPS:.0e} steps a run")
        if not self.rejection_max_change > 0:  # NaN too: it would switch rejection off
            raise ScenarioError(f"{where}: rejection_max_change = {self.rejection_max_change} "
                                "must be > 0 (inf: reject on non-finite outputs only)")
        if self.rejection_max_change != float("inf") and not self.step_rejection:
            raise ScenarioError(f"{where}: rejection_max_change = {self.rejection_max_change:g} "
                                "is used by step rejection only, which is off: set "
                                "step_rejection = true, or remove the key")
        if self.implicit:
            from ..core.implicit import check_options

            check_options(self.implicit, where)
        if self.order is not None and not all(_order_item(n) for n in self.order):
            raise ScenarioError(f"{where}: order = {self.order!r} must be instance names "
                                "(or lists of them: a stage stepped together)")
        if self.controller is not None:
            self.controller_decimation()
            self._check_controller_period(where)
        check_settings(self, where)  # power bonds and ecco_* keys (energy.py)

    def _check_controller_period(self, where) -> None:
        period = self.controller_period or self.step_size
        run = (self.stop_time - self.start_time) * (1 + 1e-12)
        if period > run and self.step_size <= run:  # a step too long is refused on its own
            raise ScenarioError(f"{where}: controller period {period:g} s is longer than the "
                                f"run ({self.start_time:g} s to {self.stop_time:g} s): it would "
                                "sample once and hold that command to the end")

    def controller_decimation(self) -> int:
        """Communication steps per controller sample; refuses a period that is no multiple."""
        period = self.controller_period or self.step_size
        ratio = period / self.step_size
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
            raise ScenarioError(
                f"{self.path or 'scenario'}: controller period {period:g} s is not a whole "
                f"multiple of the communication step {self.step_size:g} s")
        return n

    def apply_overrides(self, settings: list[str]) -> None:
        """``instance.var=value`` (start values) or ``controller.param=value``."""
        seen = {}
        for item in settings:
            if "=" not in item:
                raise ScenarioError(f"--set {item!r}: expected NAME=VALUE")
            key, text = (s.strip() for s in item.split("=", 1))
            if not key:
                raise ScenarioError(f"--set {item!r}: no name before '='")
            if key in seen:  # the last would win without a word
                raise ScenarioError(f"--set {key}: given twice ({seen[key]!r} and {text!r})")
            seen[key] = text
            if key.startswith("controller.") and self.controller is not None:
                param = key.split(".", 1)[1]
                self.controller_parameters[param] = controller_value(self.controller, param,
                                                                     text, self.base_dir)
            else:
                self.start_values[key] = CommandLineValue(text)


def _order_item(item) -> bool:
    """An entry of a Gauss-Seidel order: an instance name, or a non-empty list of names
    (a stage whose members step together, from the outputs before it)."""
    if isinstance(item, list):
        return bool(item) and all(isinstance(n, str) and n.strip() for n in item)
    return isinstance(item, str) and bool(item.strip())


class CommandLineValue(str):
    """A value typed on the command line (``--set NAME=TEXT``): parsed against the
    declared type of what it sets (FMU variable, system connector, controller
    parameter), never guessed."""


@dataclass(frozen=True)
class PortEntry:
    """One ``[ports]`` entry: the new FMU's variable behind an SSD connector, and the
    unit or conversion the user states (connector value = factor * variable + offset)."""

    key: str
    variable: str
    unit: str | None = None
    factor: float | None = None
    offset: float | None = None
    line: str = ""  # ", line N" of the scenario file
    file: str = ""  # the scenario file

    @property
    def where(self) -> str:
        return f"{self.file}{self.line}: [ports] '{self.key}'" if self.file else \
            f"[ports] '{self.key}'"


PORT_KEYS = {"variable": str, "unit": str, "factor": (int, float), "offset": (int, float)}


def _port_entry(path, text, key, value) -> PortEntry:
    line = _line_of(text, key)
    if isinstance(value, str):
        return PortEntry(key, value, line=line, file=str(path))
    if not isinstance(value, dict):
        raise ScenarioError(f"{path}{line}: [ports] '{key}' must be a variable name or a table "
                            f"{{ variable = ..., unit = ... }}, got {value!r}")
    for k, v in value.items():
        if k not in PORT_KEYS:
            raise ScenarioError(f"{path}{line}: [ports] '{key}': unknown key '{k}' (keys: "
                                f"{', '.join(PORT_KEYS)})" + close_matches(k, PORT_KEYS))
        if not isinstance(v, PORT_KEYS[k]) or isinstance(v, bool):
            raise ScenarioError(f"{path}{line}: [ports] '{key}': {k} = {v!r} has the wrong type")
    if "variable" not in value:
        raise ScenarioError(f"{path}{line}: [ports] '{key}' needs a variable")
    if "unit" in value and ("factor" in value or "offset" in value):
        raise ScenarioError(f"{path}{line}: [ports] '{key}': give unit or factor/offset, "
                            "not both")
    factor = value.get("factor")
    if "offset" in value and factor is None:
        factor = 1.0
    for k in ("factor", "offset"):
        if k in value and not math.isfinite(value[k]):
            raise ScenarioError(f"{path}{line}: [ports] '{key}': {k} = {value[k]} is not finite")
    if factor is not None and factor == 0:
        raise ScenarioError(f"{path}{line}: [ports] '{key}': factor = 0 cuts the signal")
    return PortEntry(key, value["variable"], value.get("unit"),
                     None if factor is None else float(factor),
                     None if factor is None else float(value.get("offset", 0.0)), line, str(path))


def parse_value(text: str):
    """A command-line value as TOML reads it (numbers, booleans, arrays, strings)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def controller_value(controller: str | None, param: str, text: str, base_dir=None):
    """A ``--set controller.PARAM=TEXT`` value, parsed against the parameter's declared
    type when the controller declares it (robocosim.controllers.parse_parameter)."""
    try:
        from robocosim.controllers import parse_parameter
    except ImportError:  # controllers without declared types: TOML's reading
        return parse_value(text)
    if controller is None:
        raise ScenarioError(f"--set controller.{param}={text}: the scenario has no controller")
    try:
        return parse_parameter(controller, param, text, base_dir)
    except ValueError as err:
        raise ScenarioError(f"--set controller.{param}={text}: {err}") from None


def _line_of(text: str, key: str) -> str:
    for number, line in enumerate(text.splitlines(), start=1):
        if re.match(rf'\s*"?{re.escape(key)}"?\s*=', line) or re.match(
                rf"\s*\[\s*{re.escape(key)}\s*\]", line):
            return f", line {number}"
    return ""


def _check_section(path, text, section: str, table: dict) -> None:
    allowed = SCHEMA[section]
    for key, value in table.items():
        label = f"{section}.{key}" if section else key
        if key not in allowed:
            raise ScenarioError(f"{path}{_line_of(text, key)}: unknown key '{label}'"
                                + close_matches(key, allowed))
        if not isinstance(value, allowed[key]) or (isinstance(value, bool)
                                                   and allowed[key] is not bool):
            expected = allowed[key]
            names = (" or ".join(t.__name__ for t in expected) if isinstance(expected, tuple)
                     else expected.__name__)
            raise ScenarioError(f"{path}{_line_of(text, key)}: '{label}' must be {names}, "
                                f"got {type(value).__name__} {value!r}")


def shipped_scenario(name: str) -> Path | None:
    """The shipped scenario `name` (a bare name such as ``sim2_task_space``), or None when
    `name` is a path (a folder, a suffix) or no shipped scenario has that name."""
    if not name or Path(name).name != name or Path(name).suffix or name in (".", ".."):
        return None
    shipped = scenarios_dir() / f"{name}.toml"
    return shipped if shipped.is_file() else None


def scenario_argument(text: str) -> Path:
    """A command line's SCENARIO: the path as typed, or the shipped scenario when it is a
    bare name that names no file here (studies keep the path: their workers load it)."""
    path = Path(text)
    shipped = None if path.exists() else shipped_scenario(text)
    return shipped or path


def shipped_names() -> list[str]:
    return sorted(p.stem for p in scenarios_dir().glob("*.toml"))


def load_scenario(path) -> Scenario:
    """A scenario file; a bare name that is no file here is the shipped scenario of that
    name (``robocosim run sim2_task_space``): a file of the name, as typed, comes first."""
    from ..common.bounded_read import (
        MAX_SCENARIO_BYTES,
        MAX_TOML_DEPTH,
        read_regular,
        toml_depth,
    )

    path = Path(path)
    if not path.exists():
        shipped = shipped_scenario(str(path))
        if shipped is not None:
            path = shipped
        elif Path(str(path)).name == str(path) and not path.suffix:
            raise ScenarioError(f"{path}: no such scenario file, and no shipped scenario of "
                                f"that name (shipped: {', '.join(shipped_names())}; "
                                "`robocosim examples` lists them)")
    try:
        text = read_regular(path, "scenario", MAX_SCENARIO_BYTES, ScenarioError).decode(
            "utf-8").removeprefix("\ufeff")  # TOML is UTF-8
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not a UTF-8 text file (byte {err.start}: "
                            f"{err.object[err.start:err.start + 1]!r}); a scenario is TOML, "
                            "which is UTF-8") from None
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found") from None
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read scenario: {err.strerror}") from None
    if toml_depth(text) > MAX_TOML_DEPTH:
        raise ScenarioError(f"{path}: tables or arrays nested more than {MAX_TOML_DEPTH} deep; "
                            "a scenario needs a few levels")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: malformed TOML: {err}") from None
    except RecursionError:  # nesting the bracket count does not see
        raise ScenarioError(f"{path}: nested too deep to read") from None
    _check_section(path, text, "", data)
    for section in ("simulation", "controller", "initial_state", "output", "controller_fmu"):
        _check_section(path, text, section, data.get(section, {}))
    if "system" not in data:
        raise ScenarioError(f"{path}: missing key 'system' (the .ssd/.ssp of the plant)")
    sim, ctl = data.get("simulation", {}), data.get("controller", {})
    init, out = data.get("initial_state", {}), data.get("output", {})
    if ctl and not str(ctl.get("name", "")).strip():  # "" would run open loop silently
        raise ScenarioError(f"{path}{_line_of(text, 'controller')}: [controller] needs a name")
    # the file's stem is made a plain name; a name the user writes must be one
    name = data.get("name", re.sub(r"[^A-Za-z0-9 ._+-]", "_", path.stem).lstrip(" ._+-")
                    or "run")
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9 ._+-]*", name) or ".." in name:
        raise ScenarioError(f"{path}{_line_of(text, 'name')}: name = {name!r} must be a plain "
                            "file name (letters, digits, spaces, . _ + -): it names the "
                            "output folder out/<name>")
    for key, value in data.get("replace", {}).items():
        if not isinstance(value, str):
            raise ScenarioError(f"{path}{_line_of(text, key)}: [replace] '{key}' must be "
                                f"a string, got {value!r}")
    ports = {}
    for key, value in data.get("ports", {}).items():
        if key.count(".") < 1 or not all(key.split(".", 1)):
            raise ScenarioError(f"{path}{_line_of(text, key)}: [ports] '{key}' must be "
                                "'component.connector'")
        ports[key] = _port_entry(path, text, key, value)
    for key, value in data.get("start_values", {}).items():
        if not isinstance(value, (int, float, bool, str)):
            hint = (f" (a dotted name is quoted: \"{key}.{next(iter(value))}\" = ...)"
                    if isinstance(value, dict) and value else "")
            raise ScenarioError(f"{path}{_line_of(text, key)}: start value '{key}' must be a "
                                f"number, boolean or string, got {value!r}{hint}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ScenarioError(f"{path}{_line_of(text, key)}: start value '{key}' = {value} "
                                "is not finite")
    for key, items in (("variables", out.get("variables", [])),
                       ("outputs", data.get("outputs", [])),
                       ("order", sim.get("order") or [])):
        if not all((isinstance(v, str) and v.strip()) or (key == "order" and _order_item(v))
                   for v in items):
            raise ScenarioError(f"{path}{_line_of(text, key)}: {key} must be a list of names "
                                f"(strings), got {items!r}")
    lengths = init.get("link_lengths", [0.75, 0.75])
    if len(lengths) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                    and 0 < v < 1e3 for v in lengths):
        raise ScenarioError(f"{path}{_line_of(text, 'link_lengths')}: link_lengths must be two "
                            f"numbers between 0 and 1000 [m], got {lengths!r}")
    plant = _plant_table(path, text, data.get("plant", {}))
    role = data.get("controller_fmu", {})
    if role and "instance" not in role:
        raise ScenarioError(f"{path}{_line_of(text, 'controller_fmu')}: [controller_fmu] needs "
                            "an instance (the component that is the controller)")
    implicit_keys = [k for k in sim if k.startswith("implicit_")]
    if implicit_keys and sim.get("algorithm", "jacobi") != "implicit":
        raise ScenarioError(f"{path}{_line_of(text, implicit_keys[0])}: {implicit_keys[0]} is "
                            "for algorithm = \"implicit\", and the scenario's algorithm is "
                            f"'{sim.get('algorithm', 'jacobi')}'")
    system = (path.parent / data["system"]).resolve()
    default = _default_experiment(system)
    for key, ssd_key in (("start_time", "start"), ("stop_time", "stop"),
                         ("step_size", "step")):
        if key not in sim:
            # None: neither gives it; the command line still may (Scenario.check says so)
            sim[key] = default[ssd_key] if default[ssd_key] is not None or key != \
                "start_time" else 0.0
    scenario = Scenario(
        path=path,
        system=system,
        name=name,
        description=data.get("description", ""),
        start_time=float(sim["start_time"]),
        stop_time=None if sim["stop_time"] is None else float(sim["stop_time"]),
        step_size=None if sim["step_size"] is None else float(sim["step_size"]),
        algorithm=sim.get("algorithm", "jacobi"),
        order=sim.get("order"),
        controller=ctl.get("name"),
        controller_period=float(ctl["period"]) if "period" in ctl else None,
        controller_parameters=dict(ctl.get("parameters", {})),
        controller_replaces=ctl.get("replaces"),
        initial_from_controller=init.get("from_controller", True),
        link_lengths=(float(lengths[0]), float(lengths[1])),
        link_lengths_given="link_lengths" in init,
        plant=plant,
        controller_fmu=dict(role),
        start_values=dict(data.get("start_values", {})),
        output_variables=list(out.get("variables", [])),
        outputs=list(data.get("outputs", [])),
        strict_units=data.get("strict_units", False),
        record_every=int(out.get("record_every", 1)),
        replace={k: str(shipped_fmu((path.parent / v).resolve()))
                 for k, v in data.get("replace", {}).items()},
        ports=ports,
        coupling=sim.get("coupling", "zoh"),
        step_rejection=sim.get("step_rejection", False),
        rejection_max_change=float(sim.get("rejection_max_change", float("inf"))),
        power_bonds=list(sim.get("power_bonds", [])),
        ecco={k: v for k, v in sim.items() if k in ECCO_KEYS},
        implicit={k: v for k, v in sim.items() if k.startswith("implicit_")},
        lines={f"start_values.{k}": _line_of(text, k) for k in data.get("start_values", {})},
    )
    if scenario.stop_time is not None and scenario.step_size is not None:
        scenario.check()  # else the command line may still give them: checked then
    return scenario


def _plant_table(path, text, table: dict) -> dict:
    """[plant]: each quantity a list of sources, each a name (an FMU parameter
    ``instance.variable`` or a system parameter connector) or a finite number."""
    out = {}
    for key, value in table.items():
        items = value if isinstance(value, list) else [value]
        if not items or not all((isinstance(v, str) and v.strip()) or (
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v))
                for v in items):
            raise ScenarioError(f"{path}{_line_of(text, key)}: [plant] {key} = {value!r} must "
                                "be names (instance.variable or a system parameter connector) "
                                "or finite numbers, or a list of them")
        out[key] = list(items)
    return out


def _default_experiment(system: Path) -> dict:
    from .ssd import read_system

    return read_system(system).default_experiment


def scenario_from_system(path) -> Scenario:
    """An open-loop scenario for an SSP system alone (``robocosim run SYSTEM``): times
    and step from its DefaultExperiment (the command line may give them instead)."""
    path = Path(path).resolve()
    default = _default_experiment(path)
    sc = Scenario(path=None, system=path, name=path.stem if path.suffix else path.name,
                  controller=None)
    sc.start_time = default["start"] if default["start"] is not None else 0.0
    sc.stop_time = default["stop"]  # None: the command line must give it
    sc.step_size = default["step"]
    return sc
