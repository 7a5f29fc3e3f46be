"""A monolithic high-accuracy reference of the same closed loop.

The motor and arm equations (``robocosim.models``) integrated as one ODE
system with scipy's ``solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12) between
the controller's samples, the controller's commands held over each sample
period exactly as in the co-simulation. What differs from the co-simulation
is only what co-simulation adds: the coupling signals (tau, qd) held over a
communication step, and the FMUs' own integration. Available for the shipped
plants (instances ``motor`` and ``arm``).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
from robocosim.controllers import make_controller
from robocosim.models.arm import ArmParameters, make_accel_kernel
from robocosim.models.kinematics import fkine_xy, jacobian_entries
from robocosim.models.motor import MotorParameters
from scipy.integrate import solve_ivp

from ..common.errors import ScenarioError, SimulationError
from ..system.scenario import Scenario
from ..system.ssd import read_system

RTOL, ATOL = 1e-10, 1e-12
DIVERGED = 1e4  # |state| or |command| beyond this: the loop has diverged
_ARM_NAMES = ("l1", "l2", "lc1", "lc2", "m1", "m2", "I1", "I2", "g")


def _plant_parameters(sc: Scenario, has_motor: bool):
    arm_kw, _motor_kw = {}, {}
    dist = {"enabled": True, "scale": 1.0}
    start = {"q1_start": 0.0, "q2_start": 0.0, "qd1_start": 0.0, "qd2_start": 0.0,
             "i1_start": 0.0, "i2_start": 0.0, "substeps": 1}
    inputs = {"u1": 0.0, "u2": 0.0, "tau1": 0.0, "tau2": 0.0}
    defaults = MotorParameters()
    motor_vals = {f"{n}{k}": getattr(defaults, n)[k - 1] for n in ("L", "R", "Kb", "H")
                  for k in (1, 2)}
    for key, value in sc.start_values.items():
        inst, _, var = key.rpartition(".")
        if not inst and var in start:
            start[var] = value
        elif not inst and var in inputs:
            inputs[var] = value
        elif inst == "arm" and var in _ARM_NAMES:
            arm_kw[var] = float(value)
        elif inst == "arm" and var == "d12_as_printed":
            arm_kw[var] = bool(value)
        elif inst == "arm" and var in ("disturbance_enabled", "disturbance_scale"):
            dist["enabled" if var.endswith("enabled") else "scale"] = value
        elif inst == "arm" and var in start:
            start[var] = value
        elif inst == "motor" and var in motor_vals:
            motor_vals[var] = float(value)
        elif inst == "motor" and var in start:
            start[var] = value
        elif inst in ("arm", "motor") and var in inputs:
            inputs[var] = value
        else:
            raise ScenarioError(f"reference: start value '{key}' has no counterpart in the "
                                "monolithic model")
    motor = MotorParameters(**{n: (motor_vals[f"{n}1"], motor_vals[f"{n}2"])
                               for n in ("L", "R", "Kb", "H")}) if has_motor else None
    return ArmParameters(**arm_kw), motor, dist, start, inputs


def plant_system(sc: Scenario):
    """The system a run of `sc` steps: its SSD, with the component the Python controller
    replaces (``[controller] replaces``) taken out, as the run takes it out
    (python_controller.py)."""
    system = read_system(sc.system)
    if sc.controller_replaces:
        from ..system.python_controller import python_controller_in_place

        system = python_controller_in_place(system, sc.controller_replaces,
                                            str(sc.path or "scenario"))
    return system


def unmodelled(system) -> str:
    """Why the reference cannot model `system`'s components (not 'motor' and 'arm')."""
    other = [c for c in system.components if c not in ("motor", "arm")]
    hint = ("; a controller FMU: put robocosim's Python controller in its place with "
            "[controller] replaces = 'controller'" if "controller" in other else "")
    return (f"the monolithic model has no counterpart for component(s) "
            f"{', '.join(repr(c) for c in other) or 'none'} of {system.path} (it models the "
            f"instances 'motor' and 'arm'){hint}")


def modelled_plant(sc: Scenario):
    """The plant of `sc` (plant_system), refused by name where the monolithic model has no
    counterpart: components other than 'motor' and 'arm', a transformed connection."""
    system = plant_system(sc)
    if set(system.components) not in ({"arm"}, {"arm", "motor"}):
        raise ScenarioError(f"reference: {unmodelled(system)}")
    _refuse_other_models(sc, system)
    for c in system.connections:  # the ODE joins the plant's signals as they are; unit
        if c.transformed:  # conversions change no physics, a transformation does
            raise ScenarioError(f"reference: connection {c.start} -> {c.end} is "
                                f"transformed (x {c.factor:g} + {c.offset:g}); the "
                                "monolithic reference has no counterpart")
    return system


#: the models the monolithic reference integrates, by instance: robocosim's own FMUs of
#: eq. 1 (the motor, in FMI 2.0 and 3.0, and the vendor-style C motor of the same equations
#: in other units) and of eqs. 2, 46-49 (the arm), by their modelName
MODELLED = {"motor": {"Motor", "Motor3", "VendorMotor"}, "arm": {"TwoLinkArm"}}


def _refuse_other_models(sc: Scenario, system) -> None:
    """A component run by an FMU that is not one of the models the reference integrates
    (a [replace] by a motor of other physics): its cosim_error_mm would be the models'
    mismatch, reported as the co-simulation's error. Refused by name."""
    from ..core.fmu_check import check_fmu

    for inst, names in MODELLED.items():
        path = Path(sc.replace.get(inst, system.components.get(inst, "")))
        if inst not in system.components or not path.is_file():
            continue  # said elsewhere (the fit, the run)
        try:
            name = check_fmu(path).modelName
        except Exception:  # the run refuses the FMU in its own words
            continue
        if name not in names:
            raise ScenarioError(
                f"reference: component '{inst}' runs {path.name} (modelName '{name}'), not a "
                f"model the monolithic reference integrates ({', '.join(sorted(names))}): "
                "cosim_error_mm would measure the models' mismatch, not the co-simulation's "
                "error; run without --reference")


def check_reference(sc: Scenario) -> None:
    """Refuse, before a run, a `--reference` that could not honour `sc` exactly: the plant
    (modelled_plant) and every start value the run will apply (cosim_plant)."""
    system = modelled_plant(sc)
    _plant_parameters(cosim_plant(sc), "motor" in system.components)


class ReferenceLoop:
    """The closed loop as one ODE, advanced one controller period at a time (the
    controller samples the exact state, its commands held over the period); saved,
    restored and perturbed for the stability margin (studies/margin.py)."""

    def __init__(self, sc: Scenario):
        system = modelled_plant(sc)
        self.has_motor = has_motor = "motor" in system.components
        arm_p, motor_p, dist, start, inputs = _plant_parameters(sc, has_motor)
        qdd = make_accel_kernel(arm_p)
        amp = 40.0 * dist["scale"] if dist["enabled"] else 0.0
        td2 = 10.0 * dist["scale"] if dist["enabled"] else 0.0
        two_pi = 2.0 * math.pi
        self.controller = None
        if sc.controller:
            self.h = sc.step_size * sc.controller_decimation()
            # the true arm this model runs is the controller's plant, as in the run
            self.controller = make_controller(sc.controller, self.h, sc.controller_parameters,
                                              {"link_lengths": (arm_p.l1, arm_p.l2)},
                                              sc.base_dir)
            if sc.initial_from_controller:  # for the arm this model runs (as execution.py)
                lengths = (arm_p.l1, arm_p.l2)
                if sc.link_lengths_given and tuple(sc.link_lengths) != lengths:
                    raise ScenarioError(
                        f"reference: [initial_state] link_lengths = {list(sc.link_lengths)} "
                        f"but the arm runs with l1 = {arm_p.l1:g}, l2 = {arm_p.l2:g}")
                q0, qd0 = self.controller.initial_state(lengths)
                start.update(q1_start=q0[0], q2_start=q0[1], qd1_start=qd0[0],
                             qd2_start=qd0[1])
        else:
            self.h = sc.step_size
        x = [start["q1_start"], start["q2_start"], start["qd1_start"], start["qd2_start"]]
        if has_motor:
            x = [start["i1_start"], start["i2_start"], *x]
            L, R, Kb, H = motor_p.L, motor_p.R, motor_p.Kb, motor_p.H

            def rhs(t, s, u1, u2):
                i1, i2, q1, q2, w1, w2 = s
                r1 = H[0] * i1 - amp * math.sin(two_pi * t)  # eq. (2): tau = H i, minus Td
                a1, a2 = qdd(q1, q2, w1, w2, r1, H[1] * i2 - td2)
                return [(u1 - R[0] * i1 - Kb[0] * w1) / L[0],  # eq. (1)
                        (u2 - R[1] * i2 - Kb[1] * w2) / L[1], w1, w2, a1, a2]
        else:
            def rhs(t, s, u1, u2):
                q1, q2, w1, w2 = s
                a1, a2 = qdd(q1, q2, w1, w2, u1 - amp * math.sin(two_pi * t), u2 - td2)
                return [w1, w2, a1, a2]

        self.rhs, self.x = rhs, x
        self.l1, self.l2 = arm_p.l1, arm_p.l2
        self.t0, self.k, self.decimation = sc.start_time, 0, 1
        self.names = ["q1", "q2", "qd1", "qd2", "x", "y", "vx", "vy"]
        self.names += ["i1", "i2"] if has_motor else []
        c = self.controller
        self.cmd_names = list(c.outputs) if c else (["u1", "u2"] if has_motor
                                                    else ["tau1", "tau2"])
        self.sig_names = list(c.signals) if c else []
        self.u = [inputs[n] for n in self.cmd_names]
        self.sig = []
        self.kick = None  # a perturbation of the next sample's measurements (the margin)
        self.command_log = []  # the commands of every sample (the margin's scan reads it)

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.h

    def measurements(self) -> dict:
        if self.has_motor:
            i1, i2, q1, q2, w1, w2 = self.x
        else:
            q1, q2, w1, w2 = self.x
        l1, l2 = self.l1, self.l2
        px, py = fkine_xy(q1, q2, l1, l2)
        j = jacobian_entries(q1, q2, l1, l2)
        meas = {"q1": q1, "q2": q2, "qd1": w1, "qd2": w2, "x": px, "y": py,
                "vx": j[0] * w1 + j[1] * w2, "vy": j[2] * w1 + j[3] * w2}
        if self.has_motor:
            meas.update(i1=i1, i2=i2)
        return meas

    def outputs(self) -> np.ndarray:
        """What the controller measures, one vector (as the co-simulation's CosimLoop)."""
        meas = self.measurements()
        return np.array([meas[m] for m in self.controller.inputs])

    def sample(self) -> dict:
        """The controller's sample at t_k: its commands, held from now; the measurements."""
        meas = self.measurements()
        if self.controller is not None:
            y = tuple(meas[m] for m in self.controller.inputs)
            if self.kick is not None:
                y, self.kick = tuple(v + dv for v, dv in zip(y, self.kick)), None
            u, self.sig = self.controller.step(self.t, y)
            self.u = list(u)
            self.command_log.append(tuple(u))
        return meas

    def integrate(self) -> None:
        """The plant over one period under the held commands; SimulationError when the
        loop diverged or the integrator failed."""
        t = self.t
        if not all(math.isfinite(v) and abs(v) < DIVERGED for v in (*self.x, *self.u)):
            raise SimulationError(f"reference: the closed loop diverged at t = {t:.10g} s")
        sol = solve_ivp(self.rhs, (t, t + self.h), self.x, method="DOP853", rtol=RTOL,
                        atol=ATOL, args=tuple(self.u))
        if not sol.success:
            raise SimulationError(f"reference: integration failed at t = {t:.10g} s: "
                                  f"{sol.message}")
        self.x = list(sol.y[:, -1])
        self.k += 1

    def step(self) -> None:
        self.sample()
        self.integrate()

    def save(self):
        return (self.k, list(self.x), copy.deepcopy(self.controller), list(self.u),
                list(self.sig))

    def restore(self, saved) -> None:
        k, x, c, u, sig = saved
        self.k, self.x, self.u, self.sig, self.kick = k, list(x), list(u), list(sig), None
        self.controller = copy.deepcopy(c)

    def release(self, saved) -> None:
        pass

    def perturb(self, relative: float, scale) -> None:
        """The next sample reads every measurement y_j + (-1)^j relative scale_j."""
        self.kick = [(relative if j % 2 == 0 else -relative) * s for j, s in enumerate(scale)]

    def close(self) -> None:
        pass


def cosim_plant(sc: Scenario) -> Scenario:
    """`sc` with every start value a co-simulation run of it applies (the SSD's bindings,
    the controller's initial state, the scenario's), typed: the plant the co-simulation
    runs, as `robocosim run --reference` takes it from the run (its FMUs are loaded to
    learn them, and freed)."""
    from ..run.execution import Execution

    ex = Execution(sc, (), logging_on=False, stepper="python")
    try:
        ex._instantiate()
        ex.check_plant()
        values = ex._start_values()
    finally:
        ex._free()
    return sc.copy(start_values=dict(values), initial_from_controller=False)


def run_reference(sc: Scenario) -> np.ndarray:
    """The closed loop as one ODE; a structured array like the co-simulation's results."""
    loop = ReferenceLoop(sc)
    n = int(math.floor((sc.stop_time - sc.start_time) / loop.h + 1e-9))
    rows = []
    names = loop.names
    for k in range(n + 1):
        meas = loop.sample()
        rows.append([loop.t, *(meas[m] for m in names), *loop.u, *loop.sig])
        if k == n:
            break
        try:
            loop.integrate()
        except SimulationError:
            break  # the closed loop itself diverged: the reference ends here
    out = np.zeros(len(rows), dtype=[(c, float) for c in ["time", *names, *loop.cmd_names,
                                                           *loop.sig_names]])
    data = np.array(rows)
    for j, c in enumerate(out.dtype.names):
        out[c] = data[:, j]
    return out


def cosim_error_mm(cosim: np.ndarray, reference: np.ndarray) -> float:
    """max |X_cosim - X_ref| [mm] at the reference's times (the controller's samples)."""
    t = cosim["time"]
    idx = np.searchsorted(t, reference["time"] - 1e-12)
    ok = (idx < len(t))
    idx, ref = idx[ok], reference[ok]
    ok = np.abs(t[idx] - ref["time"]) <= 1e-9 * max(1.0, abs(t[-1]))
    idx, ref = idx[ok], ref[ok]
    e = np.hypot(cosim["x"][idx] - ref["x"], cosim["y"][idx] - ref["y"])
    return float(1e3 * np.max(e)) if len(e) else float("nan")
