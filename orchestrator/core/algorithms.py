"""The master algorithms by name (libcosim's swappable `algorithm`): the execution picks
one by the scenario's `algorithm` and does not know how the stepping is ordered."""

from __future__ import annotations

from .algorithm import GaussSeidelAlgorithm, JacobiAlgorithm
from .energy import EccoAlgorithm
from .implicit import ImplicitAlgorithm

ALGORITHMS = {cls.name: cls for cls in (JacobiAlgorithm, GaussSeidelAlgorithm, EccoAlgorithm,
                                        ImplicitAlgorithm)}
