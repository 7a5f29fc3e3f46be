"""What a sweep worker keeps from one run to the next, by content, never by name.

A worker's runs share their scenario file, system and FMUs; without this, every run
loads the scenario, reads and checks the system and fits every FMU to it again. Here
each is done once per worker and per content:

- the scenario as loaded, keyed by the run's inputs digest (``sweep.input_digest``:
  the scenario file, the system, every FMU and robocosim's version, by content), handed
  out as a fresh copy (a run changes its copy);
- the fitted system (``execution.fit_or_refuse``), keyed by the inputs digest, the
  digests of any FMU the scenario's ``[replace]`` names, and a digest of the whole
  scenario as the run set it up (start values, controller, step, ...).

The unpacked FMUs are kept by :mod:`robocosim.orchestrator.core.fmu_cache` (by the FMU's
sha256) and the controller's path tables by ``controllers.nominal.PathTable`` (by every
input of the reference), both for every run in the process, not only a sweep's.
An edited file changes its digest, so nothing is ever answered from stale inputs.
"""

from __future__ import annotations

import hashlib
import pickle

KEEP = 16  # entries of each kind (a sweep has one scenario; a study a few)

_scenarios: dict = {}
_fits: dict = {}


def _remember(table: dict, key, value):
    table[key] = value
    while len(table) > KEEP:
        del table[next(iter(table))]
    return value


def scenario(path, inputs: str):
    """The scenario at `path` as loaded when the inputs had digest `inputs` (the caller
    has just checked that they still do): a copy of its own."""
    from ..system.scenario import load_scenario

    key = (str(path), inputs)
    loaded = _scenarios.get(key)
    if loaded is None:
        loaded = _remember(_scenarios, key, load_scenario(path))
    return loaded.copy()


def _scenario_digest(sc) -> str | None:
    try:
        return hashlib.sha256(pickle.dumps(sc, protocol=4)).hexdigest()
    except Exception:  # something in it that does not pickle: no caching
        return None


def fitted(sc, inputs: str):
    """The fit of scenario `sc` to its system (fit_or_refuse), made once per content."""
    from ..common.provenance import file_digest
    from ..run.execution import fit_or_refuse
    from ..system.ssd import read_system

    state = _scenario_digest(sc)
    key = None if state is None else (
        inputs, state, tuple(sorted((k, file_digest(p)) for k, p in sc.replace.items())))
    fit = _fits.get(key) if key is not None else None
    if fit is None:
        fit = fit_or_refuse(sc, read_system(sc.system))
        if key is not None:
            _remember(_fits, key, fit)
    return fit


def clear() -> None:
    _scenarios.clear()
    _fits.clear()
