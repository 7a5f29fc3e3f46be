"""The whole robustness study's wall time with 1 and 2 Dask workers (a benchmark, not a test).

    .venv/bin/python benchmarks/robustness_study.py [--stop-time 2.0] [--samples 8]
        [--controller task_space [--controller task_space_sampled]] [--json FILE]

One study of the paper's Simulation 2: margins of arm.disturbance_scale (1 to 10) and
controller.length_factor (1.0 to 2.0) at four steps, a Monte Carlo of `samples` draws
(seed 1) and a front over controller.eps_n x controller.lambda (4 points), criterion
max_task_error_mm<=20, max_voltage_V<=200, max_current_error_after_50ms_A<=1. Each
study runs on an embedded LocalCluster, in a fresh output folder (nothing resumed), with
1 and then 2 worker processes, in this one process, one after the other: the ratio of
the two is the number to read (the machine is shared; absolute seconds are not). Cluster
start-up is excluded (the workers have loaded the FMUs once before the clock starts);
the tables, figures and report after the runs are included (they are part of the study).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
SCENARIO = HERE.parent / "scenarios" / "sim2_task_space.toml"
STEPS = [1e-4, 1.25e-4, 1.5e-4, 2e-4]
CRITERIA = ("max_task_error_mm<=20", "max_voltage_V<=200", "max_current_error_after_50ms_A<=1")


def plan(stop_time, samples, controllers):
    from robocosim.orchestrator.studies.robustness import RobustnessPlan
    from robocosim.orchestrator.studies.robustness_options import parse_criterion, parse_vary

    return RobustnessPlan(
        SCENARIO, STEPS, parse_vary(["arm.disturbance_scale=1:10",
                                     "controller.length_factor=1.0:2.0"]),
        [parse_criterion(c) for c in CRITERIA], controllers=controllers,
        samples=samples, seed=1,
        front={"controller.eps_n": [0.1, 0.2], "controller.lambda": [4.0, 8.0]},
        margin_tol=0.05, stop_time=stop_time)


def one(workers, stop_time, samples, controllers):
    from robocosim.orchestrator.outputs.report import write_report
    from robocosim.orchestrator.studies.robustness import run_one, run_study
    from robocosim.orchestrator.studies.runner import make_client

    client, cluster = make_client(workers=workers)
    try:
        warm = plan(0.01, None, controllers)
        spec = warm.spec(warm.configs()[0], {}, "warm")
        for f in [client.submit(run_one, spec, pure=False, key=f"warm-{i}")
                  for i in range(workers)]:
            f.result()  # FMUs loaded once in every worker
        with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
            t0 = time.perf_counter()  # the study's table on stdout is not this script's
            result = run_study(plan(stop_time, samples, controllers), Path(tmp), client,
                               progress=False, log=lambda m: None)
            write_report(Path(tmp))
            wall = time.perf_counter() - t0
        runs = result["rows"]
        return {"workers": workers, "runs": len(runs), "wall_s": wall,
                "runs_wall_s": result["wall_s"],
                "sum_of_run_times_s": sum(float(r["wall_time_s"] or 0) for r in runs),
                "failed": sum(r["status"] != "ok" for r in runs)}
    finally:
        client.close()
        cluster.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=2.0)
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--controller", action="append")
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    args = ap.parse_args()
    controllers = args.controller or ["task_space"]
    results = [one(w, args.stop_time, args.samples, controllers) for w in (1, 2)]
    for r in results:
        print(f"{r['workers']} worker(s): {r['runs']} runs in {r['wall_s']:.1f} s "
              f"(runs alone {r['runs_wall_s']:.1f} s; sum of the runs' own times "
              f"{r['sum_of_run_times_s']:.1f} s; {r['failed']} failed)")
    ratio = results[1]["wall_s"] / results[0]["wall_s"]
    print(f"2 workers / 1 worker: {ratio:.2f} of the time (speed-up {1 / ratio:.2f}x), "
          "measured one after the other in this process on a shared machine")
    if args.json:
        args.json.write_text(json.dumps({"stop_time": args.stop_time, "samples": args.samples,
                                         "controllers": controllers, "results": results,
                                         "ratio_2_over_1": ratio}, indent=2) + "\n")


if __name__ == "__main__":
    main()
