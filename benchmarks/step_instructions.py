"""Instructions a Simulation 2 step costs, counted by valgrind: a number load cannot move.

    .venv/bin/python benchmarks/step_instructions.py [--short 0.05] [--long 0.15]

Runs Simulation 2 (h = 0.1 ms, controller at every step) under
``valgrind --tool=callgrind`` to `--short` and to `--long` seconds and prints the
difference of the two instruction counts per step (start-up cancels). Run it in two
trees (before and after a change) for a ratio that a busy machine does not disturb;
it takes a few minutes. Needs valgrind.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHILD = ("import sys\nfrom robocosim.orchestrator.system.scenario import load_scenario\n"
         "from robocosim.orchestrator.run.execution import run_scenario\n"
         "sc = load_scenario(sys.argv[1]); sc.stop_time = float(sys.argv[2])\n"
         "assert run_scenario(sc).completed\n")


def instructions(stop_time: float) -> int:
    done = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                           sys.executable, "-c", CHILD,
                           str(ROOT / "scenarios" / "sim2_task_space.toml"), str(stop_time)],
                          capture_output=True, text=True, check=True)
    return int(re.search(r"refs:\s+([\d,]+)", done.stderr).group(1).replace(",", ""))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", type=float, default=0.05)
    ap.add_argument("--long", type=float, default=0.15)
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind is not installed")
    steps = round((args.long - args.short) / 1e-4)
    per_step = (instructions(args.long) - instructions(args.short)) / steps
    print(f"{ROOT}: {per_step:,.0f} instructions a Simulation 2 step "
          f"(callgrind, {args.short:g} s and {args.long:g} s runs)")


if __name__ == "__main__":
    main()
