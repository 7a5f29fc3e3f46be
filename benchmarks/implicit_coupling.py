"""Implicit coupling on Simulation 2: its stable step beside Jacobi's, Gauss-Seidel's and
the monolithic sampled-controller limit, and its cost per step beside theirs.

    .venv/bin/python benchmarks/implicit_coupling.py [--stop-time 2] [--cost-time 0.2]
        [--repeat 3] [--rel-tol 0.01] [--output out/implicit_coupling.json]

Stable step: the sweep's threshold criterion (studies/sweep.py Stability: completed,
max task error <= 200 mm, max voltage <= 200 V, current error after 50 ms <= 1 A) over
`--stop-time`, the controller sampling at every step, bisected geometrically inside a
bracket (stable, unstable) to `--rel-tol`. The monolithic limit is the same criterion on
studies/reference.py's run_reference (the closed loop as one ODE, the controller sampled
at the same period). Cost: wall time per step at 0.1 ms (a run of `--cost-time` less one of
10 ms: loading and freeing the FMUs taken out), the configurations interleaved and the
best of `--repeat` taken, given as a ratio to Jacobi's
in the same run (the machine may be loaded: the ratios are what carries over).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

SIM2 = HERE.parent / "scenarios" / "sim2_task_space.toml"
#: name -> (algorithm, implicit_* keys)
CONFIGURATIONS = {
    "jacobi": ("jacobi", {}),
    "gauss-seidel": ("gauss-seidel", {}),
    "implicit (mean, inner GS)": ("implicit", {}),  # the defaults
    "implicit (mean, inner Jacobi)": ("implicit", {"implicit_inner": "jacobi"}),
    "implicit (end, inner GS)": ("implicit", {"implicit_hold": "end"}),
}
#: a bracket (stable, unstable) of each configuration's stable step, checked before use
BRACKETS = {"jacobi": (1e-4, 2e-4), "monolithic": (2e-4, 3e-4)}
DEFAULT_BRACKET = (2e-4, 3e-4)
#: shorter runs cannot judge the brackets: above the limit, the burst that breaks the
#: criterion grows near t = 0.46 s (docs/studies/margin.md); the criterion reads the current
#: error after 50 ms
MIN_STOP_TIME = 0.6
#: the cost is a run of --cost-time less one of 10 ms: shorter, the difference is noise
MIN_COST_TIME = 0.1


def scenario(h, stop, algorithm="jacobi", implicit=None):
    from robocosim.orchestrator.system.scenario import load_scenario

    return load_scenario(SIM2).copy(step_size=h, controller_period=h, stop_time=stop,
                                    algorithm=algorithm, implicit=dict(implicit or {}))


def judge_cosim(name, h, stop):
    from robocosim.orchestrator.outputs.metrics import compute_metrics
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.studies.sweep import Stability

    algorithm, implicit = CONFIGURATIONS[name]
    m = compute_metrics(run_scenario(scenario(h, stop, algorithm, implicit), logging_on=False,
                                     stepper="python"))
    return Stability()(dict(m, status="ok" if m["completed"] else "failed")), m


def judge_reference(h, stop):
    from robocosim.orchestrator.outputs.metrics import MetricsAccumulator
    from robocosim.orchestrator.studies.reference import run_reference
    from robocosim.orchestrator.studies.sweep import Stability

    ref = run_reference(scenario(h, stop))
    acc = MetricsAccumulator(ref.dtype.names, ref["time"][0], ref["time"][-1])
    acc.add(ref)
    m = acc.metrics()
    m["completed"] = stop - ref["time"][-1] < h * (1 + 1e-9)  # reached the last sample
    return Stability()(dict(m, status="ok" if m["completed"] else "failed")), m


def bisect(judge, bracket, rel_tol):
    """(largest stable, smallest unstable) step, geometric bisection inside `bracket`."""
    lo, hi = bracket
    ok_lo, _ = judge(lo)
    ok_hi, _ = judge(hi)
    if not ok_lo or ok_hi:
        raise SystemExit(f"implicit_coupling: the bracket ({lo:g} s, {hi:g} s) is not (stable, "
                         f"unstable) over this --stop-time: "
                         f"{'stable' if ok_lo else 'unstable'}, "
                         f"{'stable' if ok_hi else 'unstable'}; a longer --stop-time "
                         f"(>= {MIN_STOP_TIME} s) lets the unstable step show")
    while hi / lo > 1 + rel_tol:
        mid = round(math.sqrt(lo * hi), 9)
        if judge(mid)[0]:
            lo = mid
        else:
            hi = mid
    return lo, hi


def stable_steps(stop, rel_tol):
    rows = {}
    lo, hi = bisect(lambda h: judge_reference(h, stop), BRACKETS["monolithic"], rel_tol)
    rows["monolithic reference"] = {"max_stable_step": lo, "first_unstable_step": hi}
    print(f"monolithic reference: stable up to {lo * 1e3:.4g} ms (unstable at "
          f"{hi * 1e3:.4g} ms)", flush=True)
    for name in CONFIGURATIONS:
        lo, hi = bisect(lambda h, n=name: judge_cosim(n, h, stop),
                        BRACKETS.get(name, DEFAULT_BRACKET), rel_tol)
        _, m = judge_cosim(name, lo, stop)
        rows[name] = {"max_stable_step": lo, "first_unstable_step": hi,
                      "iterations_at_max_stable_step": m.get("iterations")}
        print(f"{name}: stable up to {lo * 1e3:.4g} ms (unstable at {hi * 1e3:.4g} ms)"
              + (f", {m['iterations']:.2f} iterations a step there" if "iterations" in m
                 else ""), flush=True)
    mono = rows["monolithic reference"]["max_stable_step"]
    for row in rows.values():
        row["of_monolithic_limit"] = row["max_stable_step"] / mono
    return rows


def cost(stop, repeat):
    from robocosim.orchestrator.outputs.metrics import compute_metrics
    from robocosim.orchestrator.run.execution import run_scenario

    def wall(name, t_stop):
        algorithm, implicit = CONFIGURATIONS[name]
        t0 = time.perf_counter()
        result = run_scenario(scenario(1e-4, t_stop, algorithm, implicit), logging_on=False,
                              stepper="python")
        return time.perf_counter() - t0, result

    best = {name: math.inf for name in CONFIGURATIONS}
    iterations = {}
    short = min(0.01, stop / 10)  # loading, initialising, freeing: taken out by difference
    for name in CONFIGURATIONS:  # warm-up: imports, first loads
        wall(name, short)
    for _ in range(repeat):  # interleaved: a load change hits every configuration alike
        for name in CONFIGURATIONS:
            w0, r0 = wall(name, short)
            w1, r1 = wall(name, stop)
            best[name] = min(best[name], (w1 - w0) / (r1.steps - r0.steps))
            iterations[name] = compute_metrics(r1).get("iterations")
    rows = {name: {"wall_per_step_vs_jacobi": best[name] / best["jacobi"],
                   "iterations_per_step": iterations[name]} for name in CONFIGURATIONS}
    for name, row in rows.items():
        it = row["iterations_per_step"]
        print(f"{name}: {row['wall_per_step_vs_jacobi']:.2f} x Jacobi's wall time a step"
              + (f", {it:.2f} iterations a step" if it is not None else ""), flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--stop-time", type=float, default=2.0, help="stable-step runs [s]")
    p.add_argument("--cost-time", type=float, default=0.2, help="cost runs at 0.1 ms [s]")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--rel-tol", type=float, default=0.01, help="bisection, relative")
    p.add_argument("--output", type=Path, default=Path("out/implicit_coupling.json"))
    p.add_argument("--skip-stability", action="store_true")
    args = p.parse_args(argv)
    if args.cost_time < MIN_COST_TIME:
        p.error(f"--cost-time {args.cost_time:g}: at least {MIN_COST_TIME} s (a run of it "
                "less one of 10 ms is the cost; shorter, that difference is noise)")
    if not args.skip_stability and args.stop_time < MIN_STOP_TIME:
        p.error(f"--stop-time {args.stop_time:g}: at least {MIN_STOP_TIME} s (an unstable "
                "step's burst grows near t = 0.46 s), or --skip-stability")
    if args.repeat < 1 or not 0 < args.rel_tol < 1:
        p.error("--repeat is at least 1 and --rel-tol between 0 and 1")
    logging.getLogger("robocosim").setLevel(logging.ERROR)  # "not a whole number of steps"
    from robocosim.orchestrator.common.jsonio import write_json

    report = {"scenario": str(SIM2), "stop_time_s": args.stop_time,
              "cost_time_s": args.cost_time, "repeat": args.repeat,
              "cost_at_0.1ms": cost(args.cost_time, args.repeat)}
    if not args.skip_stability:
        report["stable_steps"] = stable_steps(args.stop_time, args.rel_tol)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.output, report)
    print(f"written {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
