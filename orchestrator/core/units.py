"""Unit conversion from FMI/SSP unit definitions (BaseUnit exponents, factor, offset).

A value v in unit U is factor_U * v + offset_U in SI (FMI 2.0, section 2.2.2).
Two units convert into each other when their base-unit exponents agree, the
``rad`` exponent aside: FMI treats ``rad`` as a pseudo-unit (a vendor's
``rpm`` is often ``s="-1" factor="0.1047..."`` with no ``rad``), so units that
differ only there convert, and the conversion says so.

Never a conversion by 1 on a guess: equal names pass; a side without a unit or
with a unit nobody defines is refused unless the user states the conversion.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from ..common.errors import ScenarioError

EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_RAD = EXPONENTS.index("rad")


@dataclass(frozen=True)
class Unit:
    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0

    def base_unit(self) -> str:
        """The BaseUnit as FMI writes it: `kg=1 m=2 s=-3 A=-1`, then factor and offset."""
        parts = [f"{e}={x}" for e, x in zip(EXPONENTS, self.exponents) if x]
        if self.factor != 1.0:
            parts.append(f"factor={self.factor:.17g}")
        if self.offset:
            parts.append(f"offset={self.offset:.17g}")
        return " ".join(parts) or "dimensionless"

    def same_definition(self, other: Unit) -> bool:
        return (self.exponents, self.factor, self.offset) == (other.exponents, other.factor,
                                                              other.offset)


@dataclass(frozen=True)
class Conversion:
    """value_in_target = factor * value_in_source + offset; `note` says what was assumed."""

    factor: float = 1.0
    offset: float = 0.0
    note: str = ""

    @property
    def identity(self) -> bool:
        return self.factor == 1.0 and self.offset == 0.0

    def then(self, other: Conversion) -> Conversion:
        """This conversion followed by `other`."""
        notes = "; ".join(n for n in (self.note, other.note) if n)
        return Conversion(other.factor * self.factor, other.factor * self.offset + other.offset,
                          notes)

    def inverse(self) -> Conversion:
        return Conversion(1.0 / self.factor, -self.offset / self.factor, self.note)


IDENTITY = Conversion()


def _unit_from(name, base) -> Unit:
    if base is None:
        return Unit(name, (0,) * len(EXPONENTS))
    return Unit(name, tuple(int(getattr(base, e, 0) or 0) for e in EXPONENTS),
                float(base.factor if base.factor is not None else 1.0),
                float(base.offset if base.offset is not None else 0.0))


def units_of(model_description) -> dict[str, Unit]:
    """The unit definitions of an fmpy ModelDescription."""
    return {u.name: _unit_from(u.name, u.baseUnit) for u in model_description.unitDefinitions}


def unit_of_variable(variable) -> str | None:
    """A variable's unit name: its own, or its declared type's (FMI 2.0)."""
    unit = getattr(variable, "unit", None)
    if unit is None and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit


#: common units beyond those robocosim's FMUs declare: (exponents, factor, offset)
COMMON_UNITS = {
    "mA": ({"A": 1}, 1e-3), "kA": ({"A": 1}, 1e3),
    "mV": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1e-3),
    "kV": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1e3),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0), "kW": ({"kg": 1, "m": 2, "s": -3}, 1e3),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0), "mN.m": ({"kg": 1, "m": 2, "s": -2}, 1e-3),
    "deg": ({"rad": 1}, math.pi / 180), "deg/s": ({"rad": 1, "s": -1}, math.pi / 180),
    "rpm": ({"rad": 1, "s": -1}, 2 * math.pi / 60), "1/s": ({"s": -1}, 1.0),
    "mm": ({"m": 1}, 1e-3), "cm": ({"m": 1}, 1e-2), "km": ({"m": 1}, 1e3),
    "ms": ({"s": 1}, 1e-3), "min": ({"s": 1}, 60.0), "h": ({"s": 1}, 3600.0),
    "g": ({"kg": 1}, 1e-3), "mH": ({"kg": 1, "m": 2, "s": -2, "A": -2}, 1e-3),
    "mOhm": ({"kg": 1, "m": 2, "s": -3, "A": -2}, 1e-3),
    "K": ({"K": 1}, 1.0), "degC": ({"K": 1}, 1.0, 273.15),
}


def known_units() -> dict[str, Unit]:
    """Units robocosim knows by name: those its FMUs declare (fmus/units.py) and
    :data:`COMMON_UNITS`. A unit an FMU or SSD defines itself takes precedence.
    A new dict each call (the Units are frozen), made from one table built once."""
    return dict(_known_units())


@functools.lru_cache(maxsize=1)
def _known_units() -> dict[str, Unit]:
    from robocosim.fmus.units import UNITS

    out = {name: Unit(name, tuple(int(exp.get(e, 0)) for e in EXPONENTS))
           for name, exp in UNITS.items()}
    for name, (exp, factor, *offset) in COMMON_UNITS.items():
        out[name] = Unit(name, tuple(int(exp.get(e, 0)) for e in EXPONENTS), float(factor),
                         float(offset[0]) if offset else 0.0)
    return out


def _dimension(u: Unit) -> tuple[int, ...]:
    return u.exponents[:_RAD] + u.exponents[_RAD + 1:]


def conversion(source_name: str | None, source: Unit | None, target_name: str | None,
               target: Unit | None, where: str) -> Conversion:
    """The conversion from a value in `source_name` to one in `target_name`, or a
    ScenarioError naming `where`, both units and (when they differ) both BaseUnits.

    `source`/`target` are the definitions found for the names (None: none found).
    """
    if source_name == target_name:
        if source is not None and target is not None and not source.same_definition(target):
            raise ScenarioError(
                f"{where}: unit '{source_name}' is defined differently on the two sides "
                f"({source.base_unit()} against {target.base_unit()})")
        return IDENTITY
    if source_name is None or target_name is None:
        raise ScenarioError(
            f"{where}: one side has no unit while the other is in "
            f"'{source_name or target_name}': state the unit or the conversion (in [ports]: "
            "unit = \"...\" or factor/offset)")
    for name, unit in ((source_name, source), (target_name, target)):
        if unit is None:
            raise ScenarioError(
                f"{where}: unit '{name}' has no definition on its side (an FMU's units are "
                "those of its own UnitDefinitions; an SSD's those of ssd:Units or robocosim's "
                f"table), so '{source_name}' -> '{target_name}' cannot be converted: state "
                "the conversion (in [ports]: unit = \"...\" or factor/offset)")
    if _dimension(source) != _dimension(target):
        raise ScenarioError(
            f"{where}: unit '{source_name}' ({source.base_unit()}) cannot be converted to "
            f"'{target_name}' ({target.base_unit()}): different dimensions")
    note = ""
    if source.exponents[_RAD] != target.exponents[_RAD]:
        note = (f"'{source_name}' and '{target_name}' differ only in the rad exponent "
                "(rad is a pseudo-unit in FMI): converted")
    # SI = f_s v_s + o_s = f_t v_t + o_t
    return Conversion(source.factor / target.factor, (source.offset - target.offset)
                      / target.factor, note)
