"""Simulation 2 as a user runs it: the closed-loop step, the `run` process, the memory.

    .venv/bin/python benchmarks/sim2_speed.py [--steps-stop-time 1.0] [--repeat 3]
                                              [--memory-stop-time 60] [--no-memory]

1. The closed loop a step (h = 0.1 ms, controller at every step), in one process:
   robocosim as it is, and the unoptimised path it replaced (no path table, the general
   controller step) run alternately; wall and CPU time per step, best of R, and the
   ratio. The results of both are compared bit for bit (the benchmark fails if they
   differ).
2. The `robocosim run --no-plots` process (a subprocess, best of R): results.csv and
   results.npz, with the import time of the modules a run needs.
3. Peak memory of a long run (`--memory-stop-time`, default 60 s) in a subprocess, as
   the CLI runs it (results.csv streamed, the recording kept for the metrics): the peak
   RSS against the recorded data, both the whole process and its growth over a run of
   10 ms (the interpreter, numpy, fmpy and the FMUs).

Numbers taken on a loaded machine are inflated; the ratios are from one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
SIM2 = ROOT / "scenarios" / "sim2_task_space.toml"
CLI = [sys.executable, "-m", "robocosim.orchestrator.cli.main"]


def _unoptimised():
    """Context: the controller path before issue 12 (scalar reference, general step)."""
    from contextlib import contextmanager

    from robocosim.controllers.laws import PaperLaw

    @contextmanager
    def patched():
        plan, init = PaperLaw.plan_samples, PaperLaw.__init__

        def general(self, *a, **kw):
            init(self, *a, **kw)
            self._flat = False

        PaperLaw.plan_samples, PaperLaw.__init__ = (lambda self, *a: None), general
        try:
            yield
        finally:
            PaperLaw.plan_samples, PaperLaw.__init__ = plan, init

    return patched()


def step_cost(stop_time: float, repeat: int) -> dict:
    import numpy as np
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.system.scenario import load_scenario

    sc = load_scenario(SIM2)
    sc.stop_time = stop_time
    best = {"optimised": [1e9, 1e9], "unoptimised": [1e9, 1e9]}
    results = {}
    run_scenario(sc)  # warm: modules, unpacked FMUs
    for _ in range(repeat):
        for label in best:
            c0 = time.process_time()
            if label == "optimised":
                r = run_scenario(sc)
            else:
                with _unoptimised():
                    r = run_scenario(sc)
            cpu = time.process_time() - c0
            best[label] = [min(best[label][0], r.wall_time / r.steps),
                           min(best[label][1], cpu / r.steps)]
            results[label] = r.results
    a, b = results["optimised"], results["unoptimised"]
    same = all(np.array_equal(a[n].view(np.int64), b[n].view(np.int64))
               for n in a.dtype.names)
    if not same:
        raise SystemExit("FAILED: the optimised run differs from the unoptimised one")
    return {"steps": r.steps, "stepper": r.stepper, "bit_identical": same,
            **{f"{k}_wall_us": 1e6 * v[0] for k, v in best.items()},
            **{f"{k}_cpu_us": 1e6 * v[1] for k, v in best.items()}}


def process_time(repeat: int) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in ("csv", "npz"):
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                subprocess.run([*CLI, "run", str(SIM2), "--no-plots", "--format", fmt,
                                "--output-dir", f"{tmp}/{fmt}", "--overwrite"], check=True,
                               stdout=subprocess.DEVNULL)
                times.append(time.perf_counter() - t0)
            out[f"run_process_{fmt}_s"] = min(times)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import robocosim.orchestrator.run.execution, "
                        "robocosim.orchestrator.cli.main, "
                        "robocosim.orchestrator.outputs.run_files"],
                       check=True)
        out["imports_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        out["bare_python_s"] = time.perf_counter() - t0
    return out


MEMORY_CHILD = """
import json, resource, sys
from pathlib import Path
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.core.observers import TimeSeriesRecorder
from robocosim.orchestrator.system.scenario import load_scenario
from robocosim.orchestrator.outputs.metrics import compute_metrics
sc = load_scenario(sys.argv[1]); sc.stop_time = float(sys.argv[2])
rec = TimeSeriesRecorder(stream_to=Path(sys.argv[3]) / "results.csv", keep=True)
r = run_scenario(sc, [rec])
compute_metrics(r)
print(json.dumps({"peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                  "data_bytes": int(r.results.nbytes), "steps": r.steps}))
"""


def memory(stop_time: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        def child(t):
            done = subprocess.run([sys.executable, "-c", MEMORY_CHILD, str(SIM2), str(t), tmp],
                                  check=True, capture_output=True, text=True)
            return json.loads(done.stdout.strip().splitlines()[-1])

        small, big = child(0.01), child(stop_time)
    growth = big["peak_rss_bytes"] - small["peak_rss_bytes"]
    return {"stop_time_s": stop_time, "data_MiB": big["data_bytes"] / 2**20,
            "peak_rss_MiB": big["peak_rss_bytes"] / 2**20,
            "baseline_peak_rss_MiB": small["peak_rss_bytes"] / 2**20,
            "growth_MiB": growth / 2**20, "growth_over_data": growth / big["data_bytes"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps-stop-time", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--memory-stop-time", type=float, default=60.0)
    ap.add_argument("--no-memory", action="store_true")
    args = ap.parse_args(argv)
    from robocosim.fmus.build import build_all

    build_all(log=lambda m: None)
    report = {"step": step_cost(args.steps_stop_time, args.repeat),
              "process": process_time(args.repeat)}
    if not args.no_memory:
        report["memory"] = memory(args.memory_stop_time)
    s = report["step"]
    print(f"Simulation 2, h = 0.1 ms, {s['steps']} steps, {s['stepper']} stepper, best of "
          f"{args.repeat} (pid {os.getpid()}; load inflates absolute numbers)")
    print(f"  closed loop a step      wall {s['optimised_wall_us']:7.2f} us   cpu "
          f"{s['optimised_cpu_us']:7.2f} us")
    print(f"  unoptimised path        wall {s['unoptimised_wall_us']:7.2f} us   cpu "
          f"{s['unoptimised_cpu_us']:7.2f} us")
    print(f"  ratio (cpu)             {s['optimised_cpu_us'] / s['unoptimised_cpu_us']:.3f}   "
          f"results bit-identical: {s['bit_identical']}")
    p = report["process"]
    print(f"  run --no-plots process  csv {p['run_process_csv_s']:.3f} s   npz "
          f"{p['run_process_npz_s']:.3f} s   (imports {p['imports_s']:.3f} s, bare python "
          f"{p['bare_python_s']:.3f} s)")
    if "memory" in report:
        m = report["memory"]
        print(f"  memory at {m['stop_time_s']:g} s: data {m['data_MiB']:.1f} MiB, peak RSS "
              f"{m['peak_rss_MiB']:.1f} MiB (a 10 ms run: {m['baseline_peak_rss_MiB']:.1f}), "
              f"growth {m['growth_MiB']:.1f} MiB = {m['growth_over_data']:.2f} x the data")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
