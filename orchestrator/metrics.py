"""Figures of merit of a run, computed from its recorded signals.

Task error |X_d - X| uses the system outputs x, y and the controller's x_d,
y_d; joint error |q_d - q| the controller's joint reference q1_d, q2_d
(q_hat_d of eq. 33); current error |i - i_d| its desired currents. A metric
whose signals a run does not have is None.
"""

from __future__ import annotations

import math

import numpy as np

CURRENT_SETTLING_S = 0.05  # "after the first 50 ms" (issue 4)


def _has(r, *names):
    return r.dtype.names is not None and all(n in r.dtype.names for n in names) and len(r) > 0


def _norm(r, a, b, a_ref, b_ref):
    return np.hypot(r[a_ref] - r[a], r[b_ref] - r[b])


def _max(v):
    return float(np.nanmax(v)) if len(v) else None


def _rms(v):
    return float(math.sqrt(np.nanmean(v**2))) if len(v) else None


def compute_metrics(result) -> dict:
    r = result.results
    m = {}
    if _has(r, "x", "y", "x_d", "y_d"):
        e = 1e3 * _norm(r, "x", "y", "x_d", "y_d")
        t = r["time"]
        mid = t[0] + 0.5 * (t[-1] - t[0])
        m.update(max_task_error_mm=_max(e), min_task_error_mm=float(np.nanmin(e)),
                 rms_task_error_mm=_rms(e),
                 final_task_error_mm=float(e[-1]),
                 rms_task_error_first_half_mm=_rms(e[t <= mid]),
                 rms_task_error_second_half_mm=_rms(e[t > mid]))
    else:
        m.update(max_task_error_mm=None, rms_task_error_mm=None, final_task_error_mm=None)
    m["max_joint_error_mrad"] = (_max(1e3 * _norm(r, "q1", "q2", "q1_d", "q2_d"))
                                 if _has(r, "q1", "q2", "q1_d", "q2_d") else None)
    m["max_voltage_V"] = (_max(np.maximum(abs(r["u1"]), abs(r["u2"])))
                          if _has(r, "u1", "u2") else None)
    m["max_current_A"] = (_max(np.maximum(abs(r["i1"]), abs(r["i2"])))
                          if _has(r, "i1", "i2") else None)
    if _has(r, "i1", "i2", "i1_d", "i2_d"):
        e = _norm(r, "i1", "i2", "i1_d", "i2_d")
        m["max_current_error_A"] = _max(e)
        late = r["time"] >= r["time"][0] + CURRENT_SETTLING_S
        m["max_current_error_after_50ms_A"] = _max(e[late]) if late.any() else None
    else:
        m["max_current_error_A"] = m["max_current_error_after_50ms_A"] = None
    m.update(completed=bool(result.completed), stop_reason=result.stop_reason,
             stop_time_reached_s=float(result.stop_time_reached), steps=int(result.steps),
             wall_time_s=float(result.wall_time),
             rejected_steps=int(getattr(result, "rejected_steps", 0)))
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in m.items()}
