"""Unit conversion from FMI unit definitions (BaseUnit exponents, factor, offset).

A value v in unit U is factor_U * v + offset_U in SI. Two units convert into
each other when their base-unit exponents agree.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ScenarioError

EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0


def units_of(model_description) -> dict[str, Unit]:
    """The unit definitions of an fmpy ModelDescription."""
    out = {}
    for u in model_description.unitDefinitions:
        b = u.baseUnit
        if b is None:
            out[u.name] = Unit(u.name, (0,) * len(EXPONENTS))
        else:
            out[u.name] = Unit(u.name, tuple(int(getattr(b, e) or 0) for e in EXPONENTS),
                               float(b.factor if b.factor is not None else 1.0),
                               float(b.offset if b.offset is not None else 0.0))
    return out


def known_units() -> dict[str, Unit]:
    """SI units robocosim's own FMUs and SSDs use (fmus/units.py)."""
    from robocosim.fmus.units import UNITS

    return {name: Unit(name, tuple(int(exp.get(e, 0)) for e in EXPONENTS))
            for name, exp in UNITS.items()}


def conversion(source: Unit | None, target: Unit | None, where: str) -> tuple[float, float]:
    """(factor, offset) with value_in_target = factor * value_in_source + offset."""
    if source is None or target is None or source.name == target.name:
        return 1.0, 0.0
    if source.exponents != target.exponents:
        raise ScenarioError(f"{where}: unit '{source.name}' cannot be converted to "
                            f"'{target.name}' (different dimensions)")
    # SI = f_s v_s + o_s = f_t v_t + o_t
    return source.factor / target.factor, (source.offset - target.offset) / target.factor
