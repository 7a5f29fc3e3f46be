"""Does an FMU's code start its parameters where its model description says?

A copied FMU whose modelDescription.xml was edited (``L1`` start 0.025 -> 0.05) still
runs its code's 0.025: `robocosim info` would show one value and a run use another.
FMI 2.0 (section 2.2.7) and 3.0 (section 2.4.7) make a parameter's ``start`` the value
the FMU has until the master sets it (``initial = "exact"``), so, read back in
initialization mode before any value is set, every parameter must equal its declared
start. Compared: causality ``parameter`` (not ``calculatedParameter``: the FMU computes
those), scalar, of a type read by number (Real/Float64/Float32, the integer types,
Enumeration, Boolean), with a start. A float is compared with the double (or float32)
its declared text parses to, exactly; an integer or a Boolean exactly.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ..common.errors import FmuError

#: xs:double / xs:float as the FMI schemas type a Real start (no Python-only spellings
#: such as "1_0" or "infinity")
_XS_DOUBLE = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|[+-]?INF|NaN")
_XS_INTEGER = re.compile(r"[+-]?\d+")
_XS_BOOLEAN = {"true": True, "1": True, "false": False, "0": False}

#: FMI type -> the getter kind a slave reads it with (see Fmi2Slave.read_parameters)
GETTER = {"Real": "Real", "Float64": "Float64", "Float32": "Float32",
          "Integer": "Integer", "Enumeration": "Enumeration", "Boolean": "Boolean",
          **{t: t for t in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                            "UInt64")}}
_FLOATS = ("Real", "Float64", "Float32")


@dataclass(frozen=True)
class DeclaredStart:
    name: str
    type: str
    value_reference: int
    text: str  # the start attribute as written
    value: object  # what the text parses to: float, int or bool


def _parse(v, path) -> object:
    text = v.start.strip()
    if v.type in _FLOATS:
        if not _XS_DOUBLE.fullmatch(text):
            raise FmuError(f"{path}: parameter {v.name}: start '{v.start}' is not a Real "
                           "(xs:double) number")
        value = float(text.replace("INF", "inf"))
        if v.type == "Float32":
            import numpy as np

            value = float(np.float32(value))
        return value
    if v.type == "Boolean":
        if text not in _XS_BOOLEAN:
            raise FmuError(f"{path}: parameter {v.name}: start '{v.start}' is not a Boolean "
                           "(true, false, 1, 0)")
        return _XS_BOOLEAN[text]
    if not _XS_INTEGER.fullmatch(text):
        raise FmuError(f"{path}: parameter {v.name}: start '{v.start}' is not an integer "
                       f"({v.type})")
    return int(text)


def declared_parameter_starts(md, path, skip=()) -> list[DeclaredStart]:
    """The parameters of `md` to compare with the code, their starts parsed; `skip`:
    names already set by the master (their value is the master's, not the FMU's)."""
    found = []
    for v in md.modelVariables:
        if v.causality != "parameter" or v.start is None or v.type not in GETTER \
                or getattr(v, "dimensions", None) or v.name in skip:
            continue
        found.append(DeclaredStart(v.name, v.type, v.valueReference, v.start, _parse(v, path)))
    return found


def _same(declared: DeclaredStart, got) -> bool:
    if declared.type in _FLOATS:
        got = float(got)
        return got == declared.value or (math.isnan(got) and math.isnan(declared.value))
    if declared.type == "Boolean":
        return bool(got) == declared.value
    return int(got) == declared.value


def _shown(declared: DeclaredStart, got) -> str:
    if declared.type == "Boolean":
        return "true" if got else "false"
    return repr(float(got)) if declared.type in _FLOATS else str(int(got))


def check_parameter_starts(slave) -> None:
    """Raise FmuError naming every parameter of `slave` (in initialization mode, nothing
    set yet) whose value differs from its declared start: the file, the variable, both."""
    declared = declared_parameter_starts(slave.model_description, slave.path,
                                         skip=slave.values_set)
    groups: dict[str, list[DeclaredStart]] = {}
    for d in declared:
        groups.setdefault(GETTER[d.type], []).append(d)
    wrong = []
    for kind, group in groups.items():
        values = slave.read_parameters(kind, [d.value_reference for d in group])
        wrong += [f'{d.name} is declared start="{d.text}" but the code has {_shown(d, got)}'
                  for d, got in zip(group, values) if not _same(d, got)]
    if wrong:
        raise FmuError(f"{slave.path}: the FMU's model description and its code disagree "
                       f"(read back from instance '{slave.name}' before any value is set): "
                       + "; ".join(wrong) + "; a run would use the code's value: rebuild the "
                       "FMU or correct its modelDescription.xml")

