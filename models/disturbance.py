"""External disturbance and un-modelled dynamics of eq. (49).

    Td(t) = [40 sin(2 pi t), 10]^T  N m
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def disturbance(t: float, scale: float = 1.0, enabled: bool = True) -> tuple[float, float]:
    """Td(t) [N m] of eq. (49), times `scale`; zero when not `enabled`."""
    if not enabled:
        return (0.0, 0.0)
    return (scale * 40.0 * math.sin(TWO_PI * t), scale * 10.0)
