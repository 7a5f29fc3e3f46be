"""``robocosim reproduce``: placeholder until issue 4 lands."""

from __future__ import annotations

from .errors import RobocosimError


def reproduce(output_dir) -> int:
    raise RobocosimError("reproduce is not available yet")
