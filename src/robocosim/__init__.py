"""robocosim: FMI co-simulation of electrically driven robot arms.

The package maps the repository's top-level folders into one namespace:
``robocosim.models`` (pure physics), ``robocosim.fmus`` (FMU sources and
build), ``robocosim.controllers`` (discrete-time control laws) and
``robocosim.orchestrator`` (master algorithm, recording, CLI).
"""

__version__ = "0.1.0"
