"""What a controller declares it needs from the plant (its ``PLANT``: the arm's link
lengths, for the paper's laws), found for one run, or the run refused naming what is
missing.

Each quantity comes from the scenario's ``[plant]`` table when it names one, else from
the need's declared default source (``arm.l1``, ``arm.l2``), else from the numbers the
scenario states in ``[initial_state] link_lengths``. A source is a number [the need's
unit], a system parameter connector, or an FMU parameter ``instance.variable``: its value
as this run sets it (a start value, an SSD binding, a system parameter that drives it) or
else the model description's start, converted from the variable's declared unit.
"""

from __future__ import annotations

import math

from ..common.errors import ScenarioError
from ..core.units import conversion, known_units, unit_of_variable, units_of


def _value_of(key: str, fit, bus):
    """(value, unit, how) of FMU parameter or system connector `key`, or None."""
    given = {**fit.binding_values, **fit.start_values}
    targets = bus.parameter_targets
    if key in targets:  # a system parameter connector
        unit = fit.system.connector_units.get((None, key))
        if key in given:
            return float(given[key]), unit, f"{key} = {float(given[key]):g} as set"
        inst, var, f, o = targets[key][0]
        found = _value_of(f"{inst}.{var}", fit, bus)
        if found is None or f == 0:
            return None
        return (found[0] - o) / f, unit, f"{key} = {(found[0] - o) / f:g} (from {found[2]})"
    inst, dot, var = key.partition(".")
    md = fit.model_descriptions.get(inst)
    if not dot or md is None:
        return None
    variable = next((v for v in md.modelVariables if v.name == var
                     and v.causality in ("parameter", "calculatedParameter")), None)
    if variable is None:
        return None
    unit = unit_of_variable(variable)
    if key in given:
        return float(given[key]), unit, f"{key} = {float(given[key]):g} as set"
    via = [c for c, ts in targets.items() if any(i == inst and v == var for i, v, _, _ in ts)]
    if via and via[0] in given:
        f, o = next((f, o) for i, v, f, o in targets[via[0]] if i == inst and v == var)
        value = float(given[via[0]]) * f + o
        return value, unit, f"{key} = {value:g} from {via[0]}"
    if variable.start is None:
        return None
    file = fit.system.components.get(inst)
    return float(variable.start), unit, (f"{key} = {float(variable.start):g} "
                                         f"({getattr(file, 'name', inst)}'s default)")


def _missing(key: str, fit) -> str:
    inst, dot, var = key.partition(".")
    if key in fit.system.connectors:
        return f"system connector '{key}' is not a parameter"
    md = fit.model_descriptions.get(inst) if dot else None
    if md is None:
        return (f"'{key}' is neither a system parameter connector nor a parameter of a "
                f"component (components: {', '.join(fit.model_descriptions) or 'none'})")
    params = [v.name for v in md.modelVariables if v.causality == "parameter"]
    return (f"component '{inst}' has no parameter '{var}' (its parameters: "
            f"{', '.join(params[:12]) or 'none'}{' ...' if len(params) > 12 else ''})")


def resolve_plant(needs: dict, scenario, fit, bus, who: str) -> tuple[dict, dict]:
    """(name -> tuple of floats in the need's unit, name -> how each was found) for every
    need of `needs` (a controller's PLANT); ScenarioError naming `who`, the need and the
    source otherwise."""
    where = f"{scenario.path or 'scenario'}: {who}"
    values, how = {}, {}
    for name, need in needs.items():
        sources = scenario.plant.get(name)
        fallback = None
        if sources is None:
            sources = list(need.default)
            if name == "link_lengths" and scenario.link_lengths_given:
                fallback = list(scenario.link_lengths)  # the numbers the scenario states
        if len(sources) != need.size:
            raise ScenarioError(f"{where} needs {name} ({need.doc}): [plant] {name} has "
                                f"{len(sources)} item(s), not {need.size}")
        found, said = [], []
        for source in sources:
            if not isinstance(source, str):
                found.append(float(source))
                said.append(f"{float(source):g} {need.unit} as stated")
                continue
            got = _value_of(source, fit, bus)
            placeholder = ", ".join(['"INSTANCE.PARAMETER"'] * need.size)
            if got is None:
                if fallback is not None:
                    found, said = [float(v) for v in fallback], [
                        f"[initial_state] link_lengths = {list(fallback)}"]
                    break
                raise ScenarioError(
                    f"{where} needs {name} ({need.doc}) from {source}: "
                    f"{_missing(source, fit)}; say where it comes from: [plant] {name} = "
                    f"[{placeholder}] (or numbers [{need.unit}])")
            value, unit, text = got
            if unit is not None and unit != need.unit:
                inst = source.partition(".")[0]
                md = fit.model_descriptions.get(inst)
                table = {**known_units(), **(units_of(md) if md is not None else {})}
                conv = conversion(unit, table.get(unit), need.unit, known_units()[need.unit],
                                  f"{where}: {name} from {source}")
                value = conv.factor * value + conv.offset
                text += f" {unit} = {value:g} {need.unit}"
            found.append(value)
            said.append(text)
        if not all(math.isfinite(v) for v in found):
            raise ScenarioError(f"{where} needs {name} ({need.doc}): {', '.join(said)} is not "
                                "finite")
        if need.positive and not all(v > 0 for v in found):
            raise ScenarioError(f"{where} needs {name} ({need.doc}) > 0: {', '.join(said)}")
        values[name], how[name] = tuple(found), ", ".join(said)
    return values, how
