"""Discrete-time control laws of the paper, one module per law.

| name                  | law                            | paper                          |
|-----------------------|--------------------------------|--------------------------------|
| ``torque_task_space`` | robust task-space torque law   | eq. (50)                       |
| ``torque_on_motors``  | the same, converted to voltage | eq. (51)                       |
| ``joint_space``       | joint-space voltage control    | (10)-(13), (16), (27)-(28): S1 |
| ``task_space``        | task-space voltage control     | (32)-(39), (16), (44)-(45): S2 |
| ``task_space_sampled``| the same, designed for its     | S2 at 1 ms (controllers/       |
|                       | sample period                  | sampled.py)                    |

``joint_space`` with ``robust = false`` is Simulation 1 without tau_rl (Fig. 8).

Each law declares its parameters' types (``PARAMETERS``, controllers/params.py);
``parameter_spec(name)`` lists them, ``parse_parameter(name, param, text)`` reads a
command-line value against its type, and ``make_controller`` refuses any value
that does not fit, by name.

A law of one's own is a DiscreteController subclass named ``module:Class`` or
``file.py:Class`` in a scenario, or registered in the entry point group
``robocosim.controllers`` (controllers/registry.py, docs/controllers.md).
"""

from .base import DiscreteController, PlantNeed
from .params import Spec
from .registry import (
    CONTROLLERS,
    controller_class,
    make_controller,
    parameter_spec,
    parse_parameter,
)

__all__ = ["CONTROLLERS", "DiscreteController", "PlantNeed", "Spec", "controller_class",
           "make_controller", "parameter_spec", "parse_parameter"]
