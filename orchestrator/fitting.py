"""Fitting another FMU into a system by configuration alone (a vendor's FMU).

A scenario may replace a component's FMU (``[replace] motor = "VendorMotor.fmu"``)
and map the SSD's connector names to the new FMU's variables
(``[ports] "motor.u1" = "V_a1"``). Units the new FMU declares are converted
to the units the SSD's connectors declare, from both sides' unit definitions
(factor and offset of the BaseUnit); a unit that cannot be converted is an
error naming both. :func:`compatibility_report` says, before anything runs,
what was found, what is converted, and what the FMU's capability flags allow.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

from .errors import RobocosimError, ScenarioError
from .fmu_check import check_fmu
from .slave import close_matches
from .system import Connection, Endpoint, SystemStructure
from .units import conversion, known_units, units_of

#: capability flag -> what robocosim needs it for
FLAG_USES = {
    "canGetAndSetFMUstate": "step rejection and retry (step_rejection = true)",
    "canInterpolateInputs": "coupling = \"input-derivatives\"",
    "canHandleVariableCommunicationStepSize": "retrying a rejected step with a smaller step",
    "canBeInstantiatedOnlyOncePerProcess": "(if true) a second instance in one process, "
                                           "parallel runs in one worker",
    "needsExecutionTool": "(if true) a tool the FMU calls must be installed",
}


@dataclass
class PortRow:
    instance: str
    connector: str
    variable: str | None
    causality: str | None = None
    type: str | None = None
    unit: str | None = None
    expected_unit: str | None = None
    factor: float = 1.0
    offset: float = 0.0
    problem: str | None = None


@dataclass
class Fit:
    system: SystemStructure
    rows: list[PortRow] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    fmus: dict = field(default_factory=dict)  # instance -> model description


def _expected_units(original: Path | None):
    """The units the SSD's connectors mean: SI names, and the original FMU's definitions."""
    table = known_units()
    if original is not None and original.exists():
        try:
            table.update(units_of(check_fmu(original)))
        except RobocosimError:
            pass
    return table


def fit_system(system: SystemStructure, replace: dict, ports: dict) -> Fit:
    """The system with replaced components, renamed ports and unit conversions.

    `replace` maps instances to FMU paths (absolute, or relative to the working folder).
    """
    new = copy.copy(system)
    new.components = dict(system.components)
    fit = Fit(system=new)
    for inst in list(replace) + [k.split(".", 1)[0] for k in ports]:
        if inst not in system.components:
            raise ScenarioError(f"[replace]/[ports]: no component '{inst}' in {system.path}"
                                + close_matches(inst, system.components))
    renamed = {}  # (instance, connector) -> (variable, factor_out, offset_out, md units ...)
    for inst, source in replace.items():
        original = system.components[inst]
        path = Path(source).resolve()
        md = check_fmu(path)
        new.components[inst] = path
        fit.fmus[inst] = md
        variables = {v.name: v for v in md.modelVariables}
        theirs, ours = units_of(md), _expected_units(original)
        original_causality = _causalities(original)
        starts = {(c.start.element, c.start.connector) for c in system.connections}
        used = starts | {(c.end.element, c.end.connector) for c in system.connections}
        for el, conn in sorted(x for x in used if x[0] == inst):
            name = ports.get(f"{inst}.{conn}", conn)
            row = PortRow(inst, conn, name, expected_unit=system.connector_units.get((el, conn)))
            v = variables.get(name)
            if v is None:
                wanted = original_causality.get(conn) or (
                    "output" if (el, conn) in starts else "input")
                near = close_matches(name, variables) or (
                    f" (its {wanted}s: " + ", ".join(
                        n for n, x in variables.items() if x.causality == wanted) + ")")
                row.problem = (f"{inst}.{conn}: {path.name} has no variable '{name}'"
                               + (" (map it in [ports])" if name == conn else "") + near)
            else:
                row.causality, row.type, row.unit = v.causality, v.type, v.unit
                try:
                    if v.causality == "output":
                        row.factor, row.offset = conversion(
                            theirs.get(v.unit), ours.get(row.expected_unit),
                            f"{inst}.{conn} -> {name}")
                    else:
                        row.factor, row.offset = conversion(
                            ours.get(row.expected_unit), theirs.get(v.unit),
                            f"{inst}.{conn} -> {name}")
                except ScenarioError as err:
                    row.problem = str(err)
            fit.rows.append(row)
            if row.problem:
                fit.problems.append(row.problem)
            renamed[(inst, conn)] = row
        _check_instantiation(md, path, inst, replace, fit)
    for key in ports:
        inst, _, conn = key.partition(".")
        if inst not in replace and (inst, conn) not in renamed:
            fit.problems.append(f"[ports] '{key}': the component is not replaced, or has no "
                                f"connection on '{conn}'")
    new.connections = [_convert(c, renamed) for c in system.connections]
    return fit


def _causalities(path: Path) -> dict:
    try:
        return {v.name: v.causality for v in check_fmu(path).modelVariables}
    except RobocosimError:
        return {}


def _check_instantiation(md, path, inst, replace, fit):
    if md.coSimulation.canBeInstantiatedOnlyOncePerProcess:
        twins = [i for i, s in replace.items() if (fit.system.components[i] == path)]
        if len(twins) > 1:
            fit.problems.append(f"{path.name} can be instantiated only once per process, but "
                                f"instances {', '.join(twins)} use it")


def _convert(c: Connection, renamed: dict) -> Connection:
    factor, offset = c.factor, c.offset
    start, end = c.start, c.end
    r = renamed.get((start.element, start.connector))
    if r is not None and r.variable:
        start = Endpoint(start.element, r.variable)
        # expected = f_r * vendor + o_r, then the connection's own transformation
        factor, offset = factor * r.factor, factor * r.offset + offset
    r = renamed.get((end.element, end.connector))
    if r is not None and r.variable:
        end = Endpoint(end.element, r.variable)
        factor, offset = r.factor * factor, r.factor * offset + r.offset
    return Connection(start, end, factor, offset)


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
        if flag in ("canGetAndSetFMUstate", "canHandleVariableCommunicationStepSize") \
                and getattr(scenario, "step_rejection", False) and not value:
            problem = (f"{cs.modelIdentifier}: {flag} is false, but the scenario asks for "
                       "step rejection and retry with a smaller step")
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


def compatibility_report(scenario, system: SystemStructure, fit: Fit) -> tuple[str, list[str]]:
    """The text `robocosim check` prints, and every problem found."""
    from fmpy import read_model_description

    problems = list(fit.problems)
    lines = [f"scenario {scenario.path or scenario.name}: system {system.path}"]
    mds = {}
    for inst, path in fit.system.components.items():
        try:
            mds[inst] = fit.fmus.get(inst) or read_model_description(str(path))
        except Exception as err:
            problems.append(f"{inst}: {path}: {err}")
    any_interp = any(md.coSimulation.canInterpolateInputs for md in mds.values())
    for inst, path in fit.system.components.items():
        md = mds.get(inst)
        if md is None:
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
            if problem:
                problems.append(problem)
    if fit.rows:
        lines.append("ports of replaced components:")
        lines.append(f"    {'connector':<14} {'variable':<12} {'causality':<10} {'type':<6} "
                     f"{'unit':<8} {'expects':<8} conversion")
        for r in fit.rows:
            conv = ("-" if (r.factor, r.offset) == (1.0, 0.0)
                    else f"x {r.factor:.10g}" + (f" + {r.offset:g}" if r.offset else ""))
            lines.append(f"    {r.instance + '.' + r.connector:<14} {r.variable or '':<12} "
                         f"{r.causality or 'MISSING':<10} {r.type or '':<6} {r.unit or '':<8} "
                         f"{r.expected_unit or '':<8} {conv}"
                         + (f"  <-- {r.problem}" if r.problem else ""))
    lines.append(f"{len(problems)} problem(s)")
    return "\n".join(lines), problems


def _names(path):
    import zipfile

    with zipfile.ZipFile(path) as z:
        return z.namelist()
