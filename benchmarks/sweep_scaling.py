"""Speed of the sweep engine: 2 Dask workers against 1, and the per-run overhead.

    .venv/bin/python benchmarks/sweep_scaling.py [--runs 32] [--stop-time 0.5]

A sweep of N runs of the paper's Simulation 2 (each `stop-time` s at h = 0.1 ms,
different runs by their repeat index) on an embedded LocalCluster with 1 and
then 2 worker processes, each in a fresh output folder (nothing resumed).
Reported: wall time of each sweep, the 2-worker / 1-worker ratio, each run's
slowdown under contention (its mean run time with 2 workers against 1: two runs
sharing the machine's caches, memory bandwidth and, here, the other engineers'
load), and the engine's per-run overhead: (workers x wall time - sum of the runs' own wall
times) / runs, against the mean run time. Cluster start-up is excluded (the
cluster is up and its workers have imported robocosim before the clock starts),
and so is the one-off summary with its plots after the grid (reported apart).
For scale, the same count of busy-loop tasks of a run's length measures what
Dask itself costs per task on this machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
SCENARIO = HERE.parent / "scenarios" / "sim2_task_space.toml"


def one(workers, runs, stop_time):
    from robocosim.orchestrator.studies.sweep import SweepPlan, make_client, run_one, run_sweep

    client, cluster = make_client(workers=workers)
    try:
        warm = SweepPlan(SCENARIO, [1e-4], stop_time=0.01, margin=None).specs()[0]
        client.run(lambda: __import__("robocosim.orchestrator.run.execution"))
        for f in [client.submit(run_one, warm, pure=False, key=f"warm-{i}")
                  for i in range(workers)]:
            f.result()  # FMUs loaded once in every worker
        plan = SweepPlan(SCENARIO, [1e-4], repeat=runs, stop_time=stop_time,
                         margin=None)  # the engine's cost, not the margin's
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result = run_sweep(plan, Path(tmp), client, bisect_tol=None, progress=False,
                               log=lambda m: 0)
            total = time.perf_counter() - t0
            wall = result["grid_wall_s"]  # without the one-off summary and plots
            with (Path(tmp) / "runs.csv").open() as f:
                rows = list(csv.DictReader(f))
        run_times = [float(r["wall_time_s"]) for r in rows]
        assert len(rows) == runs and all(r["status"] == "ok" for r in rows)
        overhead = (workers * wall - sum(run_times)) / runs
        return {"workers": workers, "wall_s": wall, "with_summary_and_plots_s": total,
                "mean_run_s": sum(run_times) / runs,
                "overhead_per_run_s": overhead,
                "overhead_fraction": overhead / (sum(run_times) / runs)}
    finally:
        client.close()
        cluster.close()


def _busy(seconds):
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        pass
    return seconds


def engine_floor(workers, runs, seconds):
    """Dask's own per-task cost here: the same number of busy-loop tasks of a run's length."""
    from dask.distributed import as_completed
    from robocosim.orchestrator.studies.sweep import make_client

    client, cluster = make_client(workers=workers)
    try:
        client.submit(_busy, 0.01, pure=False).result()
        t0 = time.perf_counter()
        for f in as_completed([client.submit(_busy, seconds, pure=False) for _ in range(runs)]):
            f.result()
        wall = time.perf_counter() - t0
        return (workers * wall - runs * seconds) / runs
    finally:
        client.close()
        cluster.close()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=32)
    ap.add_argument("--stop-time", type=float, default=0.5)
    args = ap.parse_args(argv)
    from robocosim.fmus.build import build_all

    build_all(log=lambda m: None)
    r1, r2 = one(1, args.runs, args.stop_time), one(2, args.runs, args.stop_time)
    print(f"{args.runs} runs of {args.stop_time} s (Simulation 2, h = 0.1 ms)")
    for r in (r1, r2):
        print(f"  {r['workers']} worker(s): {r['wall_s']:.2f} s wall "
              f"({r['with_summary_and_plots_s']:.2f} s with summary and plots), mean run "
              f"{r['mean_run_s']:.3f} s, engine overhead {1e3 * r['overhead_per_run_s']:.1f} ms"
              f" per run = {100 * r['overhead_fraction']:.1f} % of a run")
    print(f"  2 workers / 1 worker: {r2['wall_s'] / r1['wall_s']:.3f}")
    slowdown = r2["mean_run_s"] / r1["mean_run_s"]
    print(f"  a run's slowdown under contention (mean run time, 2 workers / 1): {slowdown:.3f}")
    for r in (r1, r2):
        r["dask_floor_per_task_s"] = engine_floor(r["workers"], args.runs, r["mean_run_s"])
        print(f"  Dask alone, {r['workers']} worker(s), busy-loop tasks of a run's length: "
              f"{1e3 * r['dask_floor_per_task_s']:.1f} ms per task "
              f"= {100 * r['dask_floor_per_task_s'] / r['mean_run_s']:.1f} %")
    print(json.dumps({"one_worker": r1, "two_workers": r2,
                      "ratio": r2["wall_s"] / r1["wall_s"], "run_slowdown_2_vs_1": slowdown}))


if __name__ == "__main__":
    main()
