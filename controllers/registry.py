"""Controllers by name, as scenario files name them."""

from __future__ import annotations

from .laws import JointSpaceVoltageLaw, TaskSpaceVoltageLaw, TorqueLawOnMotors, TorqueTaskSpaceLaw

CONTROLLERS = {cls.name: cls for cls in (TorqueTaskSpaceLaw, TorqueLawOnMotors,
                                         JointSpaceVoltageLaw, TaskSpaceVoltageLaw)}


def make_controller(name: str, dt: float, params: dict | None = None):
    """The controller `name` with sample period dt [s] and its parameters."""
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}") from None
    return cls(dt, **(params or {}))
