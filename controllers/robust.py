"""Robust terms of eqs. (27), (28), (31), (44), (45), on 2-vectors of floats.

Forms (NOTES.md):
- ``"discontinuous"``: delta s / |s| as printed (zero at s = 0); chatters.
- ``"boundary"`` (default): delta s / (|s| + eps), a boundary layer of width eps.
- ``"eq31"``: delta s |s|^nu / (|s|^(1+nu) + eps^(1+nu)), the smooth form of
  eq. (31) with the sign of eqs. (27) and (44) (eq. 31 as printed, with a
  leading minus and mu = delta e_i, reads like a typo).
The current-loop terms (28), (45) are the negatives of these in e_i.
"""

from __future__ import annotations

import math

FORMS = ("discontinuous", "boundary", "eq31")


def robust_term(s1: float, s2: float, delta: float, eps: float, form: str = "boundary",
                nu: float = 0.0) -> tuple[float, float]:
    norm = math.hypot(s1, s2)
    if form == "boundary":
        k = delta / (norm + eps)
    elif form == "discontinuous":
        k = delta / norm if norm > 0.0 else 0.0
    elif form == "eq31":
        p = norm**nu
        k = delta * p / (norm * p + eps ** (1.0 + nu))
    else:
        raise ValueError(f"robust form {form!r} is not one of {', '.join(FORMS)}")
    return k * s1, k * s2
