"""What supervising the run costs (orchestrator/supervisor.py) on Simulation 2.

    .venv/bin/python benchmarks/supervision_overhead.py [--repeat 5] [--stop-time 2]
                                                        [--stepper auto|native|python]

`robocosim run scenarios/sim2_task_space.toml --no-plots --no-margin` (the stability
margin, the run again window by window, is not what is measured here) in a
subprocess each time, alternately supervised (the default: the stepping in a forked
child, rows sent to the supervisor in blocks over a socket, the heartbeat, the shared
call record) and in one process (ROBOCOSIM_IN_PROCESS=1, the code before issue 19).
Measured, best of R each: the command's wall time, and the run's own wall time
(metrics.json's wall_time_s: loading the FMUs to freeing them, in the child). The two
results.csv are compared byte for byte (the benchmark fails if they differ).
Numbers on a loaded machine are inflated; the ratios are from one run.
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

ROOT = Path(__file__).resolve().parent.parent
SIM2 = ROOT / "scenarios" / "sim2_task_space.toml"


def run_once(out: Path, supervised: bool, stop_time: float,
             stepper: str = "auto") -> tuple[float, float]:
    env = {**os.environ, "ROBOCOSIM_IN_PROCESS": "0" if supervised else "1"}
    cmd = [sys.executable, "-m", "robocosim", "run", str(SIM2), "--no-plots", "--no-margin",
           "--output-dir", str(out), "--overwrite", "--stop-time", str(stop_time),
           "--stepper", stepper]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"run failed ({done.returncode}): {done.stderr}")
    return wall, json.loads((out / "metrics.json").read_text())["wall_time_s"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--stop-time", type=float, default=2.0)
    ap.add_argument("--stepper", default="auto", choices=["auto", "native", "python"],
                    help="python: the Python stepper, whose FMU calls the supervised child "
                         "wraps to note each (call_marker.mark_calls)")
    args = ap.parse_args()
    best = {True: [float("inf")] * 2, False: [float("inf")] * 2}
    with tempfile.TemporaryDirectory(prefix="robocosim_supervision_") as tmp:
        folders = {True: Path(tmp) / "supervised", False: Path(tmp) / "in_process"}
        for _ in range(args.repeat):
            for supervised in (True, False):
                walls = run_once(folders[supervised], supervised, args.stop_time, args.stepper)
                best[supervised] = [min(a, b) for a, b in zip(best[supervised], walls)]
        same = ((folders[True] / "results.csv").read_bytes()
                == (folders[False] / "results.csv").read_bytes())
    print(f"Simulation 2, {args.stop_time:g} s at h = 0.1 ms, stepper {args.stepper}, "
          f"best of {args.repeat}")
    print(f"{'':24s}{'command [s]':>14s}{'run [s]':>12s}")
    for supervised, label in ((False, "in one process"), (True, "supervised")):
        print(f"{label:24s}{best[supervised][0]:14.3f}{best[supervised][1]:12.3f}")
    for i, what in enumerate(("command", "run")):
        over = best[True][i] / best[False][i] - 1
        print(f"overhead of supervision ({what}): {100 * over:+.1f} %")
    print(f"results.csv identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
