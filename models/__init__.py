"""Pure physics and kinematics of the paper's plant: numbers in, numbers out.

No FMI and no I/O here; everything else in robocosim builds on these functions.
"""

from .arm import ArmParameters
from .kinematics import WorkspaceError
from .motor import MotorParameters

__all__ = ["ArmParameters", "MotorParameters", "WorkspaceError"]
