"""Fitting FMUs into a system: the one check that both `check` and `run` use.

A scenario may replace a component's FMU (``[replace] motor = "VendorMotor.fmu"``)
and map the SSD's connector names to the new FMU's variables
(``[ports] "motor.u1" = "V_a1"``, or a table that also states the variable's
unit or its conversion). :func:`fit_system` resolves every connector of every
component to an FMU variable and every connection to one linear map
(``end = factor * start + offset``) made of, in order: the start port's unit
conversion, the connection's (unit conversion between its connectors, or the
SSD's LinearTransformation), the end port's unit conversion. Everything that
does not fit is a problem in one list, worded once: `check` prints them all,
`run` refuses with them. Nothing is converted by 1 on a guess (orchestrator/units.py).
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..common.errors import RobocosimError
from ..common.typed_text import decimal_value, is_decimal
from ..core.algorithm import order_stages
from ..core.fmu_check import check_fmu
from ..core.slave import close_matches
from ..core.units import IDENTITY, Conversion, conversion, known_units, unit_of_variable, units_of
from .scenario import CommandLineValue, PortEntry
from .ssd import Connection, Endpoint, SystemStructure, connection_problems

#: capability flag -> what robocosim needs it for
FLAG_USES = {
    "canGetAndSetFMUstate": "step rejection and retry (step_rejection = true), "
                            "implicit coupling (algorithm = \"implicit\")",
    "canInterpolateInputs": "coupling = \"input-derivatives\"",
    "canHandleVariableCommunicationStepSize": "retrying a rejected step with a smaller step, "
                                              "algorithm \"ecco\" (it varies the step)",
    "canBeInstantiatedOnlyOncePerProcess": "(if true) a second instance in one process, "
                                           "parallel runs in one worker",
    "needsExecutionTool": "(if true) a tool the FMU calls must be installed",
}
_REAL_TYPES = ("Real", "Float64", "Float32")
#: the value range of each integer type (FMI 2.0 Integer is a 32-bit int)
_INT_RANGES = {"Integer": (-2**31, 2**31 - 1), "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1),
               "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
               "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
               "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}
_INT_TYPES = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
              "UInt64")


@dataclass
class PortRow:
    """One component connector and the FMU variable behind it."""

    instance: str
    connector: str
    variable: str | None
    causality: str | None = None
    type: str | None = None
    unit: str | None = None  # the variable's unit (as stated in [ports], or the FMU's)
    expected_unit: str | None = None  # the connector's unit (SSD, else the original FMU's)
    conversion: Conversion = IDENTITY  # variable -> connector for outputs, else the reverse
    problem: str | None = None
    stated: str = ""  # what [ports] stated, for the report

    @property
    def effective_unit(self) -> str | None:
        if self.stated.startswith("factor"):  # a stated factor yields the connector's unit
            return self.expected_unit
        return self.expected_unit if self.expected_unit is not None else self.unit


@dataclass
class Fit:
    system: SystemStructure
    rows: list[PortRow] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: what SSP 1.0 allows but may be a mistake (a unit on one side of a connection only):
    #: on stderr, in `check` and in run.json; not problems (the exit code counts those)
    warnings: list[str] = field(default_factory=list)
    strict_units: bool = False  # the scenario's strict_units / --strict-units
    fmus: dict = field(default_factory=dict)  # instance -> model description (replaced)
    model_descriptions: dict = field(default_factory=dict)  # every instance
    #: the scenario's start values, typed, keyed by system connector or instance.variable
    start_values: dict = field(default_factory=dict)
    #: the SSD's parameter bindings, typed and in the target's unit (applied first)
    binding_values: dict = field(default_factory=dict)
    #: (start, end) of a fitted connection -> the conversion applied on it, when not 1
    connection_conversions: list = field(default_factory=list)
    rows_by_port: dict = field(default_factory=dict)  # (instance, connector) -> PortRow
    original: SystemStructure | None = None  # the system as the SSD has it

    def check_value(self, key: str, value, where: str) -> str | None:
        """The problem of setting `key` (a start value's name) to `value`, or None: the
        check a run makes, for a value a study will set later (a sweep axis)."""
        variables = {i: {v.name: v for v in md.modelVariables}
                     for i, md in self.model_descriptions.items()}
        before = len(self.problems)
        _fit_value(key, value, None, self.system, self, variables, where, self.rows_by_port)
        found = self.problems[before:]
        del self.problems[before:]
        return found[0] if found else None


def _port_entries(ports: dict) -> dict[str, PortEntry]:
    return {k: (v if isinstance(v, PortEntry) else PortEntry(k, v)) for k, v in ports.items()}


def _fmu_units(md) -> dict:
    """What an FMU's own units mean: its UnitDefinitions, nothing else (a unit name it
    does not define is not guessed from robocosim's table)."""
    return units_of(md) if md is not None else {}


def _ssd_units(system: SystemStructure, original=None) -> dict:
    """What the SSD's connector units mean: its ssd:Units, else the original FMU's
    definitions (for a replaced component), else robocosim's table of common units."""
    table = known_units()
    table.update(_fmu_units(original))
    table.update(system.units)
    return table


def _read_md(path: Path, inst: str, fit: Fit):
    try:
        return check_fmu(path)
    except RobocosimError as err:
        fit.problems.append(f"component '{inst}': {err}")
        return None


def fit_system(system: SystemStructure, replace: dict, ports: dict, scenario=None) -> Fit:
    """The system with replaced components, renamed ports and every conversion, and the
    problems found. `replace` maps instances to FMU paths; `ports` [ports] entries."""
    if getattr(scenario, "controller_replaces", None):  # the Python controller in its place
        from .python_controller import python_controller_in_place

        if scenario.controller_replaces in replace:
            raise RobocosimError(f"{scenario.path or 'scenario'}: [controller] replaces = "
                                 f"'{scenario.controller_replaces}' and [replace] "
                                 f"'{scenario.controller_replaces}' both: choose one")
        system = python_controller_in_place(system, scenario.controller_replaces,
                                            str(scenario.path or "scenario"))
    new = copy.copy(system)
    new.components = dict(system.components)
    fit = Fit(system=new, notes=list(system.notes), original=system,
              strict_units=bool(getattr(scenario, "strict_units", False)))
    entries = _port_entries(ports)
    for inst in replace:
        if inst not in system.components:
            fit.problems.append(f"[replace] '{inst}': no component '{inst}' in {system.path}"
                                + close_matches(inst, system.components))
    for key, e in entries.items():
        inst = key.split(".", 1)[0]
        if inst not in system.components:
            fit.problems.append(f"{e.where}: no component '{inst}' in {system.path}"
                                + close_matches(inst, system.components))
    originals = {}
    for inst, path in system.components.items():
        if inst in replace:
            new.components[inst] = Path(replace[inst]).resolve()
        md = _read_md(new.components[inst], inst, fit)
        if md is None:
            continue
        fit.model_descriptions[inst] = md
        fit.notes += _unusual_units(inst, md)
        fit.problems += _variable_problems(inst, md, new.components[inst])
        if inst in replace:
            fit.fmus[inst] = md
            try:
                originals[inst] = check_fmu(path)
            except RobocosimError:
                originals[inst] = None  # the SSD's own units still say what is meant
            _check_instantiation(md, new.components[inst], inst, replace, fit)
    rows = _port_rows(system, fit, entries, originals)
    fit.rows_by_port = rows
    _declared_connectors(system, fit, replace, rows)
    _shared_inputs(rows, fit)
    _shared_outputs(system, rows, fit, entries)
    drives, fed = connected_system_connectors(system)
    for name, kind in system.connectors.items():
        if (kind == "output" and name not in fed) or (kind != "output" and name not in drives):
            fit.notes.append(f"system connector {name} ({kind}) is in no connection")
    _check_unused_entries(system, entries, rows, fit)
    connections = []
    for c in system.connections:
        fitted = _fit_connection(c, rows, system, fit)
        if fitted is not None:
            connections.append(fitted)
    new.connections = connections
    if len(fit.model_descriptions) == len(system.components):
        variables = {i: {v.name: v for v in md.modelVariables}
                     for i, md in fit.model_descriptions.items()}
        fit.problems += [_with_port_lines(p, entries, rows)
                         for p in connection_problems(new, variables)]
        _fit_parameter_values(system, fit, rows, variables)
        fit.problems += _conflicts(fit.binding_values, new, "parameter bindings")
        if scenario is not None:
            fit.problems += check_capabilities(scenario, fit.model_descriptions)
            fit.start_values = _typed_start_values(scenario, new, fit, variables)
            fit.problems += _scenario_problems(scenario, new, variables, system)
        fit.warnings += _unfed_inputs(system, variables, fit.binding_values,
                                      scenario.start_values if scenario is not None else {})
    return fit


def _controller_unit_problems(ctl, name, system: SystemStructure, where) -> list[str]:
    """A Python controller reads and drives system connectors as plain numbers in the
    units it declares (`UNITS`: the paper's laws, rad, A, V, ...). A connector the SSD
    declares in another unit (u1 in mV) would reach it unconverted: refused, naming both."""
    units = getattr(ctl, "UNITS", None) or {}
    defs = {**known_units(), **(system.units or {})}
    problems = []
    for connector in (*ctl.inputs, *ctl.outputs):
        ours, declared = units.get(connector), system.connector_units.get((None, connector))
        if ours is None or declared is None or ours == declared:
            continue
        what = "reads" if connector in ctl.inputs else "commands"
        head = (f"{where}: system connector {connector} is declared in '{declared}' and "
                f"controller '{name}' {what} it in '{ours}'")
        try:
            conv = conversion(declared, defs.get(declared), ours, defs.get(ours), head)
        except RobocosimError as err:
            problems.append(str(err))
            continue
        if not conv.identity:
            problems.append(f"{head}: its values would pass unconverted (1 {declared} = "
                            f"{conv.factor:g} {ours}); declare '{ours}' on the connector (the "
                            "SSD's connections convert to the FMUs' units)")
    return problems


def _unfed_inputs(system: SystemStructure, variables, bindings, start_values) -> list[str]:
    """A component input the SSD declares as a connector, that no connection feeds and no
    value sets, keeps its FMU's start value for the whole run: allowed, but most often a
    connection left out (motor.qd2: the back EMF of motor 2 at 0), so it is said."""
    ended = {(c.end.element, c.end.connector) for c in system.connections}
    said = []
    for (element, name), decl in system.declarations.items():
        key = f"{element}.{name}"
        if element is None or decl.kind != "input" or (element, name) in ended \
                or key in bindings or key in start_values:
            continue
        v = variables.get(element, {}).get(name)
        start = getattr(v, "start", None) if v is not None else None
        said.append(f"{key}: an input the SSD declares, in no connection and set by no "
                    f"value: it keeps its start value ({start if start is not None else 'none'}"
                    ") for the whole run")
    return said


def _scenario_problems(sc, system: SystemStructure, variables, original) -> list[str]:
    """What a run would refuse in the scenario itself: its controller (name, parameters,
    the connectors it reads and drives, the initial state it sets), its output variables."""
    where = sc.path or "scenario"
    problems = []
    # a component input a connection feeds takes its source's value at initialisation
    # (initial_inputs.py) and at every step: a start value for it would not be used
    fed = {str(c.end): str(c.start) for c in system.connections
           if c.end.element is not None and getattr(variables.get(c.end.element, {}).get(
               c.end.connector), "causality", None) == "input"}  # a parameter: set once
    unused = [f"{k} (fed by {fed[k]})" for k in sc.start_values if k in fed]
    if unused:
        problems.append(f"{where}: start value(s) {', '.join(unused)}: a connection sets "
                        "these inputs from their source at initialisation and at every step, "
                        "so the value would not be used; set the source instead")
    if sc.controller:
        from robocosim.controllers import make_controller

        try:
            ctl = make_controller(sc.controller, sc.step_size * sc.controller_decimation(),
                                  sc.controller_parameters, base_dir=sc.base_dir)
        except (ValueError, TypeError, RobocosimError) as err:
            return [f"{where}: controller: {err}"]
        # connected in the SSD (a connection dropped for a port problem is that problem)
        drives, fed = connected_system_connectors(original)
        outputs = [n for n, k in system.connectors.items() if k == "output" and n in fed]
        inputs = [n for n, k in system.connectors.items() if k == "input" and n in drives]
        for names, have, what in ((ctl.inputs, outputs, "output"),
                                  (ctl.outputs, inputs, "input")):
            missing = [n for n in names if n not in have]
            if missing:
                problems.append(f"{where}: controller '{sc.controller}' needs system {what} "
                                f"connector(s) {', '.join(missing)}, which "
                                f"{system.where or system.path} does not have connected (it "
                                f"has: {', '.join(have) or 'none'})")
        problems += _controller_unit_problems(ctl, sc.controller, system, where)
        overwritten = [k for k in sc.start_values if k in ctl.outputs]
        if overwritten:
            problems.append(f"{where}: start value(s) {', '.join(overwritten)}: the controller "
                            "drives these inputs from its first sample, so the value would be "
                            "overwritten")
        if sc.initial_from_controller and sc.start_time != 0.0:
            problems.append(f"{where}: initial_state.from_controller places the arm on the path "
                            f"at t = 0, but start_time = {sc.start_time:g} s: set start_time = "
                            "0, or from_controller = false with q1_start ... as start values")
        if sc.initial_from_controller:
            params = [n for n, k in system.connectors.items() if k == "parameter"
                      and n in drives]
            missing = [n for n in ("q1_start", "q2_start", "qd1_start", "qd2_start")
                       if n not in params]
            if missing:
                problems.append(f"{where}: initial_state.from_controller needs system "
                                f"parameter connector(s) {', '.join(missing)}")
    if sc.order is not None:
        inner = getattr(sc, "implicit", {}).get("implicit_inner", "gauss-seidel")
        if sc.algorithm != "gauss-seidel" and (sc.algorithm, inner) != ("implicit",
                                                                        "gauss-seidel"):
            problems.append(f"{where}: order = {sc.order} is for gauss-seidel; the "
                            f"{sc.algorithm} algorithm steps every instance at once")
        elif sorted(n for stage in order_stages(sc.order) for n in stage) != sorted(variables):
            problems.append(f"{where}: Gauss-Seidel order {sc.order} must list each instance "
                            f"once: {', '.join(variables)}")
    for name in sc.output_variables:
        inst, _, var = name.partition(".")
        v = variables.get(inst, {}).get(var)
        if v is None:
            problems.append(f"{where}: output variable '{name}': no such instance.variable"
                            + close_matches(name, [f"{i}.{n}" for i, vs in variables.items()
                                                   for n in vs]))
        elif v.causality not in ("output", "local", "parameter", "calculatedParameter"):
            problems.append(f"{where}: output variable '{name}' is {v.causality}, not "
                            "readable")
    return problems


# -- ports ---------------------------------------------------------------------------
def _used_connectors(system: SystemStructure) -> list[tuple[str, str, str]]:
    """(instance, connector, 'output' or 'input') of every component end of a connection."""
    out = {}
    for c in system.connections:
        if c.start.element is not None:
            out.setdefault((c.start.element, c.start.connector), "output")
        if c.end.element is not None:
            out.setdefault((c.end.element, c.end.connector), "input")
    return sorted((i, n, k) for (i, n), k in out.items())


def _variable_problems(inst, md, path) -> list[str]:
    """Variables a master cannot address unambiguously: a name twice, a value reference
    outside FMI's unsigned 32 bits."""
    problems, seen = [], set()
    for v in md.modelVariables:
        if v.name in seen:
            problems.append(f"{inst}: {Path(path).name} declares variable '{v.name}' twice")
        seen.add(v.name)
        vr = v.valueReference
        if not isinstance(vr, int) or not 0 <= vr <= 0xFFFFFFFF:
            problems.append(f"{inst}: {Path(path).name}: variable '{v.name}' has valueReference "
                            f"{vr}, outside 0 .. 4294967295")
    return problems


def _unusual_units(inst, md) -> list[str]:
    """An FMU that defines a common unit name (mA, rpm, ...) unlike its usual meaning: its
    own definition is used, as FMI says, and this says so."""
    usual = known_units()
    return [f"{inst}: {md.modelName} defines '{name}' as {u.base_unit()}, not the usual "
            f"{usual[name].base_unit()}; its own definition is used ([ports] factor = ... "
            "overrides it)"
            for name, u in units_of(md).items()
            if name in usual and not _same_but_rad(u, usual[name])] + [
        f"{inst}: {md.modelName} defines '{name}' with a negative factor ({u.base_unit()}): "
        "its values are converted with their sign flipped against SI"
        for name, u in units_of(md).items() if u.factor < 0]


def _same_but_rad(a, b) -> bool:
    return a.exponents[:7] == b.exponents[:7] \
        and math.isclose(a.factor, b.factor, rel_tol=1e-12) \
        and math.isclose(a.offset, b.offset, rel_tol=1e-12, abs_tol=1e-12)  # [7] is rad


def _declared_connectors(system, fit, replace, rows) -> None:
    """An SSD connector of a component (not replaced) that no connection uses still names a
    variable of its FMU, of the kind it says."""
    for (inst, name), decl in system.declarations.items():
        md = fit.model_descriptions.get(inst)
        if inst is None or inst in replace or md is None or (inst, name) in rows:
            continue
        v = next((x for x in md.modelVariables if x.name == name), None)
        here = f"{system.where or system.path}, line {decl.line}: connector {inst}.{name}"
        if v is None:
            fit.problems.append(f"{here}: {fit.system.components[inst].name} has no variable "
                                f"'{name}'" + close_matches(name, [x.name for x in
                                                                   md.modelVariables]))
        elif not _declaration_fits(decl, v):
            fit.problems.append(f"{here}: the SSD declares it {decl.kind} {decl.type or ''}, "
                                f"but {fit.system.components[inst].name} has {name} as "
                                f"{v.causality} {v.type}".replace("  ", " "))


def _shared_inputs(rows, fit) -> None:
    """Two inputs the master sets that share one value reference set each other."""
    seen = {}
    for (inst, _conn), r in rows.items():
        v = None
        md = fit.model_descriptions.get(inst)
        if md is not None and r.causality == "input" and not r.problem:
            v = next((x for x in md.modelVariables if x.name == r.variable), None)
        if v is None:
            continue
        key = (inst, v.type, v.valueReference)
        if key in seen and seen[key] != v.name:
            fit.problems.append(f"{inst}: inputs {seen[key]} and {v.name} of "
                                f"{fit.system.components[inst].name} share valueReference "
                                f"{v.valueReference}: setting one sets the other")
        seen.setdefault(key, v.name)


def _listed(names) -> str:
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"


def _shared_outputs(system, rows, fit, entries) -> None:
    """Two connectors of one component that read one FMU output (by one name, or by two
    aliases: one value reference) would pass one value for two, and leave an output the
    system means unread; refused (two connectors onto one input are: connection_problems)."""
    for inst, md in fit.model_descriptions.items():
        by_name = {v.name: v for v in md.modelVariables}
        readers: dict[tuple, list[PortRow]] = {}
        for (i, _conn), r in sorted(rows.items()):
            if i == inst and not r.problem and r.causality in ("output", "calculatedParameter"):
                v = by_name[r.variable]
                readers.setdefault((v.type, v.valueReference), []).append(r)
        read = set(readers)
        for (_type, vr), group in readers.items():
            if len(group) < 2:
                continue
            first = group[0].variable
            aliases = sorted({r.variable for r in group} - {first})
            mapped = [entries[f"{inst}.{r.connector}"].where for r in group
                      if f"{inst}.{r.connector}" in entries]
            unread = [v.name for v in md.modelVariables if v.causality == "output"
                      and (v.type, v.valueReference) not in read]
            fmu = fit.system.components[inst].name
            fit.problems.append(
                f"{'; '.join(mapped) or system.where or system.path}: connectors "
                f"{_listed([f'{inst}.{r.connector}' for r in group])} "
                f"{'both' if len(group) == 2 else 'all'} read {first} of {fmu}"
                + (f" ({_listed(aliases)} {'is an alias' if len(aliases) == 1 else 'are aliases'}"
                   f" of it, valueReference {vr})" if aliases else "")
                + f": one output would stand for {len(group)}; map each connector to a "
                "variable of its own" + (f" (outputs of {fmu} no connector reads: "
                             f"{', '.join(unread[:5])}{' ...' if len(unread) > 5 else ''})"
                             if unread else ""))


def _port_rows(system, fit, entries, originals) -> dict:
    rows = {}
    for inst, conn, wanted in _used_connectors(system):
        md = fit.model_descriptions.get(inst)
        if md is None:
            continue
        key = f"{inst}.{conn}"
        entry = entries.get(key)
        name = entry.variable if entry else conn
        variables = {v.name: v for v in md.modelVariables}
        decl = system.declarations.get((inst, conn))
        expected = decl.unit if decl is not None else None
        original = originals.get(inst)
        if expected is None and original is not None:  # what the replaced FMU's place meant
            ov = next((v for v in original.modelVariables if v.name == conn), None)
            expected = unit_of_variable(ov) if ov is not None else None
        row = PortRow(inst, conn, name, expected_unit=expected)
        v = variables.get(name)
        if entry:
            where = entry.where
        elif decl is not None and decl.line and inst not in fit.fmus:
            where = f"{system.where or system.path}, line {decl.line}: connector {inst}.{conn}"
        else:
            where = f"{inst}.{conn}"
        if v is None:
            near = close_matches(name, variables) or (
                f" (its {wanted}s: " + ", ".join(
                    n for n, x in variables.items() if x.causality == wanted) + ")")
            row.problem = (f"{where}: {fit.system.components[inst].name} has no variable '{name}'"
                           + (" (map it in [ports])" if entry is None and inst in fit.fmus
                              else "") + near)
        else:
            row.causality, row.type = v.causality, v.type
            row.unit = unit_of_variable(v)
            fits = (v.causality in ("output", "calculatedParameter") if wanted == "output"
                    else v.causality in ("input", "parameter"))
            if not fits:
                row.problem = (f"{where}: {name} is {v.causality}, but the connections use "
                               f"{inst}.{conn} as an {wanted}"
                               + (": output to output is not allowed"
                                  if v.causality == "output" else ""))
            elif decl is not None and not _declaration_fits(decl, v):
                row.problem = (f"{where}: the SSD declares {inst}.{conn} as {decl.kind} "
                               f"{decl.type or ''}, but {fit.system.components[inst].name} has "
                               f"{name} as {v.causality} {v.type}".replace("  ", " "))
        if v is not None and not row.problem:
            try:
                row.conversion = _port_conversion(row, entry, v, md, system, originals.get(inst),
                                                  where)
            except RobocosimError as err:
                row.problem = str(err)
        if row.problem:
            fit.problems.append(row.problem)
        elif "declares" in row.conversion.note:  # the user overrides what the FMU says
            fit.notes.append(f"{inst}.{conn}: {row.conversion.note}")
        rows[(inst, conn)] = row
        if inst in fit.fmus or entry is not None or not row.conversion.identity:
            fit.rows.append(row)
    return rows


def _declaration_fits(decl, v) -> bool:
    """An SSD connector declaration agrees with the FMU variable behind it (kind, type)."""
    kinds = {"input": ("input",), "output": ("output",), "parameter": ("parameter",),
             "calculatedParameter": ("calculatedParameter",)}
    if decl.kind in kinds and v.causality not in kinds[decl.kind] and not (
            decl.kind == "parameter" and v.causality == "input"):
        return False
    vtype = "Real" if v.type in _REAL_TYPES else ("Integer" if v.type in _INT_TYPES
                                                   else v.type)
    return decl.type is None or decl.type == vtype


def _port_conversion(row, entry, v, md, system, original, where) -> Conversion:
    """variable -> connector (outputs) or connector -> variable (inputs)."""
    if v.type not in _REAL_TYPES:
        if entry is not None and (entry.unit or entry.factor is not None):
            raise RobocosimError(f"{where}: {v.name} is {v.type}; units and factors apply to "
                                 "Real variables only")
        return IDENTITY
    declared = unit_of_variable(v)
    if entry is not None and entry.factor is not None:
        row.stated = f"factor {entry.factor:g}, offset {entry.offset:g}"
        note = f"stated in {entry.where}"
        if declared is not None:
            note += (f"; it replaces the unit '{declared}' {md.modelName} declares for "
                     f"{v.name}" + _would_give(declared, md, row, system, original))
        to_connector = Conversion(entry.factor, entry.offset, note)
        row.unit = f"({row.stated})"
    else:
        defs = _fmu_units(md)
        ours = _ssd_units(system, original)
        if entry is not None and entry.unit is not None:  # stated by the user: a unit name
            defs = {**defs, **ours}  # means what it usually means
            row.stated = f"unit {entry.unit}"
            if entry.unit not in defs:
                raise RobocosimError(
                    f"{where}: unit '{entry.unit}' is defined nowhere (not in {v.name}'s FMU, "
                    "the SSD or robocosim's table): give factor/offset instead")
            row.unit = entry.unit
        if row.expected_unit is None:
            return IDENTITY  # the connector takes the variable's unit, whatever it is
        label = f"{where} ({v.name})"
        to_connector = conversion(row.unit, defs.get(row.unit) if row.unit else None,
                                  row.expected_unit, ours.get(row.expected_unit), label)
        if entry is not None and entry.unit is not None and declared is not None \
                and declared != entry.unit:
            to_connector = Conversion(
                to_connector.factor, to_connector.offset,
                "; ".join(n for n in (to_connector.note, (
                    f"[ports] states '{entry.unit}', but {md.modelName} declares "
                    f"'{declared}' for {v.name}"
                    + _would_give(declared, md, row, system, original))) if n))
    return to_connector if v.causality == "output" else to_connector.inverse()


def _would_give(declared, md, row, system, original) -> str:
    """What the FMU's own declared unit would have converted by, for a contradiction note."""
    try:
        c = conversion(declared, _fmu_units(md).get(declared), row.expected_unit,
                       _ssd_units(system, original).get(row.expected_unit), "")
    except RobocosimError:
        return ""
    return f" (which would convert by x {c.factor:.10g})" if not c.identity else ""


def _check_unused_entries(system, entries, rows, fit):
    declared = {(i, n) for i, n in system.declarations if i is not None}
    for key, e in entries.items():
        inst, _, conn = key.partition(".")
        if inst not in system.components or (inst, conn) in rows \
                or inst not in fit.model_descriptions:  # an unreadable FMU: one problem
            continue
        if (inst, conn) in declared:
            fit.problems.append(f"{e.where}: connector '{conn}' of '{inst}' is in no "
                                "connection, so the entry changes nothing")
        else:
            names = sorted({n for i, n, _ in _used_connectors(system) if i == inst})
            fit.problems.append(f"{e.where}: component '{inst}' has no connector '{conn}'"
                                + (close_matches(conn, names)
                                   or f" (its connectors: {', '.join(names)})"))


def _with_port_lines(problem: str, entries, rows) -> str:
    """Name the [ports] entry behind a variable a connection problem mentions."""
    for key, e in entries.items():
        inst = key.split(".", 1)[0]
        if re.search(rf"\b{re.escape(inst)}\.{re.escape(e.variable)}\b", problem):
            return f"{problem} (mapped by {e.where})"
    return problem


# -- connections ---------------------------------------------------------------------
def _fit_connection(c: Connection, rows, system, fit) -> Connection | None:
    start, end = c.start, c.end
    total = IDENTITY
    s_row = rows.get((start.element, start.connector)) if start.element else None
    e_row = rows.get((end.element, end.connector)) if end.element else None
    if (start.element and s_row is None) or (end.element and e_row is None):
        return None  # the component could not be read: its problem is listed
    if s_row is not None:
        if s_row.problem:
            return None
        start = Endpoint(start.element, s_row.variable)
        total = total.then(s_row.conversion)
    if e_row is not None and e_row.problem:
        return None
    units = system.connector_units
    s_unit = s_row.effective_unit if s_row else units.get((None, c.start.connector))
    e_unit = e_row.effective_unit if e_row else units.get((None, c.end.connector))
    ssd = system.where or system.path
    where = f"{ssd}, line {c.line}" if c.line else str(ssd)
    link = IDENTITY
    label = f"{where}: connection {c.start} -> {c.end}"
    if c.transformed:
        if s_unit != e_unit and s_unit is not None and e_unit is not None \
                and not c.suppress_unit_conversion:
            fit.problems.append(
                f"{label} has a LinearTransformation between connectors of different units "
                f"('{s_unit}', '{e_unit}'): give both connectors one unit, or set "
                "suppressUnitConversion=\"true\" to apply the transformation alone")
            return None
        link = Conversion(c.factor, c.offset, "LinearTransformation")
    elif not c.suppress_unit_conversion and s_unit != e_unit:
        stated = [r for r in (s_row, e_row) if r is not None and r.stated.startswith("factor")
                  and r.effective_unit is None]
        if (c.start.element is None and s_unit is None) or (c.end.element is None
                                                            and e_unit is None) or stated:
            pass  # a connector without a unit (a system one, or one [ports] scales) takes
            # the other side's
        elif s_unit is None or e_unit is None:
            # SSP 1.0 converts between two declared units only: the value passes as it is
            side, unit = (c.end, e_unit) if s_unit is None else (c.start, s_unit)
            other = c.start if s_unit is None else c.end
            text = (f"{label}: {side} is in '{unit}' and {other} has no unit: the value "
                    "passes unconverted (SSP 1.0)")
            if fit.strict_units:
                fit.problems.append(f"{text}; strict_units refuses it: declare the unit on "
                                    "both sides (the SSD connector, or [ports] unit = ...)")
                return None
            fit.warnings.append(f"{text}; strict_units = true (--strict-units) refuses it")
        else:
            s_defs, e_defs = (
                _fmu_units(fit.model_descriptions.get(r.instance))
                if r is not None and r.expected_unit is None and not r.stated
                else _ssd_units(system) for r in (s_row, e_row))
            try:
                link = conversion(s_unit, s_defs.get(s_unit) if s_unit else None, e_unit,
                                  e_defs.get(e_unit) if e_unit else None, label)
            except RobocosimError as err:
                fit.problems.append(str(err))
                return None
    total = total.then(link)
    if e_row is not None:
        end = Endpoint(end.element, e_row.variable)
        total = total.then(e_row.conversion)
    if not link.identity or link.note:
        fit.connection_conversions.append((c, link))
    if link.note:
        fit.notes.append(f"{label}: {link.note}")
    return Connection(start, end, total.factor, total.offset, c.line, c.transformed,
                      c.suppress_unit_conversion)


# -- values: parameter bindings and start values -------------------------------------
def typed_value(vtype: str, value, where: str):
    """`value` as the declared type `vtype` needs it, or an error naming `where`.

    A :class:`CommandLineValue` (text from ``--set``) is parsed against the type;
    a TOML/SSV value must already have it: ``True`` is no Real, ``1.5`` no Integer.
    """
    text = value if isinstance(value, CommandLineValue) else None
    if vtype in _REAL_TYPES:
        if text is not None:
            if not is_decimal(text):  # float() also takes 1_0 and other digits
                raise RobocosimError(f"{where} is {vtype}: '{text}' is not a number")
            try:
                value = decimal_value(text)
            except ValueError as err:
                raise RobocosimError(f"{where} is {vtype}: {err}") from None
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RobocosimError(f"{where} is {vtype}: got {value!r}")
        if not math.isfinite(value):
            raise RobocosimError(f"{where} is {vtype}: {value} is not finite")
        return float(value)
    if vtype in _INT_TYPES or vtype == "Enumeration":
        if text is not None:
            if not re.fullmatch(r"[+-]?\d+", text.strip(), re.ASCII):
                raise RobocosimError(f"{where} is {vtype}: '{text}' is not a whole number")
            value = int(text)
        elif isinstance(value, bool) or not isinstance(value, int):
            raise RobocosimError(f"{where} is {vtype}: got {value!r}, expected a whole number")
        low, high = _INT_RANGES.get(vtype, _INT_RANGES["Integer"])
        if not low <= value <= high:  # ctypes would wrap it round silently
            raise RobocosimError(f"{where} is {vtype}: {value} is outside {low} .. {high}")
        return value
    if vtype == "Boolean":
        if text is not None:
            word = text.strip().lower()
            if word not in ("true", "false", "1", "0"):
                raise RobocosimError(f"{where} is Boolean: '{text}' is not true or false")
            return word in ("true", "1")
        if not isinstance(value, bool):
            raise RobocosimError(f"{where} is Boolean: got {value!r}, expected true or false")
        return value
    if vtype == "String":
        if text is not None:
            return str(text)
        if not isinstance(value, str):
            raise RobocosimError(f"{where} is String: got {value!r}")
        return value
    raise RobocosimError(f"{where}: a {vtype} variable cannot be set")


def _settable(v) -> bool:
    return v.causality in ("parameter", "input") or v.initial in ("exact", "approx")


def connected_system_connectors(system: SystemStructure) -> tuple[set, set]:
    """(system connectors that drive a connection, system connectors a connection feeds)."""
    drives = {c.start.connector for c in system.connections if c.start.element is None}
    fed = {c.end.connector for c in system.connections if c.end.element is None}
    return drives, fed


def _system_targets(system: SystemStructure) -> dict:
    """system parameter/input connector -> declared type."""
    out = {}
    for name, kind in system.connectors.items():
        if kind in ("parameter", "input"):
            decl = system.declarations.get((None, name))
            out[name] = decl.type if decl is not None and decl.type else "Real"
    return out


def _fit_value(key, value, unit, system, fit, variables, where, rows=None, own_units=None):
    """(key, typed value) of one start value or binding, or a problem (None)."""
    targets = _system_targets(system)
    through = None
    try:
        if key in targets:
            if key not in connected_system_connectors(fit.original or system)[0]:
                raise RobocosimError(f"{where}: system connector {key} is connected to "
                                     "nothing, so the value would go nowhere")
            typed = typed_value(targets[key], value, where)
            target_unit = system.connector_units.get((None, key))
            defs = t_defs = _ssd_units(system)
        else:
            inst, dot, var = key.partition(".")
            if not dot or inst not in variables:
                raise RobocosimError(
                    f"{where}: expected instance.variable (instances: {', '.join(variables)}) "
                    f"or a system connector ({', '.join(targets) or 'none'})")
            row = (rows or {}).get((inst, var))
            through = None
            if row is not None and row.variable != var:  # a [ports]-renamed connector
                var, through = row.variable, row
            v = variables[inst].get(var)
            if v is None:
                raise RobocosimError(f"{where}: {inst} has no variable '{var}'"
                                     + close_matches(var, variables[inst]))
            if not _settable(v):
                raise RobocosimError(f"{where}: {inst}.{var} is {v.causality} and cannot be "
                                     "set")
            typed = typed_value(v.type, value, f"{where} ({inst}.{var})")
            key = f"{inst}.{var}"
            target_unit = unit_of_variable(v)
            defs, t_defs = _ssd_units(system), _fmu_units(fit.model_descriptions.get(inst))
        if through is not None and isinstance(typed, float) and through.causality == "input":
            # a value in the connector's unit, as [ports] maps it onto the variable
            typed = through.conversion.factor * typed + through.conversion.offset
        if unit is not None and isinstance(typed, float):
            for name, u in (own_units or {}).items():  # the parameter set's own ssv:Units
                if name in system.units and not system.units[name].same_definition(u):
                    raise RobocosimError(f"{where}: unit '{name}' is defined as "
                                         f"{u.base_unit()} here and as "
                                         f"{system.units[name].base_unit()} in the SSD")
            defs = {**defs, **(own_units or {})}
            c = conversion(unit, defs.get(unit), target_unit, t_defs.get(target_unit)
                           if target_unit else None, where)
            typed = c.factor * typed + c.offset
        return key, typed
    except RobocosimError as err:
        fit.problems.append(str(err))
        return None


def _fit_parameter_values(system, fit, rows, variables):
    for p in system.parameter_values:
        value = p.value
        got = _fit_value(p.target, value, p.unit, system, fit, variables,
                         f"{p.where}: parameter '{p.target}'", rows, p.units)
        if got is not None:
            if got[0] in fit.binding_values and fit.binding_values[got[0]] != got[1]:
                fit.problems.append(f"{p.where}: parameter '{p.target}' = {got[1]!r}, but "
                                    f"another binding sets it to {fit.binding_values[got[0]]!r}")
            fit.binding_values[got[0]] = got[1]


def _conflicts(values: dict, system, what: str) -> list[str]:
    """Two names of one layer (the SSD's bindings, or the scenario's start values) that set
    one FMU variable to different values: which would win is not the user's to guess."""
    targets = {}
    for key, value in values.items():
        ends = [f"{c.end.element}.{c.end.connector}" for c in system.connections
                if c.start.element is None and c.start.connector == key] or [key]
        for end in ends:
            targets.setdefault(end, []).append((key, value))
    return [f"{what} {' and '.join(repr(k) for k, _ in kv)} both set {end}, to "
            f"{' and '.join(repr(v) for _, v in kv)}"
            for end, kv in targets.items()
            if len(kv) > 1 and len({repr(v) for _, v in kv}) > 1]


def _typed_start_values(sc, system, fit, variables) -> dict:
    out = {}
    for key, value in sc.start_values.items():
        if isinstance(value, CommandLineValue):
            where = f"--set {key}: start value '{key}'"
        elif getattr(sc, "path", None):
            where = f"{sc.path}{sc.lines.get('start_values.' + key, '')}: start value '{key}'"
        else:
            where = f"start value '{key}'"
        got = _fit_value(key, value, None, system, fit, variables, where, fit.rows_by_port)
        if got is not None:
            out[got[0]] = got[1]
    fit.problems += _conflicts(out, system, "start values")
    fit.notes += _alias_notes({**fit.binding_values, **out}, fit)
    return out


def _alias_notes(values: dict, fit) -> list[str]:
    """A variable set by name whose value reference another variable shares: FMI makes
    them one (aliases), so setting one sets both; say which."""
    notes = []
    for key in values:
        inst, dot, var = key.partition(".")
        md = fit.model_descriptions.get(inst)
        if not dot or md is None:
            continue
        v = next((x for x in md.modelVariables if x.name == var), None)
        if v is None:
            continue
        twins = [x.name for x in md.modelVariables if x.name != var
                 and x.valueReference == v.valueReference and x.type == v.type]
        if twins:
            notes.append(f"{key} shares valueReference {v.valueReference} with "
                         f"{', '.join(twins)}: setting it sets them too (FMI aliases)")
    return notes


# -- capabilities --------------------------------------------------------------------
def _check_instantiation(md, path, inst, replace, fit):
    if md.coSimulation.canBeInstantiatedOnlyOncePerProcess:
        twins = [i for i in replace if fit.system.components.get(i) == path]
        if len(twins) > 1:
            fit.problems.append(f"{path.name} can be instantiated only once per process, but "
                                f"instances {', '.join(twins)} use it")


#: what a scenario's algorithm and options need of every FMU, the one table `check` shows and
#: `run` refuses by: (flag, does the scenario need it, what the scenario asks for)
NEEDS = (
    ("canGetAndSetFMUstate", lambda sc: getattr(sc, "step_rejection", False),
     "the scenario asks for step rejection and retry with a smaller step"),
    ("canHandleVariableCommunicationStepSize", lambda sc: getattr(sc, "step_rejection", False),
     "the scenario asks for step rejection and retry with a smaller step"),
    ("canGetAndSetFMUstate", lambda sc: getattr(sc, "algorithm", "") == "implicit",
     "algorithm 'implicit' repeats each step from saved FMU states; use jacobi or "
     "gauss-seidel"),
    ("canHandleVariableCommunicationStepSize", lambda sc: getattr(sc, "algorithm", "") == "ecco",
     "algorithm 'ecco' varies the communication step (FMI 2.0 4.3.1: an FMU that cannot "
     "handle it steps at its fixed step only); use jacobi or gauss-seidel"),
)


def capability_rows(md, scenario, any_interpolates=True):
    """(flag, value, what it is used for, problem or None, note or None) for one FMU.

    Step rejection needs every FMU's state; input derivatives go to the FMUs that can
    interpolate (the others get held values), so they are refused only when none can.
    """
    cs = md.coSimulation
    rows = []
    wants_derivatives = getattr(scenario, "coupling", "zoh") == "input-derivatives"
    for flag, use in FLAG_USES.items():
        value = getattr(cs, flag, None)
        problem = note = None
        for needed, needs, asked in NEEDS:
            if needed == flag and not value and needs(scenario):
                problem = f"{cs.modelIdentifier}: {flag} is false, but {asked}"
        if flag == "canInterpolateInputs" and wants_derivatives and not value:
            if any_interpolates:
                note = "gets its inputs held (zero-order hold)"
            else:
                problem = (f"{cs.modelIdentifier}: {flag} is false (no FMU of the system can "
                           f"interpolate inputs), but the scenario asks for {use}")
        rows.append((flag, value, use, problem, note))
    return rows


def check_capabilities(scenario, model_descriptions: dict) -> list[str]:
    """Problems with what the scenario asks of the FMUs' capability flags."""
    any_interp = any(md.coSimulation.canInterpolateInputs for md in model_descriptions.values())
    return [row[3] for md in model_descriptions.values()
            for row in capability_rows(md, scenario, any_interp) if row[3]]


# -- the report ----------------------------------------------------------------------
def _conv_text(c: Conversion) -> str:
    if c.identity:
        return "-"
    return f"x {c.factor:.10g}" + (f" + {c.offset:.10g}" if c.offset else "")


def compatibility_report(scenario, system: SystemStructure, fit: Fit) -> tuple[str, list[str]]:
    """The text `robocosim check` prints, and every problem found (the ones `run` refuses)."""
    problems = list(fit.problems)
    lines = [f"scenario {getattr(scenario, 'path', None) or getattr(scenario, 'name', '')}: "
             f"system {system.path}"]
    mds = fit.model_descriptions
    any_interp = any(md.coSimulation.canInterpolateInputs for md in mds.values())
    for inst, path in fit.system.components.items():
        md = mds.get(inst)
        if md is None:
            lines.append(f"{inst}: {path}: not readable (see the problems)")
            continue
        platforms = sorted({p.split("/")[1] for p in _names(path)
                            if p.startswith("binaries/") and p.count("/") >= 2})
        tag = " (replaced)" if inst in fit.fmus else ""
        lines.append(f"{inst}{tag}: {path.name}, FMI {md.fmiVersion} "
                     f"{'co-simulation' if md.coSimulation else 'model exchange only'}, "
                     f"platforms {', '.join(platforms) or 'none'}")
        for flag, value, use, problem, note in capability_rows(md, scenario, any_interp):
            lines.append(f"    {flag:<40} {str(value):<6} {use}"
                         + (f"  <-- {problem}" if problem else "")
                         + (f"  (note: {note})" if note else ""))
    if fit.rows:
        lines.append("ports (replaced components, [ports] entries, converted units):")
        lines.append(f"    {'connector':<14} {'variable':<12} {'causality':<10} {'type':<7} "
                     f"{'unit':<8} {'expects':<8} conversion")
        for r in fit.rows:
            lines.append(f"    {r.instance + '.' + r.connector:<14} {r.variable or '':<12} "
                         f"{r.causality or 'MISSING':<10} {r.type or '':<7} {r.unit or '':<8} "
                         f"{r.expected_unit or '':<8} {_conv_text(r.conversion)}"
                         + (f"  ({r.conversion.note})" if r.conversion.note else "")
                         + (f"  <-- {r.problem}" if r.problem else ""))
    if fit.connection_conversions:
        lines.append("connections with a transformation or unit conversion:")
        for c, link in fit.connection_conversions:
            lines.append(f"    {str(c.start) + ' -> ' + str(c.end):<28} {_conv_text(link)}"
                         + (f"  ({link.note})" if link.note else ""))
    if fit.binding_values:
        lines.append("parameter bindings (start values from the SSD):")
        lines += [f"    {k} = {v!r}" for k, v in fit.binding_values.items()]
    for n in fit.notes:
        lines.append(f"note: {n}")
    for w in fit.warnings:
        lines.append(f"warning: {w}")
    for p in problems:
        lines.append(f"problem: {p}")
    lines.append(f"{len(problems)} problem(s)")
    return "\n".join(lines), problems


def _names(path):
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            return z.namelist()
    except (OSError, zipfile.BadZipFile):
        return []
