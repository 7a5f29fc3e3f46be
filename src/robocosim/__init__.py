"""robocosim: FMI co-simulation of electrically driven robot arms.

The package maps the repository's top-level folders into one namespace:
``robocosim.models`` (pure physics), ``robocosim.fmus`` (FMU sources and
build), ``robocosim.controllers`` (discrete-time control laws) and
``robocosim.orchestrator`` (master algorithm, recording, CLI).

From Python: ``robocosim.run(scenario, ...)``, ``robocosim.sweep(...)`` and
``robocosim.robustness(...)`` (:mod:`robocosim.api`), imported on first use so that
``import robocosim`` (and the CLI's start-up) stays cheap.
"""

__version__ = "0.1.0"

_API = ("run", "sweep", "robustness", "Result", "Study", "Table")


def __getattr__(name):
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'robocosim' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API])
