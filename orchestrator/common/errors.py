"""Errors a user can cause or meet, each shown as one line by the CLI."""


class RobocosimError(Exception):
    """Base class: the message is complete and meant for the user as it is."""


class FmuError(RobocosimError):
    """An FMU file that cannot be used here (missing, corrupt, wrong kind, ...)."""


class SystemError_(RobocosimError):
    """A system structure (SSD) that is inconsistent."""


class ScenarioError(RobocosimError):
    """A scenario file or command-line setting that is malformed."""


class SimulationError(RobocosimError):
    """A run that stopped before its stop time; results up to then are kept."""
