"""What a run records: the names the user gives, else a default as fmpy's.

A scenario's ``outputs`` (and ``--record PATTERN``, repeatable) name system connectors and
component variables ``instance.variable``, with ``*`` and ``?`` as in shell patterns
(``arm.q1``, ``motor.*``, ``*.tau*``); a pattern that matches nothing is refused by name.
Given names, the component variables recorded are those and no others (system connectors
and the controller's commands and signals stay: the metrics read them). Without names, a
system with system output connectors records its connectors (as before); one without
(most SSDs written elsewhere connect their FMUs to each other only) records every
component output, as fmpy's simulate_fmu records every output of an FMU.
Columns of component variables are named ``instance.variable``.
"""

from __future__ import annotations

from dataclasses import dataclass
from fnmatch import fnmatchcase

from ..common.errors import ScenarioError
from ..core.slave import close_matches

#: variable types the bus can read into a results column (bus.discrete_port)
RECORDABLE_TYPES = ("Real", "Float64", "Integer", "Int32", "Int64", "Enumeration", "Boolean")
READABLE = ("output", "local", "parameter", "calculatedParameter")  # the bus reads no input
_SAID: set = set()  # the outputs not recorded, said once a process for each system


@dataclass
class Recording:
    extra: list[str]  # component variables the bus reads for the recording only
    keep: set[str] | None  # instance.variable columns kept (None: every one read)


def _candidates(slaves) -> list[str]:
    return [f"{inst}.{v.name}" for inst, s in slaves.items()
            for v in s.model_description.modelVariables
            if v.causality in READABLE and v.type in RECORDABLE_TYPES]


def plan_recording(scenario, system, slaves) -> Recording:
    """What to read and keep for the recording (module docstring)."""
    where = scenario.path or system.where or "run"
    candidates = _candidates(slaves)
    connectors = list(system.connectors)
    if scenario.outputs:
        extra, keep = [], set()
        for pattern in scenario.outputs:
            hits = [c for c in candidates if fnmatchcase(c, pattern)]
            named = [c for c in connectors if fnmatchcase(c, pattern)]
            inputs = [f"{i}.{v.name}" for i, sl in slaves.items()
                      for v in sl.model_description.modelVariables if v.causality == "input"
                      and fnmatchcase(f"{i}.{v.name}", pattern)]
            if not hits and not named and inputs:
                raise ScenarioError(
                    f"{where}: outputs: '{pattern}' names only inputs ({', '.join(inputs[:3])}"
                    f"{' ...' if len(inputs) > 3 else ''}): record the outputs that feed them")
            if not hits and not named:
                raise ScenarioError(
                    f"{where}: outputs: '{pattern}' matches no system connector and no "
                    "readable Real, Integer or Boolean component variable (instance.variable)"
                    + close_matches(pattern, candidates + connectors))
            for c in hits:
                if c not in keep:
                    keep.add(c)
                    extra.append(c)
        return Recording(extra, keep)
    if any(kind == "output" for kind in system.connectors.values()):
        return Recording([], None)
    outputs = [(f"{inst}.{v.name}", v.type) for inst, s in slaves.items()
               for v in s.model_description.modelVariables if v.causality == "output"]
    left = [f"{name} ({kind})" for name, kind in outputs if kind not in RECORDABLE_TYPES]
    if left and (str(where), tuple(left)) not in _SAID:  # said (once: the margin's runs
        import logging  # set the system up again)

        _SAID.add((str(where), tuple(left)))

        logging.getLogger("robocosim").warning(
            "%s: not recorded: %s: results hold numbers (Real, Integer, Enumeration, "
            "Boolean)", where, ", ".join(left))
    return Recording([name for name, kind in outputs if kind in RECORDABLE_TYPES], None)
