"""What a sweep worker's caches save a run: run_one with and without them, one process.

    .venv/bin/python benchmarks/worker_cache_gain.py [--runs 8] [--stop-time 0.01]

A short run (default 10 ms of Simulation 2) shows the fixed per-run work: the same
spec through studies.sweep.run_one with the caches (studies.worker_cache: the scenario
and its fit; fmu_cache: unpacked FMUs) and then with each replaced by the uncached call
(and ROBOCOSIM_FMU_CACHE=off). CPU time per run, mean of R; the same rows both ways.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--stop-time", type=float, default=0.01)
    args = ap.parse_args(argv)
    from robocosim.orchestrator.run.execution import fit_or_refuse
    from robocosim.orchestrator.studies import worker_cache
    from robocosim.orchestrator.studies.sweep import SweepPlan, run_one
    from robocosim.orchestrator.system.scenario import load_scenario
    from robocosim.orchestrator.system.ssd import read_system

    spec = SweepPlan(HERE.parent / "scenarios" / "sim2_task_space.toml", [1e-4],
                     stop_time=args.stop_time).specs()[0]
    run_one(spec)

    def mean():
        rows, c0 = [], time.process_time()
        for _ in range(args.runs):
            rows.append(run_one(spec))
        return (time.process_time() - c0) / args.runs, rows

    cached, rows_cached = mean()
    worker_cache.scenario = lambda path, inputs: load_scenario(path)
    worker_cache.fitted = lambda sc, inputs: fit_or_refuse(sc, read_system(sc.system))
    os.environ["ROBOCOSIM_FMU_CACHE"] = "off"
    plain, rows_plain = mean()
    keys = ("max_task_error_mm", "status")
    if [[r[k] for k in keys] for r in rows_cached] != [[r[k] for k in keys]
                                                        for r in rows_plain]:
        raise SystemExit("FAILED: the cached runs' rows differ from the plain runs'")
    print(f"run_one of a {args.stop_time:g} s run, CPU per run (mean of {args.runs}): with the "
          f"caches {1e3 * cached:.1f} ms, without {1e3 * plain:.1f} ms: "
          f"{1e3 * (plain - cached):.1f} ms saved a run ({100 * (1 - cached / plain):.0f} %)")


if __name__ == "__main__":
    main()
