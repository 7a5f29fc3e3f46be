"""The files of a robustness study: margins.csv, samples.csv and monte_carlo.csv, front.csv,
study.json (what was asked and of which inputs), the figures, and a table on stdout."""

from __future__ import annotations

import csv
import sys
from pathlib import Path


def write_outputs(plan, out: Path, result: dict) -> list[Path]:
    from ..common.provenance import package_versions
    from .sweep import strict_json

    files = []
    criteria = " and ".join(c.text() for c in plan.criteria)
    follow = plan.controller_periods == [None]
    # a table (and its figure) this study does not make, left by an earlier study in the
    # folder, would be read as this one's (the report leads with margins.csv): removed
    for key, stale in (("margins", ("margins.csv", "margins_vs_step.png")),
                       ("samples", ("samples.csv", "monte_carlo.csv", "monte_carlo_band.png")),
                       ("front", ("front.csv", "front.png"))):
        if result.get(key) is None:
            for name in stale:
                (out / name).unlink(missing_ok=True)
    if result.get("margins") is not None:
        write_csv(out / "margins.csv", result["margins"])
        files.append(out / "margins.csv")
        _print_margins(result["margins"], criteria)
    if result.get("samples") is not None:
        write_csv(out / "samples.csv", result["samples"])
        write_csv(out / "monte_carlo.csv", result["monte_carlo"])
        files += [out / "samples.csv", out / "monte_carlo.csv"]
    if result.get("front") is not None:
        write_csv(out / "front.csv", result["front"])
        files.append(out / "front.csv")
    scenario = Path(plan.scenario)
    study = {
        "study": "robustness", "scenario": str(scenario.resolve()),
        "scenario_text": scenario.read_text(encoding="utf-8"), "inputs": plan.inputs,
        "criterion": [c.text() for c in plan.criteria],
        "criterion_means": "the run completed, every criterion's metric was measured, "
                           "is finite and holds" + (
                               ", and the run is judged stable (orchestrator/outputs/verdict.py)"
                               if "stable" in [c.text() for c in plan.criteria] else
                               "; stability is NOT required (--criterion-ignores-stability)"),
        "criterion_ignores_stability": "stable" not in [c.text() for c in plan.criteria],
        "stop_time_as_run": _stop_time(plan),
        "vary": [{"name": v.name, "lo": v.lo, "hi": v.hi} for v in plan.varies],
        "margin_tol_of_range": plan.margin_tol,
        "margin_means": "the largest value in [LO, HI] meeting the criterion, the other "
                        "uncertainties at the scenario's values, by bisection assuming one "
                        "crossing; '< LO': LO already fails; '>= HI': HI still meets it"
                        if result.get("margins") is not None else None,
        "monte_carlo_means": "per configuration, the quantiles of the error metric over "
                             "the samples (a run that did not complete: infinite) and the "
                             "fraction meeting the criterion"
                             if result.get("samples") is not None else None,
        "front_means": "per configuration, the smallest error metric over the grid among "
                       "the runs meeting the criterion, uncertainties at the scenario's "
                       "values" if result.get("front") is not None else None,
        "step_sizes": plan.step_sizes, "algorithms": plan.algorithms,
        "couplings": plan.couplings,
        "controllers": [c or "" for c in plan.controllers],
        "controller_periods": ["step" if p is None else p for p in plan.controller_periods],
        "stop_time": plan.stop_time, "samples": plan.samples, "seed": plan.seed,
        "sampling": "numpy.random.Generator(PCG64(seed)).uniform(LO, HI), one row per "
                    "sample, columns in --vary order" if plan.samples else None,
        "front": plan.front, "error_metric": plan.error_metric,
        "runs_this_time": result["ran"], "wall_time_s": result["wall_s"],
        "digests": _digests(scenario), "packages": package_versions(),
    }
    (out / "study.json").write_text(strict_json(study), encoding="utf-8")
    files.append(out / "study.json")
    try:
        from . import robustness_plots as plots

        if result.get("margins"):
            files.append(plots.plot_margins(result["margins"], plan.varies, criteria, follow,
                                            out))
        if result.get("monte_carlo"):
            files.append(plots.plot_band(result["monte_carlo"], plan.error_metric, criteria,
                                         follow, out))
        if result.get("front"):
            files.append(plots.plot_front(result["front"], plan.error_metric, criteria,
                                          follow, out))
    except Exception as err:  # a figure never costs the tables
        print(f"robocosim: warning: plots not written: {err}", file=sys.stderr)
    return files


def _stop_time(plan) -> float:
    from ..system.scenario import load_scenario

    return plan.stop_time if plan.stop_time is not None else \
        load_scenario(plan.scenario).stop_time


def _print_margins(rows, criteria) -> None:
    print(f"margins (largest value meeting {criteria}):")
    print(f"{'step [s]':>10} {'alg/coupling':<20} {'controller':<22} {'period [s]':>10} "
          f"{'parameter':<28} {'margin':>12}  note")
    for r in rows:
        print(f"{r['step_size']:>10.4g} {r['algorithm'] + '/' + r['coupling']:<20} "
              f"{r['controller'] or '-':<22} {r['controller_period']:>10.4g} "
              f"{r['parameter']:<28} {r['margin']:>12}  limited by {r['limited_by']}"
              + (f"; {r['note']}" if r['note'] else ""))


def _digests(scenario: Path) -> dict:
    """The inputs' digests (scenario, system, every FMU after [replace]) as run.json has
    them: what the study's `inputs` digest is made of."""
    from ..common.provenance import digests
    from ..system.scenario import load_scenario
    from ..system.ssd import read_system

    sc = load_scenario(scenario)
    system = read_system(sc.system)
    return digests(sc.path, sc.system, {**system.components, **sc.replace})


def write_csv(path: Path, rows: list[dict]) -> None:
    """A table, non-finite numbers written as inf/-inf (never an empty cell that could
    read as "not measured"), None as an empty cell."""
    names = list(dict.fromkeys(k for r in rows for k in r)) or ["none"]
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=names)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v)
                        for k, v in r.items()})
