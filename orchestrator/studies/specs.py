"""A run of a study as a spec (a row of runs.csv): its configuration, its label, and the
scenario it runs. Shared by the sweep, its checks and the robustness study."""

from __future__ import annotations

import json

#: the monolithic reference as a configuration: (algorithm, coupling)
MONOLITHIC = ("monolithic", "controller-period")


def config_of(row: dict, by_period: bool = False) -> tuple:
    """What a configuration is: everything but the step and the repeat; with a controller
    period axis (`by_period`), the period too (the monolithic reference spans periods)."""
    period = ""
    if by_period and (row["algorithm"], row["coupling"]) != MONOLITHIC:
        period = float(row["controller_period"])
    return (row["algorithm"], row["coupling"], row["controller"], period, row["params"])


def config_label(cfg) -> str:
    alg, cpl, ctl, period, par = cfg
    params = json.loads(par) if par else {}
    extra = "".join(f", {k}={v}" for k, v in params.items())
    at = f", controller period {period:g} s" if period != "" else ""
    return f"{alg}/{cpl}" + (f"/{ctl}" if ctl else "") + at + extra


def scenario_of(spec: dict):
    """The scenario of a run's spec (a sweep's or a study's row): every axis and value
    applied, checked; loaded once a worker (worker_cache)."""
    from . import worker_cache

    sc = worker_cache.scenario(spec["scenario"], spec["inputs"])  # loaded once a worker
    sc.step_size = spec["step_size"]
    sc.controller_period = spec["controller_period"]
    if (spec["algorithm"], spec["coupling"]) != MONOLITHIC:
        sc.algorithm, sc.coupling = spec["algorithm"], spec["coupling"]
    if spec.get("stop_time") is not None:
        sc.stop_time = spec["stop_time"]
    if spec["controller"] and spec["controller"] != sc.controller:
        sc.controller, sc.controller_parameters = spec["controller"], {}
    for name, value in json.loads(spec["params"]).items():
        if name.startswith("controller.") and sc.controller:  # else: an FMU's, as --set does
            sc.controller_parameters[name.split(".", 1)[1]] = value
        else:
            sc.start_values[name] = value
    sc.check()
    return sc
