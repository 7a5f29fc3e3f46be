"""``task_space_sampled``: the task-space law of Simulation 2 designed for its sample period.

The paper's law (eqs. 32-39, 16, 44-45) is a continuous-time design evaluated every h.
What breaks first as h grows is not the current loop (L/R = 25 ms is long against
1 ms) but the velocity loop: i_d = lambda S + delta S / (|S| + eps) has the slope
lambda + delta/eps = 29 A s/rad, which times H on the arm's lightest inertia along the
circle (0.021 to 0.070 kg m^2, the smaller eigenvalue of D) is a velocity loop of 4000
to 14000 rad/s, beyond what 1 ms (or one sample of current lag) carries. Measured at
1 ms: lambda = 4 alone (robust = false) oscillates at 1400 V in the monolithic
reference and diverges in the co-simulation; lambda = 1 is stable. This law keeps the
paper's sliding variable and reference and redesigns what acts on them in discrete
time, each ingredient a switch:

- ``current_loop = "zoh"``: the motor's exact zero-order-hold model (sampled_model)
  inverted: u[k] brings i to  sigma i[k] + (1 - sigma) i_d[k]  at t[k+1],
  sigma = exp(-current_bandwidth h) (inf: deadbeat, sigma = 0). ``"backward"``:
  eq. (16) as the paper, di_d/dt by a backward difference, gamma and tau_m of (45).
- ``sliding = "discrete"``: a discrete-time sliding surface. The reaching law
  S[k+1] = rho S[k]  (rho = exp(-velocity_bandwidth h)) solved for the current with
  the nominal inertia D_hat:
      i_d = H^-1 (D_hat (dr_hat + (1 - rho)/h S) + C_hat qd + g_hat) + d_hat + tau_rl
  i.e. eq. (39) with lambda replaced by the inertia-scaled, sample-rate-sized gain
  (1 - rho) D_hat / (h H). tau_rl is eq. (44) with its boundary layer widened to the
  sample rate: eps = max(eps_n, delta_n h H / (robust_gain_budget m_hat)), so that its
  slope adds at most ``robust_gain_budget`` to the per-sample loop gain.
  ``"continuous"``: eq. (39) as the paper (lambda S + tau_rl with eps_n).
- ``delay_compensation``: the current set at t[k] arrives at t[k+1]; the law places
  the pole on S[k+2] from the predicted w[k+1] (one sample ahead) instead of on
  S[k+1]: S and r_hat in the law above are taken at t[k+1] (w[k+1] from the nominal
  arm with the measured current and d_hat, r_hat + h dr_hat), and the share of i_d that
  acts within this period already is solved for (_desired_current).
- ``dynamics = "nominal"``: D_hat(q), C_hat, g_hat of the nominal arm (lengths times
  length_factor); ``"none"``: a constant diagonal inertia (each joint's smallest d_jj),
  no C_hat, g_hat.
- ``observer``: a disturbance observer for the lumped mismatch d in current units
  (T_d of eq. 49, the arm's and the kinematics' model errors):
      d_raw[k] = i_mean[k-1] - H^-1 (D_hat (w[k] - w[k-1]) / h + n_hat[k-1]),
      d_hat[k] = d_hat[k-1] + (1 - exp(-observer_bandwidth h)) (d_raw[k] - d_hat[k-1]).

The law knows what task_space knows: the nominal lengths (length_factor), the nominal
motor (motor_factor times the paper's L, R, Kb), H, and the same measurements
(``inputs``). i_mean = (i[k] + i[k+1]) / 2 is the current the arm feels over a period
(TORQUE_RAMP).
"""

from __future__ import annotations

import math

from robocosim.models.kinematics import jacobian_dot_entries

from .laws import TaskSpaceVoltageLaw
from .params import Bool, Choice, Float
from .robust import robust_term
from .sampled_model import DiscreteMotor, NominalArm, mat_vec, solve2

CURRENT_LOOPS = ("zoh", "backward")
SLIDING = ("discrete", "continuous")
#: share of a period's current change the arm feels within that period: the current
#: ramps (L/R >> h), so its mean is half-way. 0 (the torque held, as a co-simulation
#: step equal to the period holds it) gives the same metrics to 1 % at 1 ms (measured).
TORQUE_RAMP = 0.5


class TaskSpaceSampledLaw(TaskSpaceVoltageLaw):
    """Simulation 2's law redesigned for its sample period (see the module docstring).

    From TaskSpaceVoltageLaw it takes its parameters (checked there, with eq. 25), the
    nominal model and the initial state; the step is its own.
    """

    name = "task_space_sampled"
    PARAMETERS = {
        **TaskSpaceVoltageLaw.PARAMETERS,
        "dynamics": Choice("nominal", ("none", "nominal"),
                           "nominal arm dynamics D_hat, C_hat, g_hat (none: a constant "
                           "diagonal inertia)"),
        "current_loop": Choice("zoh", CURRENT_LOOPS,
                               "zoh: exact ZOH current control; backward: eq. (16)"),
        "current_bandwidth": Float(1000.0, "ZOH current loop: pole exp(-bandwidth h) "
                                   "[rad/s]; inf: deadbeat", minimum=0, strict=True,
                                   allow_inf=True),
        "sliding": Choice("discrete", SLIDING,
                          "discrete: reaching law S[k+1] = rho S[k]; continuous: eq. (39)"),
        "velocity_bandwidth": Float(250.0, "rho = exp(-bandwidth h) of the reaching law "
                                    "[rad/s]", minimum=0, strict=True),
        "robust_gain_budget": Float(0.1, "largest per-sample loop gain tau_rl may add "
                                    "(sizes its boundary layer)", minimum=0, strict=True),
        "delay_compensation": Bool(True, "place the pole on S[k+2] from the predicted w[k+1]"),
        "observer": Bool(True, "disturbance observer d_hat"),
        "observer_bandwidth": Float(150.0, "disturbance observer bandwidth [rad/s]",
                                    minimum=0, strict=True),
    }

    #: parameter -> (the setting under which it is unused, its value there): a value given
    #: for an ingredient switched off would change nothing, so it is refused by name
    UNUSED_WHEN = {**TaskSpaceVoltageLaw.UNUSED_WHEN, "lambda": [("sliding", ("discrete",))],
                   "observer_bandwidth": [("observer", (False,))],
                   "current_bandwidth": [("current_loop", ("backward",))],
                   # eq. (16)'s gain and tau_m act in the backward current loop only
                   "gamma": [("current_loop", ("zoh",))],
                   "delta_m": [("current_loop", ("zoh",))],
                   "eps_m": [*TaskSpaceVoltageLaw.UNUSED_WHEN["eps_m"],
                             ("current_loop", ("zoh",))]}

    def __init__(self, dt: float, **params):
        super().__init__(dt, **params)  # refuses a parameter UNUSED_WHEN says is unused
        p, h = self.params, self.dt
        self.current_loop, self.sliding = p["current_loop"], p["sliding"]
        self.sigma = math.exp(-p["current_bandwidth"] * h)  # 0 for inf: deadbeat
        self.rho = math.exp(-p["velocity_bandwidth"] * h)
        self.predict, self.observe = p["delay_compensation"], p["observer"]
        self.alpha = 1.0 - math.exp(-p["observer_bandwidth"] * h)
        self.motor_zoh = DiscreteMotor.of(self.nominal.motor_hat, h)
        self.L_hat, self.R_hat, self.Kb_hat = (tuple(getattr(self.nominal.motor_hat, n))
                                               for n in ("L", "R", "Kb"))
        self.arm = NominalArm(self.nominal.arm_hat, known=p["dynamics"] == "nominal")
        self.H = tuple(self.nominal.motor.H)
        self.beta, self.lam, self.gamma = p["beta"], p["lambda"], p["gamma"]
        self.delta_n = p["delta_n"] if p["robust"] else 0.0
        self.eps_n, self.delta_m, self.eps_m = p["eps_n"], p["delta_m"], p["eps_m"]
        # tau_rl's slope delta/eps adds at most robust_gain_budget to the per-sample gain
        # h H (delta/eps) / m_hat of the velocity loop (m_hat: the lightest inertia)
        self.eps_sampled = max(self.eps_n, self.delta_n * h * max(self.H)
                               / (p["robust_gain_budget"] * self.arm.inertia_floor))
        self.reset()

    def reset(self):
        self._prev = None  # (w, i, n_hat) at the previous sample, for the observer
        self._prev_id = None  # i_d at the previous sample, for eq. (16)
        self.d_hat = (0.0, 0.0)

    def describe(self) -> dict:
        return {**super().describe(), "rho": self.rho, "eps_sampled": self.eps_sampled}

    def step(self, t, y):
        q1, q2, w1, w2, x, yy, vx, vy, i1, i2 = y
        q, w, i = (q1, q2), (w1, w2), (i1, i2)
        ref = self.nominal.reference(t)
        r, dr = self._sliding_reference(ref, (x, yy), (vx, vy))
        D, n = self.arm.inertia(q2), self.arm.bias(q, w)
        self._observe(w, i, D)
        self._prev = (w, i, n)
        i_d = self._desired_current(r, dr, w, i, D, n)
        u = self._clip(self._voltage_for(i_d, i, w, D, n))
        Xd, q_hat = ref[0], ref[3]
        return u, (Xd[0], Xd[1], q_hat[0], q_hat[1], i_d[0], i_d[1])

    # -- the reference: eqs. (35), (37), always (the feedforward dr_hat is no dynamics) ----
    def _sliding_reference(self, ref, X, V):
        Xd, dXd, ddXd, q_hat, dq_hat, _, (a, b, c, d) = ref
        beta = self.beta
        v1, v2 = dXd[0] + beta * (Xd[0] - X[0]), dXd[1] + beta * (Xd[1] - X[1])
        r = (a * v1 + b * v2, c * v1 + d * v2)  # eq. (35)
        # d(J^-1)/dt = -J^-1 dJ J^-1, dJ along (q_hat_d, dq_hat_d)
        j = jacobian_dot_entries(q_hat[0], q_hat[1], dq_hat[0], dq_hat[1],
                                 self.nominal.l1_hat, self.nominal.l2_hat)
        w1, w2 = j[0] * r[0] + j[1] * r[1], j[2] * r[0] + j[3] * r[1]
        dv1 = beta * (dXd[0] - V[0]) + ddXd[0] - w1
        dv2 = beta * (dXd[1] - V[1]) + ddXd[1] - w2
        return r, (a * dv1 + b * dv2, c * dv1 + d * dv2)  # eq. (37)

    # -- the disturbance observer -----------------------------------------------------------
    def _observe(self, w, i, D):
        """d_hat from the last period's velocity change (first-order filter)."""
        if self._prev is None or not self.observe:
            return
        w0, i0, n0 = self._prev
        h, th, H = self.dt, TORQUE_RAMP, self.H
        acc = mat_vec(D, ((w[0] - w0[0]) / h, (w[1] - w0[1]) / h))
        raw = tuple(i0[k] + th * (i[k] - i0[k]) - (acc[k] + n0[k]) / H[k] for k in (0, 1))
        al = self.alpha
        self.d_hat = tuple(self.d_hat[k] + al * (raw[k] - self.d_hat[k]) for k in (0, 1))

    def _predicted_velocity(self, w, i, D, n, i_next):
        """w[k+1] from the nominal arm with the mean current of this period."""
        th, H, h, d_hat = TORQUE_RAMP, self.H, self.dt, self.d_hat
        f = tuple(H[k] * (i[k] + th * (i_next[k] - i[k]) - d_hat[k]) - n[k] for k in (0, 1))
        a = solve2(D, f)
        return (w[0] + h * a[0], w[1] + h * a[1])

    # -- the desired current: the velocity loop -----------------------------------------------
    def _desired_current(self, r, dr, w, i, D, n):
        h, H, d_hat = self.dt, self.H, self.d_hat
        if self.predict:
            # S at t[k+1] with this period's current the measured one; the reference one
            # sample ahead along dr_hat
            w_at = self._predicted_velocity(w, i, D, n, i)
            r_at = (r[0] + h * dr[0], r[1] + h * dr[1])
        else:
            r_at, w_at = r, w
        s = (r_at[0] - w_at[0], r_at[1] - w_at[1])
        if self.sliding == "discrete":
            # the reaching law S[k+1] = rho S[k] solved with the nominal inertia
            k = (1.0 - self.rho) / h
            f = mat_vec(D, (dr[0] + k * s[0], dr[1] + k * s[1]))
            i_d = [(f[j] + n[j]) / H[j] + d_hat[j] for j in (0, 1)]
            if self.predict:
                # the new current already acts within this period (TORQUE_RAMP of its
                # change): the prediction above took the measured one; solve with it
                c = 1.0 + (1.0 - self.rho) * TORQUE_RAMP
                i_d = [(i_d[j] + (c - 1.0) * i[j]) / c for j in (0, 1)]
            eps = self.eps_sampled
        else:  # eq. (39) as the paper, with lambda and tau_rl's eps_n
            f = mat_vec(D, dr) if self.arm.known else (0.0, 0.0)
            i_d = [(f[j] + n[j]) / H[j] + d_hat[j] + self.lam * s[j] for j in (0, 1)]
            eps = self.eps_n
        t1, t2 = robust_term(s[0], s[1], self.delta_n, eps, self.form, self.nu)  # eq. (44)
        return (i_d[0] + t1, i_d[1] + t2)

    # -- the voltage: the current loop ----------------------------------------------------------
    def _voltage_for(self, i_d, i, w, D, n):
        if self.current_loop == "backward":
            return self._eq16(i_d, i, w)
        sg = self.sigma
        target = tuple(sg * i[k] + (1.0 - sg) * i_d[k] for k in (0, 1))
        w_next = self._predicted_velocity(w, i, D, n, target)
        w_mean = (0.5 * (w[0] + w_next[0]), 0.5 * (w[1] + w_next[1]))
        return self.motor_zoh.voltage(target, i, w_mean)

    def _eq16(self, i_d, i, w):
        """Eq. (16) with tau_m of eq. (45); di_d/dt by a backward difference (as laws.py)."""
        prev, h = self._prev_id, self.dt
        did = (0.0, 0.0) if prev is None else ((i_d[0] - prev[0]) / h, (i_d[1] - prev[1]) / h)
        self._prev_id = i_d
        e = (i[0] - i_d[0], i[1] - i_d[1])
        m = robust_term(e[0], e[1], self.delta_m, self.eps_m, self.form, self.nu)
        L, R, Kb, g = self.L_hat, self.R_hat, self.Kb_hat, self.gamma
        return tuple(L[k] * did[k] + R[k] * i[k] + Kb[k] * w[k] - g * e[k] - m[k]
                     for k in (0, 1))

    def _clip(self, u):
        """command_limit (a drive's saturation; off by default, as in the paper)."""
        m = self.params["command_limit"]
        return u if m == math.inf else tuple(min(m, max(-m, v)) for v in u)


__all__ = ["TaskSpaceSampledLaw"]
