"""The paper's control laws as discrete-time blocks (see the package table).

Every law is evaluated once per sample from the measurements at that instant.
di_d/dt in eq. (16) needs qdd, which is not measured; it is taken by a
backward difference of i_d over one controller period (zero at the first
sample), as NOTES.md asks us to state.
"""

from __future__ import annotations

import math
from math import hypot

from robocosim.models.arm import ArmParameters
from robocosim.models.kinematics import (
    WorkspaceError,
    ikine_angles,
    jacobian_dot_entries,
    jacobian_entries,
)
from robocosim.models.motor import MotorParameters
from robocosim.models.trajectory import Circle

from .base import DiscreteController, PlantNeed
from .metrics import PAPER_METRICS
from .nominal import DYNAMICS, NominalModel, PathTable, flat_reference, inv2
from .params import Bool, Choice, Float, Pair, check_parameters
from .robust import FORMS, robust_term

# measurement names (system output connectors) and command names (system inputs)
#: the units the paper's laws read and command their connectors in (an SSD that declares
#: another unit for one is refused: the values would pass unconverted)
UNITS = {"q1": "rad", "q2": "rad", "qd1": "rad/s", "qd2": "rad/s", "x": "m", "y": "m",
         "vx": "m/s", "vy": "m/s", "i1": "A", "i2": "A", "u1": "V", "u2": "V",
         "tau1": "N.m", "tau2": "N.m"}
JOINT = ("q1", "q2", "qd1", "qd2")
TASK = ("x", "y", "vx", "vy")
CURRENT = ("i1", "i2")
VOLTAGE = ("u1", "u2")
TORQUE = ("tau1", "tau2")
REFERENCE_SIGNALS = ("x_d", "y_d", "q1_d", "q2_d")
CURRENT_SIGNALS = ("i1_d", "i2_d")


def _json_ready(value):
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # "inf", "-inf"
    if isinstance(value, tuple):
        return list(value)
    return value


class PaperLaw(DiscreteController):
    """Parameters shared by all laws: nominal model, path, robust-term form.

    The plant: the true arm's link lengths (``PLANT``), from the arm FMU's parameters
    ``arm.l1``, ``arm.l2`` unless the scenario's [plant] table says otherwise. The
    nominal model's lengths are ``length_factor`` times them (eq. 33); its masses and
    centres of mass are the paper's (models.arm.ArmParameters). Made without a plant
    (the controller FMU, which knows no arm), the true arm is the paper's.
    """

    PLANT = {"link_lengths": PlantNeed("the true arm's link lengths l1, l2 (eq. 47)", 2, "m",
                                       ("arm.l1", "arm.l2"), positive=True)}
    METRICS = PAPER_METRICS  # Section 5's figures of merit (controllers/metrics.py)
    UNITS = UNITS  # what its inputs and outputs are in (the SSD's connectors must agree)

    #: parameter -> declared type and default (controllers/params.py); subclasses extend it
    PARAMETERS = {
        "length_factor": Float(1.1, "nominal link lengths / true ones (eq. 33)", minimum=0,
                               strict=True),
        "motor_factor": Float(0.9, "nominal L, R, Kb / true ones (eq. 16)", minimum=0,
                              strict=True),
        "dynamics": Choice("none", DYNAMICS, "nominal arm dynamics D_hat, C_hat, g_hat"),
        "elbow": Choice("up", ("up", "down"), "inverse-kinematics branch (up: q2 > 0)"),
        "path_centre": Pair((0.8, 1.0), "centre of the desired circle [m]"),
        "path_radius": Float(0.2, "radius of the desired circle [m]", minimum=0, strict=True),
        "path_period": Float(2.0, "period of the desired circle [s]", minimum=0, strict=True),
        "robust_form": Choice("boundary", FORMS, "form of the robust terms (controllers/robust)"),
        "nu": Float(0.0, "exponent of the eq31 form", minimum=0),
        # saturation of the commands (V, or N m for the torque law); off as in the paper
        "command_limit": Float(float("inf"), "command saturation (V or N m); inf: off",
                               minimum=0, strict=True, allow_inf=True),
    }

    #: parameter -> [(switch, the switch's values under which the parameter is not used)]:
    #: a value given for an ingredient switched off would change nothing, so it is
    #: refused by name (the eps_* boundary layers: no layer in the discontinuous form)
    UNUSED_WHEN = {"nu": [("robust_form", ("discontinuous", "boundary"))],
                   **{f"eps_{k}": [("robust_form", ("discontinuous",))] for k in "nm"}}

    def __init__(self, dt: float, plant: dict | None = None, **params):
        super().__init__(dt, plant)
        self.params = p = check_parameters(self.name, self.PARAMETERS, params)
        for name, rules in self.UNUSED_WHEN.items():
            for switch, off in rules:
                if name in params and name in self.PARAMETERS and p[switch] in off:
                    raise ValueError(f"controller '{self.name}' parameter {name} is not "
                                     f"used with {switch} = {p[switch]!r}: it would change "
                                     "nothing")
        for key in sorted(k for k in p if k.startswith("eps_")):
            if p[key] == 0.0 and p["robust_form"] != "discontinuous":
                raise ValueError(f"controller '{self.name}' parameter {key} = 0 with "
                                 f"robust_form = {p['robust_form']!r} divides by zero at "
                                 f"s = 0: use {key} > 0, or robust_form = "
                                 "'discontinuous' (no boundary layer: give it no eps_*)")
        cx, cy = p["path_centre"]
        l1, l2 = self.true_lengths()
        self.nominal = NominalModel(
            length_factor=float(p["length_factor"]), motor_factor=float(p["motor_factor"]),
            dynamics=p["dynamics"], elbow=p["elbow"], arm=ArmParameters().replace(l1=l1, l2=l2),
            path=Circle(cx, cy, float(p["path_radius"]), float(p["path_period"])))
        self.form, self.nu = p["robust_form"], float(p["nu"])
        self.limit = float(p["command_limit"])
        self.path_table = None  # PathTable of the run's sample times (plan_samples)
        # step()'s flat fast path stands for _task_sliding (with D_hat = C_hat = g_hat = 0)
        self._flat = type(self)._task_sliding is PaperLaw._task_sliding

    def plan_samples(self, t0: float, h: float, decimation: int) -> None:
        """The run samples at t_j = t0 + (j decimation) h: look the reference up there
        (PathTable) instead of computing it at every sample; other times still compute."""
        self.path_table = PathTable(self.nominal, t0, h, decimation)

    def _path(self, t):
        """NominalModel.reference(t) as a flat row (nominal.FLAT_REFERENCE)."""
        table = self.path_table
        if table is not None and table.model is self.nominal:
            row = table.row(t)
            if row is not None:
                return row
        return flat_reference(self.nominal, t)

    def true_lengths(self) -> tuple[float, float]:
        """(l1, l2) [m] of the true arm: the plant's, else the paper's."""
        if "link_lengths" in self.plant:
            l1, l2 = self.plant["link_lengths"]
            return float(l1), float(l2)
        return ArmParameters.l1, ArmParameters.l2

    def describe(self) -> dict:
        """Parameters for a run's metadata, strict-JSON ready: a non-finite float (the
        default command_limit = inf) is written as the text parse_parameter reads back;
        the true and the nominal link lengths the law runs with."""
        return {"name": self.name, "dt": self.dt,
                **{k: _json_ready(v) for k, v in self.params.items()},
                "true_link_lengths_m": list(self.true_lengths()),
                "nominal_link_lengths_m": [self.nominal.l1_hat, self.nominal.l2_hat]}

    def start_values(self) -> dict[str, float]:
        """q1_start, q2_start, qd1_start, qd2_start: the arm on the path (NOTES.md)."""
        q, qd = self.initial_state(self.true_lengths())
        return {"q1_start": q[0], "q2_start": q[1], "qd1_start": qd[0], "qd2_start": qd[1]}

    def check_plant(self, t0: float, starts: bool = True) -> None:
        """The path within the true arm's reach (the annulus |l1 - l2| <= |X| <= l1 + l2 of
        eq. 47), its start within the nominal model's, and (`starts`) an initial state."""
        path = self.nominal.path
        l1, l2 = self.true_lengths()
        d = math.hypot(path.cx, path.cy)
        far, near = d + path.radius, abs(d - path.radius)
        if far > l1 + l2 or near < abs(l1 - l2):
            bound = (f"reaches {far:.6g} m from the base, beyond l1 + l2 = {l1 + l2:.6g} m"
                     if far > l1 + l2 else
                     f"comes within {near:.6g} m of the base, inside |l1 - l2| = "
                     f"{abs(l1 - l2):.6g} m")
            raise ValueError(
                f"its path (centre ({path.cx:g}, {path.cy:g}) m, radius {path.radius:g} m) "
                f"{bound}: the arm (l1 = {l1:g} m, l2 = {l2:g} m) cannot follow it (see "
                "controller.path_centre, path_radius and the arm's l1, l2)")
        try:
            self.nominal.reference(t0)
        except WorkspaceError as err:
            raise ValueError(
                "the path's start is out of the reach of the controller's own model of the "
                f"arm: {err} (see controller.length_factor, path_centre, path_radius)"
                ) from None
        if not starts:
            return
        try:
            self.initial_state((l1, l2))
        except WorkspaceError as err:
            raise ValueError(
                f"its initial state is out of the arm's reach: {err} (see "
                "controller.path_centre, path_radius, length_factor and the arm's "
                "l1, l2)") from None
        except (ValueError, ArithmeticError) as err:
            raise ValueError(f"no initial state: {err}") from None

    def _saturate(self, u):
        """Commands clipped to +-command_limit (a drive's limit, NOTES.md); off by default."""
        m = self.limit
        if m == float("inf"):
            return u
        return (min(m, max(-m, u[0])), min(m, max(-m, u[1])))

    def _robust(self, s1, s2, delta, eps):
        return robust_term(s1, s2, delta, eps, self.form, self.nu)

    def _task_sliding(self, ref, X, V):
        """S_x (eq. 32/36), r_hat (35) and dr_hat (37) from the reference and X, dX/dt."""
        Xd, dXd, ddXd, qd_hat, dq_hat, _, (a, b, c, d) = ref
        beta = self.beta
        v1 = dXd[0] + beta * (Xd[0] - X[0])
        v2 = dXd[1] + beta * (Xd[1] - X[1])
        r1, r2 = a * v1 + b * v2, c * v1 + d * v2  # eq. (35)
        if self.nominal.dynamics == "none":
            return (r1, r2), (0.0, 0.0)
        # eq. (37): d(J^-1)/dt = -J^-1 dJ J^-1, dJ along (q_hat_d, dq_hat_d)
        j = jacobian_dot_entries(qd_hat[0], qd_hat[1], dq_hat[0], dq_hat[1],
                                 self.nominal.l1_hat, self.nominal.l2_hat)
        w1, w2 = j[0] * r1 + j[1] * r2, j[2] * r1 + j[3] * r2
        dv1 = beta * (dXd[0] - V[0]) + ddXd[0] - w1
        dv2 = beta * (dXd[1] - V[1]) + ddXd[1] - w2
        return (r1, r2), (a * dv1 + b * dv2, c * dv1 + d * dv2)

    def _task_initial_state(self, true_lengths):
        """Zero task-space error: X(0) = X_d(0), dX/dt(0) = dX_d/dt(0), true kinematics."""
        l1, l2 = true_lengths
        X, dX, _ = self.nominal.path(0.0)
        q = ikine_angles(X[0], X[1], l1, l2, self.nominal.elbow)
        a, b, c, d = inv2(*jacobian_entries(q[0], q[1], l1, l2))
        return q, (a * dX[0] + b * dX[1], c * dX[0] + d * dX[1])


class VoltageLaw(PaperLaw):
    """Desired current i_d (eq. 13 or 39) closed by the voltage law of eq. (16)."""

    PARAMETERS = {
        **PaperLaw.PARAMETERS,
        "lambda": Float(4.0, "gain on S of eq. (13)/(39)", minimum=0, strict=True),
        "gamma": Float(6.0, "current-error gain of eq. (16); eq. (25) needs > 1/(4 lambda)",
                       minimum=0, strict=True),
        "robust": Bool(True, "robust term tau_n of eq. (27)/(44) on (false: Fig. 8)"),
        "delta_n": Float(5.0, "bound delta of tau_n, eq. (27)/(44)", minimum=0),
        "eps_n": Float(0.2, "boundary layer of tau_n", minimum=0),
        "delta_m": Float(1.0, "bound delta of tau_m, eq. (28)/(45)", minimum=0),
        "eps_m": Float(0.05, "boundary layer of tau_m", minimum=0),
    }
    outputs = VOLTAGE
    signals = REFERENCE_SIGNALS + CURRENT_SIGNALS
    UNUSED_WHEN = {**PaperLaw.UNUSED_WHEN,  # robust = false: no tau_n at all (Fig. 8)
                   "delta_n": [("robust", (False,))],
                   "eps_n": [*PaperLaw.UNUSED_WHEN["eps_n"], ("robust", (False,))]}

    def __init__(self, dt: float, **params):
        super().__init__(dt, **params)
        p = self.params
        self.lam, self.gamma = float(p["lambda"]), float(p["gamma"])
        if self.gamma <= 0.25 / self.lam:  # eq. (25): Q > 0 needs gamma > lambda^-1 / 4
            raise ValueError(f"gains violate eq. (25): gamma = {self.gamma} must exceed "
                             f"1/(4 lambda) = {0.25 / self.lam:.4g}")
        self.delta_n = float(p["delta_n"]) if p["robust"] else 0.0
        self.eps_n, self.delta_m, self.eps_m = (float(p[k]) for k in ("eps_n", "delta_m",
                                                                      "eps_m"))
        m: MotorParameters = self.nominal.motor_hat
        self.L_hat, self.R_hat, self.Kb_hat = m.L, m.R, m.Kb
        self.reset()

    def reset(self):
        self._prev_id = None

    def _voltage(self, i_d, i, qd):
        """Eq. (16) with tau_m of eq. (28)/(45); di_d/dt by backward difference."""
        if self._prev_id is None:
            did1 = did2 = 0.0
        else:
            did1 = (i_d[0] - self._prev_id[0]) / self.dt
            did2 = (i_d[1] - self._prev_id[1]) / self.dt
        self._prev_id = i_d
        e1, e2 = i[0] - i_d[0], i[1] - i_d[1]
        m1, m2 = self._robust(e1, e2, self.delta_m, self.eps_m)  # tau_m = -delta e/|e|
        L, R, Kb, g = self.L_hat, self.R_hat, self.Kb_hat, self.gamma
        return (L[0] * did1 + R[0] * i[0] + Kb[0] * qd[0] - g * e1 - m1,
                L[1] * did2 + R[1] * i[1] + Kb[1] * qd[1] - g * e2 - m2)


class JointSpaceVoltageLaw(VoltageLaw):
    """Simulation 1: eqs. (10)-(13), (16), (27)-(28), reference q_hat_d of eq. (33)."""

    name = "joint_space"
    PARAMETERS = {**VoltageLaw.PARAMETERS,
                  "alpha": Float(120.0, "joint error gain of eq. (10)", minimum=0, strict=True)}
    inputs = JOINT + CURRENT

    def __init__(self, dt: float, **params):
        super().__init__(dt, **params)
        self.alpha = float(self.params["alpha"])

    def step(self, t, y):
        q1, q2, w1, w2, i1, i2 = y
        x_d, y_d, _, _, _, _, qd1, qd2, dqd1, dqd2, ddqd1, ddqd2, *_ = self._path(t)
        Xd = (x_d, y_d)
        al = self.alpha
        e1, e2 = qd1 - q1, qd2 - q2
        s1, s2 = dqd1 - w1 + al * e1, dqd2 - w2 + al * e2  # eq. (10)
        r = (dqd1 + al * e1, dqd2 + al * e2)  # eq. (11)
        dr = (ddqd1 + al * (dqd1 - w1), ddqd2 + al * (dqd2 - w2))
        n1, n2 = self._robust(s1, s2, self.delta_n, self.eps_n)  # eq. (27)
        f1, f2 = self.nominal.dynamics_current((q1, q2), (w1, w2), r, dr)
        i_d = (f1 + self.lam * s1 + n1, f2 + self.lam * s2 + n2)  # eq. (13)
        u = self._saturate(self._voltage(i_d, (i1, i2), (w1, w2)))  # eq. (16)
        return u, (Xd[0], Xd[1], qd1, qd2, i_d[0], i_d[1])

    def initial_state(self, true_lengths):
        """Zero joint-space error: q(0) = q_hat_d(0), qd(0) = dq_hat_d/dt(0)."""
        _, _, _, q, dq, _, _ = self.nominal.reference(0.0)
        return q, dq


class TaskSpaceVoltageLaw(VoltageLaw):
    """Simulation 2: eqs. (32)-(39), (16), (44)-(45)."""

    name = "task_space"
    PARAMETERS = {**VoltageLaw.PARAMETERS,
                  "beta": Float(100.0, "task error gain of eq. (32)", minimum=0, strict=True)}
    inputs = JOINT + TASK + CURRENT

    def __init__(self, dt: float, **params):
        super().__init__(dt, **params)
        self.beta = float(self.params["beta"])
        cls = type(self)
        self._written_out = (self.form == "boundary" and cls._robust is PaperLaw._robust
                             and cls._voltage is VoltageLaw._voltage)

    def step(self, t, y):
        if self._flat and self.nominal.dynamics == "none":
            return self._step_flat(t, y)
        q1, q2, w1, w2, x, yy, vx, vy, i1, i2 = y
        ref = self.nominal.reference(t)
        r, dr = self._task_sliding(ref, (x, yy), (vx, vy))
        s1, s2 = r[0] - w1, r[1] - w2  # eq. (36)
        n1, n2 = self._robust(s1, s2, self.delta_n, self.eps_n)  # eq. (44)
        f1, f2 = self.nominal.dynamics_current((q1, q2), (w1, w2), r, dr)
        i_d = (f1 + self.lam * s1 + n1, f2 + self.lam * s2 + n2)  # eq. (39)
        u = self._saturate(self._voltage(i_d, (i1, i2), (w1, w2)))  # eq. (16)
        Xd, q_hat = ref[0], ref[3]
        return u, (Xd[0], Xd[1], q_hat[0], q_hat[1], i_d[0], i_d[1])

    def _step_flat(self, t, y):
        """step() with dynamics = "none", the reference as a flat row: the same operations
        in the same order as _task_sliding and the general step (results to the bit).
        With the class's own _robust, _voltage and _saturate and the boundary form, those
        are written out here too (robust.robust_term, eq. 16), in their order."""
        q1, q2, w1, w2, x, yy, vx, vy, i1, i2 = y
        table = self.path_table
        row = table.row(t) if table is not None and table.model is self.nominal else None
        if row is None:
            row = flat_reference(self.nominal, t)
        x_d, y_d, vx_d, vy_d, _, _, q1_d, q2_d, _, _, _, _, a, b, c, d = row
        beta = self.beta
        v1 = vx_d + beta * (x_d - x)
        v2 = vy_d + beta * (y_d - yy)
        r1, r2 = a * v1 + b * v2, c * v1 + d * v2  # eq. (35)
        s1, s2 = r1 - w1, r2 - w2  # eq. (36)
        lam = self.lam
        if not self._written_out:
            n1, n2 = self._robust(s1, s2, self.delta_n, self.eps_n)  # eq. (44)
            i_d = (0.0 + lam * s1 + n1, 0.0 + lam * s2 + n2)  # eq. (39), no D_hat, C_hat, g_hat
            u = self._saturate(self._voltage(i_d, (i1, i2), (w1, w2)))  # eq. (16)
            return u, (x_d, y_d, q1_d, q2_d, i_d[0], i_d[1])
        k = self.delta_n / (hypot(s1, s2) + self.eps_n)  # eq. (44), boundary form
        id1, id2 = 0.0 + lam * s1 + k * s1, 0.0 + lam * s2 + k * s2  # eq. (39)
        prev = self._prev_id  # eq. (16): di_d/dt by backward difference
        if prev is None:
            did1 = did2 = 0.0
        else:
            did1 = (id1 - prev[0]) / self.dt
            did2 = (id2 - prev[1]) / self.dt
        self._prev_id = (id1, id2)
        e1, e2 = i1 - id1, i2 - id2
        m = self.delta_m / (hypot(e1, e2) + self.eps_m)  # tau_m of eq. (45)
        L, R, Kb, g = self.L_hat, self.R_hat, self.Kb_hat, self.gamma
        u = (L[0] * did1 + R[0] * i1 + Kb[0] * w1 - g * e1 - m * e1,
             L[1] * did2 + R[1] * i2 + Kb[1] * w2 - g * e2 - m * e2)
        return self._saturate(u), (x_d, y_d, q1_d, q2_d, id1, id2)

    def initial_state(self, true_lengths):
        return self._task_initial_state(true_lengths)


class TorqueTaskSpaceLaw(PaperLaw):
    """Eq. (50): tau = D_hat dr + C_hat r + g_hat + lambda S_x + tau_n, on a torque-input arm."""

    name = "torque_task_space"
    PARAMETERS = {
        **PaperLaw.PARAMETERS,
        "beta": Float(100.0, "task error gain of eq. (32)", minimum=0, strict=True),
        "lambda": Float(10.0, "gain on S_x of eq. (50)", minimum=0, strict=True),
        "delta_n": Float(50.0, "bound delta of tau_n [N m]", minimum=0),
        "eps_n": Float(0.2, "boundary layer of tau_n", minimum=0),
        "robust": Bool(True, "robust term tau_n on"),
    }
    inputs = JOINT + TASK
    outputs = TORQUE
    signals = REFERENCE_SIGNALS
    UNUSED_WHEN = {**PaperLaw.UNUSED_WHEN, "delta_n": [("robust", (False,))],
                   "eps_n": [*PaperLaw.UNUSED_WHEN["eps_n"], ("robust", (False,))]}

    def __init__(self, dt: float, **params):
        super().__init__(dt, **params)
        p = self.params
        self.beta, self.lam = float(p["beta"]), float(p["lambda"])
        self.delta_n = float(p["delta_n"]) if p["robust"] else 0.0
        self.eps_n = float(p["eps_n"])

    def torque(self, t, y):
        q1, q2, w1, w2, x, yy, vx, vy = y[:8]
        ref = self.nominal.reference(t)
        r, dr = self._task_sliding(ref, (x, yy), (vx, vy))
        s1, s2 = r[0] - w1, r[1] - w2  # eq. (36)
        n1, n2 = self._robust(s1, s2, self.delta_n, self.eps_n)
        f1, f2 = self.nominal.dynamics_torque((q1, q2), (w1, w2), r, dr)
        return (f1 + self.lam * s1 + n1, f2 + self.lam * s2 + n2), ref  # eq. (50)

    def step(self, t, y):
        tau, ref = self.torque(t, y)
        return self._saturate(tau), (ref[0][0], ref[0][1], ref[3][0], ref[3][1])

    def initial_state(self, true_lengths):
        return self._task_initial_state(true_lengths)


class TorqueLawOnMotors(TorqueTaskSpaceLaw):
    """Eq. (51): the torque law of eq. (50) given to the motors as u = K_tau^-1 tau.

    K_tau = H R^-1 per channel (the motor's standstill steady state, NOTES.md);
    the desired current it implies is i_d = H^-1 tau.
    """

    name = "torque_on_motors"
    PARAMETERS = {**TorqueTaskSpaceLaw.PARAMETERS,
                  "k_tau": Pair((10.0, 10.0), "K_tau = H R^-1 per channel [N m/V], eq. (51)",
                                minimum=0, strict=True)}
    outputs = VOLTAGE
    signals = REFERENCE_SIGNALS + CURRENT_SIGNALS

    def __init__(self, dt: float, **params):
        super().__init__(dt, **params)
        self.k_tau = list(self.params["k_tau"])
        self.H = self.nominal.motor.H

    def step(self, t, y):
        tau, ref = self.torque(t, y)
        u = self._saturate((tau[0] / self.k_tau[0], tau[1] / self.k_tau[1]))  # eq. (51)
        return u, (ref[0][0], ref[0][1], ref[3][0], ref[3][1],
                   tau[0] / self.H[0], tau[1] / self.H[1])


__all__ = ["JointSpaceVoltageLaw", "TaskSpaceVoltageLaw", "TorqueLawOnMotors", "TorqueTaskSpaceLaw"]
