"""The stepping loop: set up slaves and controller, step, stop cleanly.

Time is t_k = t0 + k h. At each grid point k the controller (if this is
one of its samples) reads the measurements and writes commands that are
held until its next sample; then observers see point k; then the algorithm
steps to t_{k+1}. A failure (FMU error status, non-finite output, a
controller that raises, Ctrl-C or SIGTERM) ends the loop with every point up to it
recorded, and says where and why. Stop signals are noted, not raised, while the
run is on (:mod:`.interrupts`), and honoured between steps: the FMUs never see them.
"""

from __future__ import annotations

import logging
import math
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from robocosim.controllers import controller_class, make_controller

from ..common import call_marker
from ..common.errors import RobocosimError, ScenarioError, SimulationError
from ..core.algorithm import StepDiscarded, StepFailure, discarded, read_outputs
from ..core.algorithms import ALGORITHMS
from ..core.bus import SignalBus
from ..core.energy import attach_meter, run_stats
from ..core.initial_inputs import make_inputs_consistent
from ..core.observers import Observer
from ..core.slave import DISCARD, Fmi2Slave, open_slave
from ..system.scenario import Scenario
from ..system.ssd import read_system
from .plant import resolve_plant
from .recording import plan_recording

log = logging.getLogger("robocosim")


@dataclass
class RunResult:
    scenario: Scenario
    results: np.ndarray  # structured, 'time' first
    completed: bool
    stop_reason: str
    stop_time_reached: float
    steps: int
    wall_time: float
    controller: dict | None = None
    initial_state: dict = field(default_factory=dict)
    rejected_steps: int = 0
    #: every start value set, typed (SSD bindings, initial state, the scenario's)
    start_values: dict = field(default_factory=dict)
    results_file: Path | None = None  # results.csv, when the run streamed it
    #: a Ctrl-C or SIGTERM noted during the run, also one that came with its last step
    #: (the run complete: what follows it, the margin, is not started)
    stop_request: int | None = None
    interrupted: int | None = None  # the signal that stopped the run (SIGINT, SIGTERM)
    stepper: str = "python"  # the stepper used: "native" or "python"
    components: dict = field(default_factory=dict)  # instance -> FMU file (after [replace])
    algorithm_stats: dict = field(default_factory=dict)


class Execution:
    """One run of a scenario. ``run()`` returns a :class:`RunResult`."""

    #: steps the native stepper runs between two calls into Python without a controller
    CHUNK = 250  # about 25 ms of the open-loop motor-arm: a stop request is seen promptly
    #: steps the compiled controller loop runs at most before coarse observers (a progress
    #: bar, Observer.every_step False) are called
    COARSE_EVERY = 1000

    def __init__(self, scenario: Scenario, observers=(), logging_on: bool = True,
                 stepper: str = "auto", fit=None):
        scenario.check()
        self.given_fit = fit  # the scenario fitted to its system already (a worker's cache)
        if stepper not in ("auto", "native", "python"):
            raise ScenarioError(f"stepper '{stepper}' is not one of auto, native, python")
        self.stepper_choice = stepper
        self.scenario = scenario
        self.observers = list(observers) + call_marker.observers()  # a supervisor's beat
        self.logging_on = logging_on
        self.slaves: dict[str, Fmi2Slave] = {}
        self.controller = None
        self.initial_state = {}
        self.plant, self.plant_sources = {}, {}  # the controller's PLANT quantities (plant.py)

    # -- set-up ------------------------------------------------------------------
    def _instantiate(self):
        sc = self.scenario
        self.fit = self.given_fit or fit_or_refuse(sc, read_system(sc.system))
        self.system = self.fit.system
        for name, path in self.system.components.items():
            call_marker.phase(f"{name}: loading {Path(path).name} (fmi2Instantiate)")
            self.slaves[name] = open_slave(path, name, logging_on=self.logging_on)
        self.recording = plan_recording(sc, self.system, self.slaves)
        extra = [*sc.output_variables, *(n for n in self.recording.extra
                                         if n not in sc.output_variables)]
        self.bus = SignalBus(self.system, self.slaves, extra)
        refined = sc.coupling != "zoh" or sc.step_rejection
        if refined:
            if sc.algorithm != "jacobi":
                raise ScenarioError(f"{sc.path or 'scenario'}: coupling '{sc.coupling}' and "
                                    "step_rejection are available with the jacobi algorithm")
            from ..core.algorithm import RefinedJacobiAlgorithm

            self.algorithm = RefinedJacobiAlgorithm(self.bus, sc.coupling, sc.step_rejection,
                                                    sc.rejection_max_change)
        else:
            cls = ALGORITHMS[sc.algorithm]  # ecco: built from the run (energy.py)
            self.algorithm = (cls.from_execution(self) if hasattr(cls, "from_execution")
                              else cls(self.bus, sc.order))
        if sc.implicit and sc.algorithm != "implicit":  # the algorithm came from elsewhere
            log.warning("%s: %s not used: the algorithm is '%s'", sc.path or "scenario",
                        ", ".join(sc.implicit), sc.algorithm)
        self.native = None
        fmi3 = any(s.fmi_version.startswith("3") for s in self.slaves.values())
        # a Gauss-Seidel order with a stage of several instances: the Python stepper's
        staged = sc.algorithm == "gauss-seidel" and any(isinstance(n, list)
                                                        for n in sc.order or [])
        discrete = [p.name for p in self.bus.ports.values() if p.discrete]
        if discrete:  # Integer/Boolean signals: their FMI calls are Python's (bus.py)
            if self.stepper_choice == "native":
                raise ScenarioError(f"the native stepper exchanges Real signals only, and "
                                    f"{', '.join(discrete)} exchange Integer or Boolean ones; "
                                    "use --stepper python (or auto)")
            self.stepper_choice = "python"
        if sc.algorithm not in ("jacobi", "gauss-seidel"):  # the native stepper runs these two
            if self.stepper_choice == "native":
                raise ScenarioError(f"the native stepper does not run algorithm "
                                    f"'{sc.algorithm}'; use --stepper python")
            self.stepper_choice = "python"
        if self.stepper_choice == "native" and (refined or fmi3 or staged):
            raise ScenarioError("the native stepper runs FMI 2.0 FMUs with zero-order-hold "
                                "coupling, without step rejection, one instance per "
                                "Gauss-Seidel stage; use --stepper python")
        if self.stepper_choice != "python" and not refined and not fmi3 and not staged:
            from ..core.native import NativeStepper, load

            lib = load()
            if lib is None and self.stepper_choice == "native":
                raise ScenarioError("the native stepper is not available (no C compiler?)")
            if lib is not None:
                self.native = NativeStepper(lib, self.bus, sc.algorithm, sc.order)
        if self.native is None:  # the Python stepper's FMU calls, noted for a supervisor
            call_marker.mark_calls(list(self.bus.ports.values()))
        if sc.controller:
            period = sc.step_size * sc.controller_decimation()
            try:
                needs = controller_class(sc.controller, sc.base_dir).PLANT
                self.plant, self.plant_sources = resolve_plant(
                    needs, sc, self.fit, self.bus, f"controller '{sc.controller}'")
                self._check_stated_lengths()
                self.controller = make_controller(sc.controller, period,
                                                  sc.controller_parameters, self.plant,
                                                  sc.base_dir)
            except ValueError as err:
                raise ScenarioError(f"{sc.path or 'scenario'}: controller: {err}") from None
            self.read_measurements = self.bus.measurement_reader(self.controller.inputs)
            self.write_commands = self.bus.command_writer(self.controller.outputs)
            self._hold_buffers()  # commands held between samples, signals
        self.energy_meter = attach_meter(self)  # power bonds: the residual of each exchange

    def _start_values(self) -> dict:
        """In this order, later ones winning: the SSD's parameter bindings, the initial
        state the controller asks for, the scenario's start values (typed by the fit)."""
        sc = self.scenario
        values = dict(self.fit.binding_values)
        if self.controller is not None and sc.initial_from_controller:
            self.initial_state = dict(self.controller.start_values())
            missing = [k for k in self.initial_state if k not in self.bus.parameter_targets]
            if missing:
                raise ScenarioError(
                    f"{sc.path or 'scenario'}: initial_state.from_controller needs system "
                    f"parameter connector(s) {', '.join(missing)} in {self.system.path}")
            values.update(self.initial_state)
        placed = {f"{i}.{v}": k for k in self.initial_state
                  for i, v, _, _ in self.bus.parameter_targets.get(k, [])}
        for key in self.fit.start_values:
            if key in placed or key in self.initial_state:
                log.warning("start value %s overrides the controller's initial state (%s = "
                            "%.6g): the run does not start on the path", key,
                            placed.get(key, key), self.initial_state[placed.get(key, key)])
        values.update(self.fit.start_values)
        self.applied_start_values = values
        return values

    def _apply_start_values(self, values: dict):
        """Values are typed and their names resolved by the fit (fitting.py)."""
        system_targets = {**self.bus.input_targets_by_name(), **self.bus.parameter_targets}
        for key, value in values.items():
            if key in system_targets:  # a system parameter or input connector
                for inst, var, f, o in system_targets[key]:
                    self.slaves[inst].set_value(var, value * f + o
                                                if isinstance(value, float) else value)
                continue
            inst, _, var = key.partition(".")
            self.slaves[inst].set_value(var, value)

    def _initialize(self):
        sc = self.scenario
        values = self._start_values()
        call_marker.phase("initialisation (setup, start values, initialization mode)")
        for s in self.slaves.values():
            s.setup(sc.start_time, sc.stop_time)
            s.enter_initialization_mode()
        self._apply_start_values(values)
        for p in self.bus.ports.values():
            p.load_inputs()  # inputs nobody drives keep their start values
        # FMI 2.0 3.2.3: connected inputs set from their sources before leaving
        # Initialization Mode, so the t0 row and the first step are consistent
        self.initialization = make_inputs_consistent(self.bus, sc.start_time)
        for s in self.slaves.values():
            s.exit_initialization_mode()
        for p in self.bus.ports.values():
            read_outputs(p, sc.start_time)

    # -- the run -----------------------------------------------------------------
    def _count_steps(self) -> int:
        """Steps of the run; refuses a run of no step before anything is loaded."""
        sc = self.scenario
        if sc.record_every > 1:
            log.warning("record_every = %d: results.csv and the metrics (maxima, rms) hold "
                        "every %dth point only; a peak between two is missed",
                        sc.record_every, sc.record_every)
        h, t0 = sc.step_size, sc.start_time
        n_steps = int(math.floor((sc.stop_time - t0) / h + 1e-9))
        if n_steps < 1:
            raise ScenarioError(
                f"{sc.path or 'scenario'}: step_size = {h:g} s is longer than the run "
                f"({t0:g} s to {sc.stop_time:g} s): no step would be taken; take a shorter "
                "step or a later stop_time")
        if abs(t0 + n_steps * h - sc.stop_time) > 1e-9 * max(1.0, abs(sc.stop_time)):
            log.warning("%s: stop time %g s is not a whole number of %g s steps from %g s: "
                        "the run ends at t = %.10g s", sc.path or sc.name, sc.stop_time, h, t0,
                        t0 + n_steps * h)
        return n_steps

    def run(self) -> RunResult:
        from ..common.interrupts import StopRequests

        n_steps = self._count_steps()
        for obs in self.observers:  # a recording too big is refused before any FMU loads
            if hasattr(obs, "precheck"):
                obs.precheck(self, n_steps)
        self.final_k = n_steps  # the last point: n_steps, or where a stop request came
        with StopRequests() as self.stop_requests:
            try:
                return self._run(n_steps)
            finally:
                self._free()

    def _set_up(self, n_steps):
        self._instantiate()
        self.check_plant()
        self._initialize()
        for obs in self.observers:
            obs.simulation_initialized(self, n_steps)
        if self.native is not None:
            self.native.configure(self.scenario.start_time, self.scenario.step_size)
            recorders = [o for o in self.observers if getattr(o, "native_spec", None)]
            if recorders:  # the stepper records the points inside its stretches itself
                self.native.attach_recorder(recorders[0].native_spec)
                recorders[0].native_records = True
                return recorders[0]
        return None

    def _check_stated_lengths(self):
        """[initial_state] link_lengths that contradict the arm the run steps are refused:
        the initial state would be put on the path for another arm."""
        sc = self.scenario
        lengths = self.plant.get("link_lengths")
        how = self.plant_sources.get("link_lengths", "")
        stated_only = how.startswith("[initial_state]")  # no arm: the stated lengths used
        if (sc.link_lengths_given and lengths is not None and not stated_only
                and tuple(sc.link_lengths) != lengths):
            raise ScenarioError(
                f"{sc.path or 'scenario'}: [initial_state] link_lengths = "
                f"{list(sc.link_lengths)} but the arm runs with {how}: the initial state "
                "would be put on the path for another arm; make them agree (or leave "
                "link_lengths out: the arm's are used)")

    def _parameter_value(self, inst, name):
        """The value this run gives parameter `inst.name` (a start value, else an SSD
        binding), else its model description's start; None when it has neither."""
        key = f"{inst}.{name}"
        for given in (self.fit.start_values, self.fit.binding_values):
            if key in given:
                return given[key]
        md = self.slaves[inst].model_description
        return next((v.start for v in md.modelVariables if v.name == name), None)

    def _check_fmu_period(self, inst, name):
        """A controller FMU that samples at t0 + n period fails a step that passes one: a
        step that does not divide its period (its parameter `name`) is refused."""
        period = self._parameter_value(inst, name)
        if period is None:
            raise ScenarioError(f"{self.scenario.path or 'scenario'}: [controller_fmu] period "
                                f"= {name!r}: component '{inst}' has no such parameter")
        period, h = float(period), self.scenario.step_size
        n = period / h
        if round(n) < 1 or abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ScenarioError(
                f"{self.scenario.path or 'scenario'}: step {h:g} s: the controller FMU "
                f"'{inst}' samples every {period:g} s (its parameter {inst}.{name}), which is "
                f"no whole number of steps: the run would stop at the first sample it "
                f"passes; take a step that divides it, or --set {inst}.{name}=P")

    def _fmu_law(self, inst, law):
        """The built-in law `law` made with controller FMU `inst`'s parameters (a
        parameter NAME, or a pair NAME_1, NAME_2, as this run sets them): its checks."""
        cls = controller_class(law, self.scenario.base_dir)
        names = {v.name for v in self.slaves[inst].model_description.modelVariables
                 if v.causality == "parameter"}
        params = {}
        for name, spec in cls.PARAMETERS.items():
            kind = type(spec).__name__
            if kind == "Float" and name in names:
                params[name] = float(self._parameter_value(inst, name))
            elif kind == "Pair" and {f"{name}_1", f"{name}_2"} <= names:
                params[name] = tuple(float(self._parameter_value(inst, f"{name}_{i}"))
                                     for i in (1, 2))
        plant, _ = resolve_plant(cls.PLANT, self.scenario, self.fit, self.bus,
                                 f"controller FMU '{inst}'")
        return make_controller(law, self.scenario.step_size, params, plant,
                               self.scenario.base_dir)

    def _check_controller_fmu(self):
        """The scenario's [controller_fmu]: the component exists; a step that divides its
        period; the plant checks of the law it names, with the FMU's own parameters."""
        sc, role = self.scenario, self.scenario.controller_fmu
        inst = role["instance"]
        if inst not in self.slaves:
            raise ScenarioError(f"{sc.path or 'scenario'}: [controller_fmu] instance = "
                                f"{inst!r}: the system has no such component (it has: "
                                f"{', '.join(self.slaves)})")
        if "period" in role:
            self._check_fmu_period(inst, role["period"])
        if "checks" in role:
            try:
                self._fmu_law(inst, role["checks"]).check_plant(sc.start_time, starts=False)
            except ValueError as err:
                raise ScenarioError(f"{sc.path or 'scenario'}: controller FMU '{inst}': "
                                    f"{err}") from None

    def check_plant(self):
        """The controller's checks of the plant it is to control (a path out of the arm's
        reach, a setting it refuses), and a declared controller FMU's, in one line each."""
        sc, c = self.scenario, self.controller
        if sc.controller_fmu:
            self._check_controller_fmu()
        if c is None:
            return
        try:
            c.check_plant(sc.start_time, starts=sc.initial_from_controller)
        except ValueError as err:
            raise ScenarioError(f"{sc.path or 'scenario'}: controller '{c.name}': {err}"
                                ) from None

    def _hold_buffers(self):
        """The held commands and signals as ctypes arrays (cheap to fill from the tuples a
        controller returns) with NumPy views as ``commands``/``signals`` (the recorder's)."""
        import ctypes

        c = self.controller
        self._commands_c = (ctypes.c_double * max(1, len(c.outputs)))()
        self._signals_c = (ctypes.c_double * max(1, len(c.signals)))()
        self.commands = np.ctypeslib.as_array(self._commands_c)[:len(c.outputs)]
        self.signals = np.ctypeslib.as_array(self._signals_c)[:len(c.signals)]
        if hasattr(c, "plan_samples"):  # the path terms at every sample, once per run
            c.plan_samples(self.scenario.start_time, self.scenario.step_size,
                           self.scenario.controller_decimation())

    def _fast_loop(self, per_step=()):
        """(run, state) of the compiled controller loop (native/rcloop.c) over this run's
        bus, controller and native stepper, or None (then the Python loop does it all).
        `per_step`: observers the C loop calls after every step (each declares
        ``step_complete_idempotent``: a point seen twice, where the loops hand over, is
        seen once)."""
        import ctypes

        from ..core.native import load_loop

        self._native_meters = []  # per-step observers the C loop runs itself
        module = load_loop()
        c, native = self.controller, self.native
        if module is None or native is None or c is None:
            return None
        bus, double = self.bus, ctypes.sizeof(ctypes.c_double)
        sources = [bus.measurement_sources[n] for n in c.inputs]
        targets = [(j, dst, di, f, o) for j, n in enumerate(c.outputs)
                   for dst, di, f, o in bus.command_targets[n]]  # bus.command_writer's order

        def array(kind, values):
            return (kind * max(1, len(values)))(*values)

        # per-step observers the C loop runs itself (the energy meter), and the others
        metered = [o for o in per_step if self.scenario.controller_decimation() == 1
                   and hasattr(o, "native_meter_spec")][:1]
        meter = metered[0].native_meter_spec() if metered else None
        if meter is None:
            metered = []
        self._native_meters = metered
        per_step = [o for o in per_step if o not in metered]
        keep = {  # the ctypes arrays live as long as the execution
            "meas_src": array(ctypes.c_void_p, [ctypes.addressof(src) + si * double
                                                for src, si, _, _ in sources]),
            "meas_factor": array(ctypes.c_double, [f for _, _, f, _ in sources]),
            "meas_offset": array(ctypes.c_double, [o for _, _, _, o in sources]),
            "target_index": array(ctypes.c_long, [t[0] for t in targets]),
            "target_dst": array(ctypes.c_void_p, [ctypes.addressof(t[1]) + t[2] * double
                                                  for t in targets]),
            "target_factor": array(ctypes.c_double, [t[3] for t in targets]),
            "target_offset": array(ctypes.c_double, [t[4] for t in targets]),
        }
        self._fast_arrays = keep
        state = {name: ctypes.addressof(a) for name, a in keep.items()}
        state.update(
            call=native._call_ptr, run=ctypes.cast(native._run, ctypes.c_void_p).value,
            commands=ctypes.addressof(self._commands_c),
            signals=ctypes.addressof(self._signals_c),
            decimation=self.scenario.controller_decimation(), n_meas=len(sources),
            meas_convert=int(not all(f == 1.0 and o == 0.0 for _, _, f, o in sources)),
            n_u=len(c.outputs), n_sig=len(c.signals), n_targets=len(targets),
            release_gil=int(not native.holds_gil),
            control=call_marker.marked_controller(c.step, c.name), stop=self.stop_requests,
            **(meter or {"meter_n": 0}),
            after=(None if not per_step else per_step[0].step_complete if len(per_step) == 1
                   else lambda k, t: [o.step_complete(k, t) for o in per_step]))
        return module.run, state

    def _run(self, n_steps) -> RunResult:
        sc = self.scenario
        h, t0 = sc.step_size, sc.start_time
        wall0 = time.perf_counter()
        native_recorder = self._set_up(n_steps)
        native = self.native
        k, completed, reason = 0, False, "completed"
        ended_at = None  # where an FMU ended the simulation (fmi2Terminated)
        decimation = sc.controller_decimation() if self.controller else 0
        step, observers = self.algorithm.step, self.observers
        controller, read, write = self.controller, None, None
        if controller is not None:
            read, write = self.read_measurements, self.write_commands
            control = call_marker.marked_controller(controller.step, controller.name)
            n_u, n_sig = len(controller.outputs), len(controller.signals)
            commands, signals = self._commands_c, self._signals_c
        # the observers to call at every point: a recorder the native stepper fills is
        # called at the last point only (its step_complete does nothing before); coarse
        # ones (every_step False: a progress bar) at the points this loop sees, at least
        # every COARSE_EVERY steps
        watchers = [o for o in observers if type(o).step_complete is not Observer.step_complete
                    and o is not native_recorder]
        per_step = [o for o in watchers if getattr(o, "every_step", True)]
        seen = per_step + [o for o in watchers if not getattr(o, "every_step", True)]
        coarse = len(seen) > len(per_step)
        isfinite = math.isfinite
        stop = self.stop_requests
        final = n_steps
        t = t0
        room_until = next_check = -1  # the recorder's block has room up to room_until
        max_chunk = self.CHUNK
        if native is not None:
            call, call_ptr, run_native = native.call, native._call_ptr, native._run
        # the points where nothing unusual happens run in C (rcloop.c); it hands point k
        # back to this loop for anything else (a stop request, a result to check)
        fast = (self._fast_loop(per_step)
                if all(getattr(o, "step_complete_idempotent", False) for o in per_step)
                else None)
        pending = None  # a controller result the C loop handed back for point k
        call_marker.phase(f"stepping ({'native' if native is not None else 'Python'} stepper)")
        try:
            while True:
                if fast is not None and k < final and stop.signum is None:
                    if native_recorder is not None and (k >= room_until or k >= next_check):
                        room_until = k + native_recorder.native_steps_allowed(k)
                        next_check = k + 1000
                    k_end = min(final, room_until, next_check) \
                        if native_recorder is not None else final
                    if coarse:
                        k_end = min(k_end, k + self.COARSE_EVERY)
                    if k_end > k:
                        for obs in per_step:  # point k, where the C loop takes over (again)
                            obs.step_complete(k, t0 + k * h)
                        for obs in self._native_meters:
                            obs.to_native()
                        try:
                            k, status, payload = fast[0](fast[1], k, k_end)
                        except (Exception, SystemExit) as err:
                            k = call.k0
                            t = t0 + k * h
                            raise SimulationError(
                                f"controller '{controller.name}' raised {type(err).__name__}:"
                                f" {err} at t = {t:.10g} s") from err
                        except BaseException:  # a second Ctrl-C
                            k = call.k0
                            t = t0 + k * h
                            raise
                        finally:  # the steps the C loop metered, up to point k
                            for obs in self._native_meters:
                                obs.from_native(k, t0 + k * h)
                        if status == 1:  # the native stepper failed at point k
                            t = t0 + k * h
                            raise self._native_failure(k)
                        pending = payload if status == 2 else None
                t = t0 + k * h
                if stop.signum is not None and k < final:  # a stop request: k is the last
                    final = self.final_k = k
                if controller is not None and k % decimation == 0:
                    try:
                        if pending is not None:  # called once already, by the C loop
                            result, pending = pending, None
                            u, sig = result
                        else:
                            u, sig = control(t, read())
                    except (Exception, SystemExit) as err:  # a law's sys.exit: its failure
                        raise SimulationError(f"controller '{controller.name}' raised "
                                              f"{type(err).__name__}: {err} at t = {t:.10g} s"
                                              ) from err
                    try:  # a finite sum: every command is finite (else each is looked at)
                        if not isfinite(sum(u)) and not all(map(isfinite, u)):
                            raise SimulationError(
                                f"controller '{controller.name}' returned non-finite "
                                f"commands {tuple(u)} at t = {t:.10g} s")
                        if not isfinite(sum(sig)) and not all(map(isfinite, sig)):
                            raise SimulationError(  # recorded: the metrics would skip them
                                f"controller '{controller.name}' returned non-finite "
                                f"signals {tuple(sig)} at t = {t:.10g} s")
                        commands[:n_u] = u  # ctypes refuses another length or type
                        signals[:n_sig] = sig
                    except (TypeError, ValueError):
                        raise SimulationError(_bad_commands(controller.name, u, sig, n_u,
                                                            n_sig, t)) from None
                    if k < final:
                        write(u)
                for obs in seen:
                    obs.step_complete(k, t)
                if k == final:
                    if native_recorder is not None:
                        native_recorder.step_complete(k, t)
                    completed = final == n_steps
                    break
                if native is None:
                    step(t, h)
                    k += 1
                    continue
                # the native stepper runs to the next controller sample (or a chunk), and
                # returns before the recorder's block is full
                chunk = decimation - k % decimation if controller is not None else max_chunk
                if per_step:  # an observer that sees every point: back here after each step
                    chunk = 1
                if chunk > n_steps - k:
                    chunk = n_steps - k
                if native_recorder is not None:
                    if k >= room_until or k >= next_check:  # a full block, or a timed flush
                        room_until = k + native_recorder.native_steps_allowed(k)
                        next_check = k + 1000
                    if chunk > room_until - k:
                        chunk = room_until - k
                call.k0 = k  # native.run(k, chunk), inlined
                call.n = chunk
                done = run_native(call_ptr)
                if done < chunk:
                    k += done
                    t = t0 + k * h
                    raise self._native_failure(k)
                k += chunk
        except StepDiscarded as err:  # the FMU stopped inside the step from t_k
            reason = str(err)
            if err.terminated:  # it asks to end there: the run is complete (FMI 2.0 4.2.3)
                try:
                    self._record_end(k, max(err.last_time, t), native_recorder)
                    completed, ended_at = True, max(err.last_time, t)
                    log.warning("%s: the run ends there, complete", reason)
                except SimulationError as last_row:  # its outputs there are not finite
                    reason = f"{reason}, but {last_row}"
        except SimulationError as err:  # StepFailure included
            reason = str(err)
        except KeyboardInterrupt:
            reason = f"interrupted (Ctrl-C) at t = {t:.10g} s"
            stop.signum = stop.signum or signal.SIGINT
        finally:
            ended = self._terminate()
        if completed and ended is not None:  # FMI 2.0 4.2.4: an error status ends the run
            completed, reason = False, ended
        if not completed and stop.signum is not None and k == final:
            reason = f"interrupted ({stop.describe()}) at t = {t:.10g} s"
        results, results_file = self._collect()
        failure = next((o.write_failure for o in observers
                        if getattr(o, "write_failure", None)), None)
        if failure is not None and completed:  # the last block did not go into the file
            completed, reason = False, failure
        self._free()
        wall = time.perf_counter() - wall0  # the run from loading its FMUs to freeing them
        result = RunResult(
            scenario=sc, results=results, completed=completed, stop_reason=reason,
            stop_time_reached=(ended_at if ended_at is not None else t0 + k * h if completed
                               else t), steps=k, wall_time=wall,
            controller=self.controller.describe() if self.controller else None,
            initial_state=self.initial_state,
            rejected_steps=getattr(self.algorithm, "rejected", 0), results_file=results_file,
            interrupted=stop.signum if reason.startswith("interrupted") else None,
            stop_request=stop.signum,
            stepper="native" if native is not None else "python",
            components={n: str(p) for n, p in self.system.components.items()},
            start_values=dict(getattr(self, "applied_start_values", {})),
            algorithm_stats=run_stats(self))
        if not completed:  # the caller says it to the user (the CLI in one line)
            log.info("run stopped: %s", reason)
        for obs in observers:  # writing files is not part of the run's time
            obs.simulation_ended(result)
        return result

    def _native_failure(self, k: int) -> StepFailure:
        """The failure the native stepper stopped on in the step from point k."""
        native, sc = self.native, self.scenario
        t = sc.start_time + k * sc.step_size
        if native.failure.call == 2 and native.failure.status == DISCARD:
            return discarded(native.ports_py[native.failure.port], t)
        after_step = native.failure.call in (0, 3)  # reading outputs of t_k+1
        message, instance = native.describe_failure(t + after_step * sc.step_size)
        return StepFailure(message, instance)

    def _record_end(self, k: int, t_end: float, native_recorder) -> None:
        """The row where an FMU ended the simulation inside the step from point k (at its
        last successful time, after point k): every output read again, recorded as the
        last point. Components that completed the step hold their values at t_k + h."""
        t_k = self.scenario.start_time + k * self.scenario.step_size
        if not t_end > t_k:
            return  # it ended at t_k: that row is recorded already
        for p in self.bus.ports.values():
            read_outputs(p, t_end)
        self.final_k = k + 1
        for obs in self.observers:
            if hasattr(obs, "native_spec"):  # the recorders (a row off the time grid)
                obs.step_complete(k + 1, t_end)

    def _collect(self):
        """(results in memory or None, the file they were streamed to or None)."""
        for obs in self.observers:
            if hasattr(obs, "results"):
                data = obs.results()
                return data, getattr(obs, "stream_to", None)
        return np.zeros(0, dtype=[("time", float)]), None

    def _terminate(self) -> str | None:
        """fmi2Terminate every instance; the first failure's description, or None."""
        failure = None
        for s in self.slaves.values():
            call_marker.phase(f"{s.name}: fmi2Terminate")
            try:
                s.terminate()
            except Exception as err:  # a broken FMU must not hide the run's results
                log.warning("%s: terminate failed: %s", s.name, err)
                failure = failure or str(err)
        return failure

    def _free(self):
        for s in self.slaves.values():
            call_marker.phase(f"{s.name}: fmi2FreeInstance")
            try:
                s.free()
            except Exception as err:
                log.warning("%s: free failed: %s", s.name, err)
        self.slaves.clear()
        call_marker.phase("writing the run's files")


def fit_or_refuse(scenario: Scenario, system):
    """The fitted system (fitting.fit_system), or a ScenarioError with every problem: the
    same words `robocosim check` prints."""
    from ..system.fitting import compatibility_report, fit_system

    fit = fit_system(system, scenario.replace, scenario.ports, scenario)
    _, problems = compatibility_report(scenario, system, fit)
    if problems:
        more = f" (and {len(problems) - 1} more: robocosim check lists them)" \
            if len(problems) > 1 else ""
        raise ScenarioError(problems[0] + more)
    for warning in fit.warnings:  # allowed by the standard, maybe not meant (fitting.Fit)
        log.warning("%s", warning)
    for note in fit.notes:  # what overrides or doubts an FMU's own word is worth a warning
        loud = any(w in note for w in ("declares", "shares valueReference", " defines '"))
        log.log(logging.WARNING if loud else logging.INFO, "%s", note)
    return fit


def _bad_commands(name, u, sig, n_u, n_sig, t) -> str:
    """Why a controller's (commands, signals) cannot be used: not sequences of numbers, or
    not as many as it declares."""
    import numbers

    for what, values, n in (("commands", u, n_u), ("signals", sig, n_sig)):
        try:
            items = list(values)
        except TypeError:
            return (f"controller '{name}' returned {what} {values!r:.60}, not a sequence of "
                    f"{n} numbers, at t = {t:.10g} s")
        wrong = [v for v in items if isinstance(v, bool) or not isinstance(v, numbers.Real)]
        if wrong:
            return (f"controller '{name}' returned {what} that are not numbers "
                    f"({wrong[0]!r:.40} of type {type(wrong[0]).__name__}) at t = {t:.10g} s")
        if len(items) != n:
            return (f"controller '{name}' returned {len(items)} {what}, not {n}, at "
                    f"t = {t:.10g} s")
    return f"controller '{name}' returned commands that cannot be used at t = {t:.10g} s"


def run_scenario(scenario: Scenario, observers=(), logging_on=True,
                 stepper: str = "auto", fit=None) -> RunResult:
    """Run with a time-series recorder (added unless given) and return the result.
    `fit`: the scenario's fit to its system, when the caller has it (studies.worker_cache)."""
    from ..core.observers import TimeSeriesRecorder

    if not any(isinstance(o, TimeSeriesRecorder) for o in observers):
        observers = [TimeSeriesRecorder(scenario.record_every), *observers]
    return Execution(scenario, observers, logging_on, stepper, fit=fit).run()


__all__ = ["Execution", "RobocosimError", "RunResult", "run_scenario"]
