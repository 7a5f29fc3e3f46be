"""The robustness study's options, parsed strictly and checked before a cluster starts.

``--vary NAME=LO:HI`` (a Real start value or a float controller parameter, the sweep's
``--param`` names), ``--criterion METRIC<=VALUE`` or ``METRIC>=VALUE`` (a metric of
metrics.py), ``--front NAME=V1,V2,...`` (a grid, as the sweep's ``--param``),
``--samples N --seed S``, ``--controller-periods``. Each mistake is refused by name
(ScenarioError, one line), reusing the sweep's checks (studies/checks.py) for the names.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from types import SimpleNamespace

from ..common.errors import ScenarioError
from ..common.typed_text import is_decimal
from ..outputs.study_table import CRITERION_METRICS

#: the metrics a criterion may name: what metrics.compute_metrics measures of a run's
#: signals (bookkeeping such as steps or wall time is no criterion)
MAX_SAMPLES = 10_000
MIN_MARGIN_TOL, MAX_MARGIN_TOL = 1e-4, 0.5


@dataclass(frozen=True)
class Vary:
    """An uncertainty varied between lo and hi (lo < hi)."""

    name: str
    lo: float
    hi: float


@dataclass(frozen=True)
class Criterion:
    """``metric op value``: a run meets it when it completed, the metric was measured and
    is finite, and the comparison holds."""

    metric: str
    op: str
    value: float

    def text(self) -> str:
        return f"{self.metric}{self.op}{self.value:g}"

    def __call__(self, row: dict) -> bool:
        if row.get("status") != "ok":
            return False
        v = _number(row.get(self.metric))
        if v is None:  # not measured (a run too short for it) or not finite: not met
            return False
        return v <= self.value if self.op == "<=" else v >= self.value


@dataclass(frozen=True)
class StableCriterion:
    """The run is judged stable by the one verdict (orchestrator/outputs/verdict.py: the
    thresholds, then its margin): part of every study's criterion unless
    --criterion-ignores-stability, so that no margin certifies an unstable loop."""

    metric: str = "stable"

    def text(self) -> str:
        return "stable"

    def __call__(self, row: dict) -> bool:
        from ..outputs.verdict import judge

        return judge(row).stable is True


STABLE = StableCriterion()


def limited_by(row: dict, criteria) -> str:
    """The first condition a run fails, with its value there: "stable: |u| 1.2e+04 V >
    200 V", "max_task_error_mm=23.1 > 20"; "" when it meets them all."""
    from ..outputs.verdict import judge

    if row.get("status") != "ok":
        return f"completed: {row.get('error') or 'did not complete'}"
    for c in criteria:
        if c(row):
            continue
        if isinstance(c, StableCriterion):
            return f"stable: {judge(row).reason}"
        v = _number(row.get(c.metric))
        shown = "not measured" if v is None else f"{v:.4g}"
        return f"{c.metric}={shown}, not {c.op} {c.value:g}"
    return ""


def meets(row: dict, criteria) -> bool:
    """Every criterion holds."""
    return all(c(row) for c in criteria)


def _number(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _decimal(text: str, what: str) -> float:
    if not is_decimal(text):
        raise ScenarioError(f"{what}: {text.strip()!r} is not a number as typed (ASCII "
                            "digits, a point, an exponent)")
    value = float(text)
    if not math.isfinite(value):
        raise ScenarioError(f"{what}: {text.strip()!r} is not a finite number")
    return value


def parse_vary(items: list[str]) -> list[Vary]:
    """``NAME=LO:HI`` per item, LO < HI, finite numbers, each name once."""
    out, seen = [], set()
    for item in items or []:
        m = re.fullmatch(r"\s*([^=\s]+)\s*=\s*([^:]*):([^:]*)", item)
        if m is None:
            raise ScenarioError(f"--vary {item!r}: expected NAME=LO:HI, e.g. "
                                "arm.disturbance_scale=0:5")
        name = m[1]
        lo = _decimal(m[2], f"--vary {name}: LO")
        hi = _decimal(m[3], f"--vary {name}: HI")
        if not lo < hi:
            raise ScenarioError(f"--vary {name}={lo:g}:{hi:g}: LO must be below HI")
        if name in seen:
            raise ScenarioError(f"--vary {name}: given twice; give each name once")
        seen.add(name)
        out.append(Vary(name, lo, hi))
    return out


def parse_criterion(text: str) -> Criterion:
    """``METRIC<=VALUE`` or ``METRIC>=VALUE`` and nothing else."""
    m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=)\s*(\S+)\s*", text)
    if m is None:
        hint = " (< and > are not taken: use <= or >=)" if re.search(r"[<>=]", text) else ""
        raise ScenarioError(f"--criterion {text!r}: expected METRIC<=VALUE or "
                            f"METRIC>=VALUE, e.g. max_task_error_mm<=20{hint}")
    metric, op, value = m[1], m[2], m[3]
    if metric not in CRITERION_METRICS:
        near = difflib.get_close_matches(metric, CRITERION_METRICS, n=1, cutoff=0.5)
        raise ScenarioError(f"--criterion {text!r}: '{metric}' is not a metric"
                            + (f" (did you mean {near[0]}?)" if near else "")
                            + f"; metrics: {', '.join(CRITERION_METRICS)}")
    return Criterion(metric, op, _decimal(value, f"--criterion {text!r}: VALUE"))


def parse_front(items: list[str]) -> dict[str, list]:
    """The front's grid: ``NAME=V1,V2,...`` per item (the sweep's --param syntax)."""
    from .sweep import parse_param_axis

    try:
        return parse_param_axis(items)
    except ScenarioError as err:
        raise _renamed(err, "--front") from None


def check_samples(samples: int | None, seed: int | None) -> None:
    if samples is None:
        if seed is not None:
            raise ScenarioError(f"--seed {seed}: only with --samples N (Monte Carlo)")
        return
    if not 1 <= samples <= MAX_SAMPLES:
        raise ScenarioError(f"--samples {samples}: must be between 1 and {MAX_SAMPLES}")
    if seed is None:
        raise ScenarioError(f"--samples {samples}: give --seed S too (the draws are "
                            "reproducible only from a stated seed)")
    if seed < 0:
        raise ScenarioError(f"--seed {seed}: must be a whole number >= 0")


def check_margin_tol(tol: float) -> None:
    if not (math.isfinite(tol) and MIN_MARGIN_TOL <= tol <= MAX_MARGIN_TOL):
        raise ScenarioError(f"--margin-tol {tol}: must be between {MIN_MARGIN_TOL:g} and "
                            f"{MAX_MARGIN_TOL:g} (a fraction of HI - LO)")


def _renamed(err: ScenarioError, option: str) -> ScenarioError:
    """A sweep check's message with the option the user typed here."""
    return ScenarioError(str(err).replace("--param ", f"{option} ", 1))


def check_names(scenario, varies: list[Vary], front: dict[str, list], controllers,
                step_sizes) -> None:
    """Every --vary and --front name is one a run can set, with values of its type: the
    sweep's checks (a controller parameter for every controller, a start value after the
    scenario's [replace] and [ports]). A --vary name must be a Real: it is bisected."""
    from .checks import check_controllers, check_start_value_axes

    clash = sorted({v.name for v in varies} & set(front))
    if clash:
        raise ScenarioError(f"--vary {clash[0]} and --front {clash[0]}: one name is either "
                            "an uncertainty or a design parameter, not both")
    for option, params in (("--vary", {v.name: [v.lo, v.hi] for v in varies}),
                           ("--front", front)):
        plan = SimpleNamespace(params=params, controllers=controllers, step_sizes=step_sizes)
        try:
            check_controllers(plan, scenario)
            check_start_value_axes(plan, scenario)
        except ScenarioError as err:
            raise _renamed(err, option) from None
    for v in varies:
        if v.name.startswith("controller."):
            _check_float_parameter(v.name, controllers, scenario)


def _check_float_parameter(name, controllers, scenario) -> None:
    from robocosim.controllers import parameter_spec

    param = name.split(".", 1)[1]
    for ctl in dict.fromkeys(c or scenario.controller for c in controllers):
        spec = parameter_spec(ctl, scenario.base_dir).get(param)
        if spec is not None and spec.kind != "float":
            raise ScenarioError(f"--vary {name}: controller {ctl}'s {param} is "
                                f"{spec.expected()}, not a number to bisect")
