"""Every sweep option checked before a cluster starts or an FMU is loaded.

Each check raises :class:`ScenarioError` naming the option and the value; a
value out of range is refused here rather than looping (a bisection tolerance
of 0), never starting (no workers) or running forever (an infinite stop time).
"""

from __future__ import annotations

import json
import math
import os
import re

from ..common.errors import ScenarioError

#: a grid beyond this many runs is refused (a typo such as --repeat 1000000)
MAX_RUNS = 100_000
MAX_REPEAT = 1000
#: a run of more steps is refused: at tens of microseconds a step it would take hours
#: (a step of 1e-12 s, or a stop time of 1e300 s, would never end)
MAX_STEPS_PER_RUN = 10_000_000
#: the bisection's steps are rounded to 6 significant digits: a finer tolerance cannot be met
MIN_BISECT_TOL = 1e-5
MAX_SCHEDULER_TIMEOUT_S = 3600.0
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def max_workers() -> int:
    """Runs are CPU-bound: more than 4 workers a core only queue on the same cores."""
    return 4 * (os.cpu_count() or 1)


def positive_finite(value: float, option: str) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ScenarioError(f"{option} {value}: must be a finite number > 0")
    return float(value)


def check_step_timeout(timeout: float | None) -> None:
    """--step-timeout of a study: seconds >= 0 (0: none), as `run` takes it."""
    import math

    if timeout is not None and not (math.isfinite(timeout) and timeout >= 0):
        raise ScenarioError(f"--step-timeout {timeout:g}: seconds >= 0 (0: no timeout)")


def name_list(text: str, option: str) -> list[str]:
    """A comma-separated list of names, each once; an empty item refused (a doubled or
    trailing comma), as --step-sizes refuses one."""
    items = [v.strip() for v in text.split(",")]
    if any(not v for v in items):
        raise ScenarioError(f"{option} {text}: an empty item (a doubled or trailing comma)")
    return list(dict.fromkeys(items))


def check_workers(workers: int | None) -> None:
    if workers is not None and not 1 <= workers <= max_workers():
        raise ScenarioError(f"--workers {workers}: must be between 1 and {max_workers()} "
                            f"(4 per core on this machine)")


def check_repeat(repeat: int) -> None:
    if not 1 <= repeat <= MAX_REPEAT:
        raise ScenarioError(f"--repeat {repeat}: must be between 1 and {MAX_REPEAT}")


def check_bisect_tol(tol: float | None) -> None:
    """None: no bisection. Otherwise > 0 (a tolerance of 0 would bisect forever)."""
    if tol is None:
        return
    positive_finite(tol, "--bisect-tol")
    if tol < MIN_BISECT_TOL:
        raise ScenarioError(f"--bisect-tol {tol}: must be at least {MIN_BISECT_TOL:g} (the "
                            "bisection's steps have 6 significant digits)")


def check_margin_tol(tol: float) -> None:
    """The margin root's relative bracket: > 0 (0 would refine forever), at least 1e-5."""
    positive_finite(tol, "--margin-tol")
    if tol < MIN_BISECT_TOL:
        raise ScenarioError(f"--margin-tol {tol}: must be at least {MIN_BISECT_TOL:g} (the "
                            "root's steps have 6 significant digits)")


def check_controller_periods(plan, scenario) -> list[str]:
    """Each period finite, > 0, within the run and a whole multiple of at least one step;
    the pairs of (step, period) left out are named in a note. --reference needs a plant
    the monolithic reference models (instances motor and arm, no transformation)."""
    stop = scenario.stop_time if plan.stop_time is None else plan.stop_time
    if plan.controller_periods and not scenario.controller:
        raise ScenarioError(f"--controller-periods: {scenario.path or 'the scenario'} has no "
                            "Python controller to sample at them (a controller FMU samples at "
                            "its own `period` parameter: --param controller.period=...)")
    for p in plan.controller_periods:
        positive_finite(p, "--controller-periods: period")
        if p > (stop - scenario.start_time) * (1 + 1e-12):
            raise ScenarioError(f"--controller-periods: period {p:g} s is longer than the run "
                                f"({scenario.start_time:g} to {stop:g} s): it would sample "
                                "once and hold that command to the end")
        if not any(period_fits(h, p) for h in plan.step_sizes):
            raise ScenarioError(
                f"--controller-periods: period {p:g} s is no whole multiple of any step of "
                f"--step-sizes ({', '.join(f'{h:g}' for h in plan.step_sizes)}): no run "
                "would sample it")
    skipped = plan.skipped_pairs()
    notes = []
    if skipped:
        shown = ", ".join(f"step {h:g} s with period {p:g} s" for h, p in skipped[:6])
        more = f" and {len(skipped) - 6} more" if len(skipped) > 6 else ""
        notes.append(f"left out of the grid: {shown}{more} (a controller period must be a "
                     "whole multiple of the step, at least one step)")
    if plan.reference:
        from .reference import plant_system

        system = plant_system(scenario)
        if set(system.components) not in ({"arm"}, {"arm", "motor"}):
            from .reference import unmodelled

            raise ScenarioError(f"--reference: {unmodelled(system)}")
        for c in system.connections:
            if c.transformed:
                raise ScenarioError(f"--reference: connection {c.start} -> {c.end} of "
                                    f"{scenario.system} is transformed (x {c.factor:g} + "
                                    f"{c.offset:g}); the monolithic reference has no "
                                    "counterpart")
    return notes


def check_scheduler(address: str | None, timeout: float) -> None:
    """A Dask address as ``scheme://host:port``; a wait that is finite and > 0."""
    positive_finite(timeout, "--scheduler-timeout")
    if timeout > MAX_SCHEDULER_TIMEOUT_S:
        raise ScenarioError(f"--scheduler-timeout {timeout}: at most "
                            f"{MAX_SCHEDULER_TIMEOUT_S:g} s")
    if address is None:
        return
    m = re.fullmatch(r"(?P<scheme>[a-z]+)://(?P<host>\[[0-9a-fA-F:.]+\]|[^\s/:\[\]]+)"
                     r":(?P<port>[^/]*)/?", address.strip())
    if m is None:
        raise ScenarioError(f"--scheduler {address!r}: expected SCHEME://HOST:PORT, e.g. "
                            "tcp://127.0.0.1:8786")
    if m["scheme"] not in SCHEMES:
        raise ScenarioError(f"--scheduler {address!r}: scheme '{m['scheme']}' is not one of "
                            f"{', '.join(SCHEMES)}")
    if not (m["port"].isdigit() and 1 <= int(m["port"]) <= 65535):
        raise ScenarioError(f"--scheduler {address!r}: port '{m['port']}' is not a number "
                            "from 1 to 65535")


def check_grid_size(plan) -> int:
    """The number of grid runs, refused beyond MAX_RUNS before any run is listed."""
    pairs = sum(runnable(a, c) for a in plan.algorithms for c in plan.couplings)
    n = (len(plan.step_sizes) * max(1, len(plan.controller_periods)) * pairs
         * len(plan.controllers)
         * math.prod(len(v) for v in plan.params.values()) * plan.repeat)
    if n > MAX_RUNS:
        raise ScenarioError(f"the grid has {n} runs, more than {MAX_RUNS}: fewer steps, axes "
                            "or repeats")
    return n


def check_times(plan, scenario) -> None:
    """A finite stop time after the start; every step within the run (>= one step)."""
    start = scenario.start_time
    stop = scenario.stop_time if plan.stop_time is None else plan.stop_time
    if stop is None:
        raise ScenarioError(f"{scenario.path}: no stop_time: set [simulation] stop_time (or the "
                            "SSD's DefaultExperiment stopTime), or give --stop-time")
    if plan.stop_time is not None and not (math.isfinite(stop) and stop > start):
        raise ScenarioError(f"--stop-time {stop}: must be finite and after the scenario's "
                            f"start_time = {start:g} s")
    for h in plan.step_sizes:
        positive_finite(h, "--step-sizes: step")
        if h > (stop - start) * (1 + 1e-12):
            raise ScenarioError(f"--step-sizes: step {h:g} s is longer than the run "
                                f"({start:g} to {stop:g} s): it would make no step")
        if (stop - start) / h > MAX_STEPS_PER_RUN:
            raise ScenarioError(f"--step-sizes: step {h:g} s makes {(stop - start) / h:.3g} "
                                f"steps from {start:g} to {stop:g} s, more than "
                                f"{MAX_STEPS_PER_RUN:.0e} a run: a longer step or a shorter "
                                "--stop-time")


def runnable(algorithm: str, coupling: str) -> bool:
    """Coupling other than zoh is the refined Jacobi algorithm's (execution.py)."""
    return coupling == "zoh" or algorithm == "jacobi"


def check_combinations(plan, scenario) -> list[str]:
    """The grid leaves out algorithm/coupling pairs that cannot run (coupling other than
    zoh, and step rejection, need jacobi) and says so; an algorithm or coupling that is in
    no runnable pair is refused, as nothing of it would run."""
    if scenario.step_rejection:
        for alg in plan.algorithms:
            if alg != "jacobi":
                raise ScenarioError(f"--algorithms {alg}: {scenario.path} has step_rejection "
                                    "= true, which needs the jacobi algorithm")
    for alg in plan.algorithms:
        if not any(runnable(alg, c) for c in plan.couplings):
            raise ScenarioError(f"--algorithms {alg} with --couplings "
                                f"{','.join(plan.couplings)}: coupling other than zoh needs "
                                "the jacobi algorithm; add zoh or jacobi")
    for cpl in plan.couplings:
        if not any(runnable(a, cpl) for a in plan.algorithms):
            raise ScenarioError(f"--couplings {cpl} with --algorithms "
                                f"{','.join(plan.algorithms)}: coupling '{cpl}' needs the "
                                "jacobi algorithm")
    left_out = [f"{a}/{c}" for a in plan.algorithms for c in plan.couplings
                if not runnable(a, c)]
    if not left_out:
        return []
    return [f"left out of the grid: {', '.join(left_out)} (coupling other than zoh needs "
            "the jacobi algorithm)"]


def check_controllers(plan, scenario) -> None:
    """Every controller of the axis exists and takes every controller.NAME = value given."""
    from robocosim.controllers import controller_class, make_controller

    ctl_params = {k.split(".", 1)[1]: v for k, v in plan.params.items()
                  if k.startswith("controller.")}
    names = [c or scenario.controller for c in plan.controllers]
    if ctl_params and None in names:
        if _controller_fmu_instance(plan, scenario):
            return  # controller.NAME is the FMU's start value (check_start_value_axes)
        raise ScenarioError(f"--param controller.{next(iter(ctl_params))}: {scenario.path} has "
                            "no controller (add --controller NAME)")
    period = min(plan.step_sizes)
    for name in dict.fromkeys(n for n in names if n is not None):
        own = scenario.controller_parameters if name == scenario.controller else {}
        try:
            make_controller(name, period, own, base_dir=scenario.base_dir)
        except Exception as err:
            option = "--controller" if name != scenario.controller else str(scenario.path)
            raise ScenarioError(f"{option} {name}: {err}") from None
        defaults = getattr(controller_class(name, scenario.base_dir), "DEFAULTS", {})
        for param, values in ctl_params.items():
            for value in values:
                _check_parameter_type(name, param, value, defaults.get(param))
                try:
                    make_controller(name, period, {**own, param: value},
                                    base_dir=scenario.base_dir)
                except Exception as err:
                    raise ScenarioError(f"--param controller.{param}={value!r} "
                                        f"(controller {name}): {err}") from None


def _check_parameter_type(controller, param, value, default) -> None:
    """A controller parameter takes the type of its default: `False`/`no` for a boolean
    would otherwise be a truthy string, `true` for a gain the number 1."""
    if default is None:
        return  # unknown here: make_controller names it
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "a boolean (true or false)"
    elif isinstance(default, (int, float)):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        kind = "a number"
    elif isinstance(default, str):
        ok, kind = isinstance(value, str), "a string"
    elif isinstance(default, (list, tuple)):
        ok, kind = isinstance(value, list), "an array such as [0.8, 1.0]"
    else:
        return
    if not ok:
        raise ScenarioError(f"--param controller.{param}={value!r} (controller {controller}): "
                            f"{param} takes {kind}")


def check_start_value_axes(plan, scenario) -> None:
    """Every other --param names what a run can set (instance.variable after the scenario's
    [replace] and [ports], or a system input/parameter connector), with values of its
    declared type: the same check a run makes (fitting.fit_system)."""
    from ..system.fitting import fit_system
    from ..system.ssd import read_system

    fmu = _controller_fmu_instance(plan, scenario)
    names = [k for k in plan.params if fmu or not k.startswith("controller.")]
    if not names:
        return
    system = read_system(scenario.system)
    fit = fit_system(system, scenario.replace, scenario.ports)
    if fit.problems:
        raise ScenarioError(f"{scenario.path}: {fit.problems[0]}")
    for name in names:
        for value in plan.params[name]:
            problem = fit.check_value(name, value, f"--param {name}")
            if problem:
                raise ScenarioError(problem)


def _controller_fmu_instance(plan, scenario) -> bool:
    """No run has a Python controller, and the system has an instance named `controller`
    (a controller FMU): `controller.NAME` is then that instance's variable, as with --set."""
    from ..system.ssd import read_system

    if any(c or scenario.controller for c in plan.controllers):
        return False
    return "controller" in read_system(scenario.system).components


def check_plan(plan, scenario) -> list[str]:
    """Everything about a plan that can be known before a run: refused by name. Returns
    notes for the user (pairs of the grid left out)."""
    check_repeat(plan.repeat)
    for option, values in (("--algorithms", plan.algorithms), ("--couplings", plan.couplings)):
        if not values:
            raise ScenarioError(f"{option}: no value given")
    if not plan.step_sizes:
        raise ScenarioError("--step-sizes: no value given")
    check_grid_size(plan)
    check_times(plan, scenario)
    notes = check_combinations(plan, scenario)
    notes += check_controller_periods(plan, scenario)
    check_controllers(plan, scenario)
    check_start_value_axes(plan, scenario)
    check_input_derivatives(plan, scenario)
    check_runs_start(plan, scenario)
    return notes


def check_runs_start(plan, scenario) -> None:
    """What every run checks before its first step, done here before a cluster: the
    scenario of each run's spec (specs.scenario_of: every axis applied, Scenario.check), and
    once per configuration its fit to the system (execution.fit_or_refuse) and the master's
    set-up (Execution._instantiate: algorithm, coupling, stepper, controller; the
    controller's initial state), and the sample period of robocosim's controller FMU
    against every step. A mistake that would fail every run of a configuration is refused
    by name, not left to be a grid of failed rows (exit 1). What only an FMU can say (a
    value it rejects when it is initialised) stays a run's row."""
    check_specs_start(plan.specs(), scenario)


def check_specs_start(specs, scenario) -> None:
    """check_runs_start for the runs `specs` (a sweep's or a robustness study's) of
    `scenario`; ScenarioError naming the configuration and what its runs would fail on."""
    from ..run.execution import Execution, fit_or_refuse
    from ..system.ssd import read_system
    from .specs import MONOLITHIC, config_label, config_of, scenario_of

    system = read_system(scenario.system)
    checked, started, fmu_periods = set(), set(), {}
    for spec in specs:
        if (spec["algorithm"], spec["coupling"]) == MONOLITHIC or spec["repeat"]:
            continue  # the reference runs no FMU; a repeat is the same run
        what = (f"the runs of {config_label(config_of(spec))} at step "
                f"{spec['step_size']:g} s would all fail before their first step")
        config = [spec[k] for k in ("algorithm", "coupling", "controller")]
        params = json.loads(spec["params"])
        # the scenario's own check depends on the times and the configuration; its fit on
        # every value set too; the master's set-up on the controller's parameters alone
        times = json.dumps([spec["step_size"], spec["controller_period"], *config])
        fitted = json.dumps([*config, params], sort_keys=True)
        setup = json.dumps([*config, {k: v for k, v in params.items()
                                      if k.startswith("controller.")}], sort_keys=True)
        try:
            if times not in checked or fitted not in fmu_periods:
                sc = scenario_of(spec)
                checked.add(times)
            if fitted not in fmu_periods:
                fit = fit_or_refuse(sc, system)
                if setup not in started:
                    execution = Execution(sc, [], fit=fit)
                    try:
                        execution._instantiate()
                        execution.check_plant()
                    finally:
                        execution._free()
                    started.add(setup)
                fmu_periods[fitted] = _controller_fmu_periods(fit, sc)
        except ScenarioError as err:
            raise ScenarioError(f"{what}: {err}") from None
        for name, (period, param) in fmu_periods[fitted].items():
            _check_fmu_period(name, period, spec["step_size"], param)


def _controller_fmu_periods(fit, scenario) -> dict[str, tuple[float, str]]:
    """instance -> sample period [s] of the controller FMU the scenario declares
    ([controller_fmu] instance and period): the run's start value, else the SSD's
    binding, else the FMU's own start."""
    role = getattr(scenario, "controller_fmu", None) or {}
    name, param = role.get("instance"), role.get("period")
    md = fit.model_descriptions.get(name)
    if md is None or param is None:
        return {}
    key = f"{name}.{param}"
    given = fit.start_values.get(key, fit.binding_values.get(key))
    if given is None:
        given = next((v.start for v in md.modelVariables if v.name == param), None)
    return {name: (float(given), param)} if given is not None else {}


def _check_fmu_period(name: str, period: float, h: float, param: str = "period") -> None:
    """The controller FMU samples at t0 + n period and fails a step that passes one: a step
    must divide its period into a whole number of steps."""
    if not period_fits(h, period):
        raise ScenarioError(
            f"--step-sizes {h:g}: the controller FMU '{name}' samples every {period:g} s (its "
            f"parameter {name}.{param}), which is no whole number of {h:g} s steps: every run "
            f"at that step would stop at the first sample it passes; take steps that divide "
            f"{period:g} s, or set the period: --param {name}.{param}=P (a whole multiple of "
            "every step)")


def check_input_derivatives(plan, scenario) -> None:
    """--couplings input-derivatives needs an FMU that declares canInterpolateInputs (a run
    refuses it otherwise): refused here, before a cluster, not as a grid of failed runs."""
    if "input-derivatives" not in plan.couplings:
        return
    from ..system.fitting import fit_system
    from ..system.ssd import read_system

    fit = fit_system(read_system(scenario.system), scenario.replace, scenario.ports)
    if not any(md.coSimulation.canInterpolateInputs
               for md in fit.model_descriptions.values() if md.coSimulation):
        raise ScenarioError("--couplings input-derivatives: no FMU of "
                            f"{scenario.system} declares canInterpolateInputs (the pythonfmu "
                            "FMUs cannot); sweep it with a system that has one, e.g. "
                            "scenarios/sim2_vendor_motor.toml")

def period_fits(h: float, period: float) -> bool:
    """A controller period the step divides into a whole number >= 1 of steps (as
    Scenario.controller_decimation requires)."""
    ratio = period / h
    n = round(ratio)
    return n >= 1 and abs(ratio - n) <= 1e-9 * max(1.0, ratio)
