"""The one stability verdict of a run: every place that says "stable" reads it from here.

A run is judged by the thresholds the sweep has always used and, where it was measured, by
its stability margin (studies/margin.py: minus the growth rate of a small kick, > 0
stable). In this order, the first that applies decides:

1. the run did not complete: unstable (``stable`` False), its stop reason said;
2. a metric is not finite: unstable;
3. a threshold is exceeded: unstable; the reason names the signal, its value, the
   threshold (current error after the first 50 ms, then the largest voltage, then the
   task error: a current loop that starts to oscillate breaks the first well before the
   last);
4. the margin was measured and is <= 0, or could not be measured because the loop was
   already oscillating (or the run failed inside a window): unstable;
5. the run has motor currents but ended before 50 ms: not judged (``stable`` None), the
   current loop's settling is not over;
6. otherwise stable, the reason saying whether the margin confirmed it or why there is
   none (too short a run, no Python controller to kick).

The verdict reads a run's metrics (metrics.json) or a study's row (runs.csv) alike: the
same keys (``max_current_error_after_50ms_A``, ``stability_margin``, ``margin_error``, ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: a margin_error that says the margin does not apply (no Python controller to kick, an FMU
#: without state get/set): the run is judged by the thresholds alone, not called unstable
NOT_APPLICABLE = "not applicable: "
#: a margin_error that says no margin was measured at all (not asked for, too short)
NOT_MEASURED = "no margin"
#: a margin a stop request cut short (Ctrl-C, SIGTERM): no verdict, not the thresholds'
INTERRUPTED = NOT_MEASURED + ": interrupted"


def _positive_finite(value: float, option: str) -> None:
    from ..common.errors import ScenarioError

    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ScenarioError(f"{option} {value}: must be a finite number > 0")


@dataclass(frozen=True)
class Verdict:
    stable: bool | None  # None: not judged (too short a run)
    reason: str  # "|i - i_d| after 50 ms 5.96 A > 1 A", "margin -197 1/s <= 0 at t = ..."
    #: what decided it: "completed", "finite", a metric's key, "stability_margin", or ""
    signal: str = ""
    value: float | None = None
    threshold: float | None = None

    @property
    def word(self) -> str:
        return {True: "stable", False: "UNSTABLE", None: "NOT JUDGED"}[self.stable]

    def line(self) -> str:
        """The summary's first line: ``UNSTABLE: |i - i_d| after 50 ms 5.96 A > 1 A``."""
        return f"{self.word}: {self.reason}"

    def as_dict(self) -> dict:
        return {"stable": self.stable, "stability_reason": self.reason,
                "stability_signal": self.signal or None, "stability_value": self.value,
                "stability_threshold": self.threshold}


def _number(v):
    if v is None or v == "":
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def _g(v: float) -> str:
    return f"{v:.3g}"


@dataclass(frozen=True)
class Thresholds:
    """The thresholds of a stable run (the sweep's --stable-* options)."""

    max_task_error_mm: float = 200.0
    max_voltage_V: float = 200.0
    max_current_error_A: float = 1.0

    def __post_init__(self):
        for option, value in (("--stable-task-error-mm", self.max_task_error_mm),
                              ("--stable-voltage-V", self.max_voltage_V),
                              ("--stable-current-error-A", self.max_current_error_A)):
            _positive_finite(value, option)

    def checks(self):
        """(key, label, unit, limit) in the order the verdict reads them."""
        return (("max_current_error_after_50ms_A", "|i - i_d| after 50 ms", "A",
                 self.max_current_error_A),
                ("max_voltage_V", "|u|", "V", self.max_voltage_V),
                ("max_task_error_mm", "task error", "mm", self.max_task_error_mm))

    def as_dict(self) -> dict:
        return {"max_task_error_mm <=": self.max_task_error_mm,
                "max_voltage_V <=": self.max_voltage_V,
                "max_current_error_after_50ms_A <=": self.max_current_error_A,
                "stability_margin >": 0.0}

    def judge(self, m: dict) -> Verdict:
        return judge(m, self)

    def __call__(self, row: dict) -> bool:
        """True only for a run judged stable (False and None alike are not)."""
        return judge(row, self).stable is True


def _completed(m: dict) -> tuple[bool, str]:
    if "status" in m:  # a study's row: ok, failed (stopped early) or error (never started)
        return m["status"] == "ok", str(m.get("error") or m.get("stop_reason") or "")
    done = m.get("completed")
    return bool(done) and done not in ("False", "false"), str(m.get("stop_reason") or "")


#: why the thresholds judge nothing: the metrics they read are the paper's laws' (Section
#: 5), which a law of one's own need not declare even where it drives voltages
_NO_THRESHOLD_METRICS = ("the run's metrics have no max_task_error_mm, max_voltage_V or "
                         "max_current_A, the paper's, which the thresholds read")


def judge(m: dict, thresholds: Thresholds = Thresholds()) -> Verdict:
    """The verdict of one run from its metrics (or a study's row); see the module's
    docstring for the order of the rules."""
    ok, why = _completed(m)
    if not ok:
        return Verdict(False, f"the run did not complete ({why or 'no reason recorded'})",
                       "completed")
    task = m.get("max_task_error_mm")
    has_task = task not in (None, "")
    has_currents = m.get("max_current_A") not in (None, "")
    late = m.get("max_current_error_after_50ms_A")
    for key, label, unit, limit in thresholds.checks():
        raw = m.get(key)
        if raw in (None, ""):
            continue
        v = _number(raw)
        if v is None or not math.isfinite(v):
            return Verdict(False, f"{label} is not finite", key, v, limit)
        if v > limit:
            return Verdict(False, f"{label} {_g(v)} {unit} > {limit:g} {unit}", key, v, limit)
    margin = _number(m.get("stability_margin"))
    margin_error = str(m.get("margin_error") or "")
    if margin is not None:
        if not math.isfinite(margin) or margin <= 0:
            at = _number(m.get("margin_at"))
            where = f" at t = {at:.4g} s" if at is not None else ""
            return Verdict(False, f"stability margin {_g(margin)} 1/s <= 0{where} (a kick "
                           "grows)", "stability_margin", margin, 0.0)
    elif margin_error.startswith(INTERRUPTED):  # neither measured nor inapplicable
        return Verdict(None, f"{margin_error.removeprefix(NOT_MEASURED + ': ')}: the "
                       "thresholds alone do not judge a run whose margin applies (rerun it, "
                       "or with --no-margin)", "stability_margin")
    elif margin_error and not margin_error.startswith((NOT_APPLICABLE, NOT_MEASURED)):
        return Verdict(False, f"no stability margin: {margin_error}", "stability_margin")
    if has_currents and late in (None, ""):
        return Verdict(None, "the run ends before 50 ms: its current loop is judged after "
                       "the first 50 ms", "max_current_error_after_50ms_A")
    if not has_task and not has_currents and m.get("max_voltage_V") in (None, ""):
        if margin is not None:  # any system: a kick that dies out is a stable loop
            return Verdict(True, f"stability margin {_g(margin)} 1/s > 0 (no thresholds "
                           f"apply: {_NO_THRESHOLD_METRICS})", "stability_margin", margin,
                           0.0)
        why = margin_error.removeprefix(NOT_APPLICABLE).removeprefix(NOT_MEASURED + ": ")
        return Verdict(None, f"none of the signals the verdict reads ({_NO_THRESHOLD_METRICS}"
                       ") and no stability margin" + (f" ({why})" if why else ""))
    met = ", ".join(f"{label} {_g(_number(m[key]))} {unit} <= {limit:g} {unit}"
                    for key, label, unit, limit in thresholds.checks()
                    if _number(m.get(key)) is not None)
    if margin is not None:
        return Verdict(True, f"{met}; stability margin {_g(margin)} 1/s > 0",
                       "stability_margin", margin, 0.0)
    note = (margin_error.removeprefix(NOT_APPLICABLE).removeprefix(NOT_MEASURED + ": ")
            if margin_error else "not measured")
    return Verdict(True, f"{met} (no stability margin: {note})")


def verdict_cell(stable) -> str:
    """A verdict as a table shows it."""
    if stable in (True, "True", "true"):
        return "stable"
    if stable in (False, "False", "false"):
        return "UNSTABLE"
    return "not judged"
