"""Declared types of the controllers' parameters: checks and command-line parsing.

Each law declares ``PARAMETERS``: name -> :class:`Spec` (kind, default, bounds,
choices). A value from a scenario (as TOML reads it) is checked with
:meth:`Spec.check`; a command-line text (``--set controller.NAME=TEXT``) is
parsed with :meth:`Spec.parse`, then checked. Nothing is coerced by guesswork:
``true`` is no number, ``1.5`` no integer, ``"maybe"`` no Boolean, and a
misspelt choice is refused with the choices and the closest one.

Kinds: ``float`` (an int is taken as a float; never a bool; finite unless
``allow_inf``, never NaN), ``int`` (never a bool or a float), ``bool``, ``choice``
(one of ``choices``, exactly), ``pair`` (two floats, finite).
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass

KINDS = ("float", "int", "bool", "choice", "pair")
TRUE_TEXTS, FALSE_TEXTS = ("true", "1"), ("false", "0")


@dataclass(frozen=True)
class Spec:
    """One parameter's declared type; `minimum` is inclusive unless `strict`."""

    kind: str
    default: object
    doc: str = ""
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    strict: bool = False
    allow_inf: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown parameter kind {self.kind!r}; known: {', '.join(KINDS)}")

    def expected(self) -> str:
        """What a value must be, in words (for messages and listings)."""
        bound = ""
        if self.minimum is not None:
            bound = f" {'>' if self.strict else '>='} {self.minimum:g}"
        if self.kind == "float":
            return ("a number" if self.allow_inf else "a finite number") + bound + (
                " (inf allowed)" if self.allow_inf else "")
        if self.kind == "int":
            return "an integer" + bound
        if self.kind == "bool":
            return "true or false"
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        return f"two finite numbers [a, b]{(', each' + bound) if bound else ''}"

    # -- values as a scenario file gives them ---------------------------------------------
    def check(self, name: str, value):
        """`value`, normalised (int -> float, list -> tuple); ValueError naming it otherwise."""
        def refuse(extra: str = ""):
            if isinstance(value, str) and self.kind != "choice":
                extra = " (a quoted string is no number or boolean: write it without quotes)"
            raise ValueError(f"{name} = {_show(value)}: expected {self.expected()}{extra}")

        if self.kind == "bool":
            if not isinstance(value, bool):
                refuse()
            return value
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                near = difflib.get_close_matches(str(value), self.choices, n=1, cutoff=0.5) \
                    if isinstance(value, str) else []
                refuse(f"; did you mean {near[0]!r}?" if near else "")
            return value
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                refuse()
            self._check_bound(value, refuse)
            return value
        if self.kind == "float":
            if isinstance(value, bool) or not isinstance(value, int | float):
                refuse()
            number = float(value)
            if math.isnan(number) or (math.isinf(number) and not self.allow_inf):
                refuse()
            self._check_bound(number, refuse)
            return number
        # pair
        if not isinstance(value, list | tuple) or len(value) != 2:
            refuse()
        numbers = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                refuse()
            self._check_bound(float(v), refuse)
            numbers.append(float(v))
        return tuple(numbers)

    def _check_bound(self, number, refuse) -> None:
        if self.minimum is None:
            return
        if number < self.minimum or (self.strict and number == self.minimum):
            refuse()

    # -- text as a command line gives it -------------------------------------------------
    def parse(self, name: str, text: str):
        """The value `text` means for this kind, checked; ValueError naming it otherwise."""
        raw = text.strip()

        def refuse():
            raise ValueError(f"{name} = {text!r}: expected {self.expected()}")

        if self.kind == "bool":
            if raw.lower() in TRUE_TEXTS:
                return True
            if raw.lower() in FALSE_TEXTS:
                return False
            raise ValueError(f"{name} = {text!r}: expected true or false (or 1 or 0)")
        if self.kind == "choice":
            return self.check(name, _unquoted(raw))
        if self.kind == "int":
            if not re.fullmatch(r"[+-]?\d+", raw.strip(), re.ASCII):  # int() takes 1_0
                refuse()
            value = int(raw, 10)
        elif self.kind == "float":
            value = _float(raw, refuse)
        else:  # pair: "a,b", "[a, b]" or "(a, b)"
            inner = raw[1:-1] if raw[:1] + raw[-1:] in ("[]", "()") else raw
            parts = [p.strip() for p in inner.split(",")]
            if len(parts) != 2:
                refuse()
            value = tuple(_float(p, refuse) for p in parts)
        try:
            return self.check(name, value)
        except ValueError:  # out of bounds: named with the text as typed
            refuse()


#: a number as a user types it: ASCII digits, a point, an exponent, or inf (float() would
#: also take 1_0 as 10 and digits of other scripts)
_DECIMAL = re.compile(r"[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf|infinity)",
                      re.IGNORECASE | re.ASCII)


def _float(text: str, refuse) -> float:
    if not _DECIMAL.fullmatch(text.strip()):
        refuse()
    value = float(text)
    if value == 0.0 and re.search(r"[1-9]", re.split(r"[eE]", text)[0]):
        refuse()  # 1e-400 underflows to 0.0: another number than the one typed
    return value


def _unquoted(text: str) -> str:
    """A choice may be typed bare (nominal) or as a TOML string ("nominal")."""
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "\"'":
        return text[1:-1]
    return text


def _show(value) -> str:
    """A value as the user wrote it in TOML (true, not True)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def Float(default: float, doc: str = "", *, minimum: float | None = None,
          strict: bool = False, allow_inf: bool = False) -> Spec:
    return Spec("float", default, doc, minimum=minimum, strict=strict, allow_inf=allow_inf)


def Int(default: int, doc: str = "", *, minimum: int | None = None,
        strict: bool = False) -> Spec:
    return Spec("int", default, doc, minimum=minimum, strict=strict)


def Bool(default: bool, doc: str = "") -> Spec:
    return Spec("bool", default, doc)


def Choice(default: str, choices: tuple[str, ...], doc: str = "") -> Spec:
    return Spec("choice", default, doc, choices=tuple(choices))


def Pair(default: tuple[float, float], doc: str = "", *, minimum: float | None = None,
         strict: bool = False) -> Spec:
    return Spec("pair", tuple(default), doc, minimum=minimum, strict=strict)


def check_parameters(controller: str, specs: dict[str, Spec], params: dict) -> dict:
    """Every parameter of `controller` (defaults filled in), each checked against its
    declared type; ValueError naming the controller, the parameter and the value."""
    unknown = sorted(set(params) - set(specs))
    if unknown:
        near = difflib.get_close_matches(unknown[0], list(specs), n=3, cutoff=0.5)
        raise ValueError(f"controller '{controller}' has no parameter(s) {', '.join(unknown)}"
                         + (f" (close: {', '.join(near)})" if near else "")
                         + f"; it takes: {', '.join(sorted(specs))}")
    checked = {}
    for name, spec in specs.items():
        value = params.get(name, spec.default)
        try:
            checked[name] = spec.check(name, value)
        except ValueError as err:
            raise ValueError(f"controller '{controller}' parameter {err}") from None
    return checked
