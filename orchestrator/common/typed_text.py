"""Numbers as a user types them on the command line: ASCII decimals only.

Python's ``float()`` and ``int()`` also take ``1_0`` (as 10) and digits of other
scripts; a command-line value that reads as another number than the user sees is
a silent wrong answer, so the options and ``--set``/``--param`` values use these.
"""

from __future__ import annotations

import argparse
import re

DECIMAL = re.compile(r"[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf|infinity|nan)",
                     re.IGNORECASE | re.ASCII)
WHOLE = re.compile(r"[+-]?\d+", re.ASCII)


def is_decimal(text: str) -> bool:
    return DECIMAL.fullmatch(text.strip()) is not None


def decimal_value(text: str) -> float:
    """float(text) of a decimal (is_decimal), refused when it underflows: 1e-400 would
    read as 0.0, another number than the one typed."""
    value = float(text)
    mantissa = re.split(r"[eE]", text.strip())[0]
    if value == 0.0 and re.search(r"[1-9]", mantissa):
        raise ValueError(f"{text.strip()} is too small for a double: it would be 0.0")
    return value


def option_float(text: str) -> float:
    """argparse type of a float option: the value checked as typed."""
    if not is_decimal(text):
        raise argparse.ArgumentTypeError(f"invalid number: {text!r}")
    try:
        return decimal_value(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def option_int(text: str) -> int:
    if WHOLE.fullmatch(text.strip()) is None:
        raise argparse.ArgumentTypeError(f"invalid whole number: {text!r}")
    return int(text)
