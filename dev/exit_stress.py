"""Stress the process exit after many FMU runs (issue 9, item 11).

One child process does what a sweep worker or a test process does: it checks and
extracts the FMUs a few times, then makes several short Simulation 2 runs through
``Execution``, then exits normally (``exit`` runs the C++ static destructors and the
FMU libraries' ``__attribute__((destructor))`` functions).  The parent runs that
child many times, with glibc's heap checks or under valgrind, and counts the exits
that are not clean: a non-zero exit code, or a glibc / valgrind error in stderr.

    .venv/bin/python dev/exit_stress.py                 # 20 tries, MALLOC_CHECK_=3
    .venv/bin/python dev/exit_stress.py --tries 5 --valgrind --runs 2
    .venv/bin/python dev/exit_stress.py --no-fix        # without robocosim's finaliser

dev/exit_corruption.gdb shows, in one such child, what the library's destructor does to
the heap at exit when robocosim's finaliser is off.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "sim2_task_space.toml"

MALLOC_DEBUG = "/usr/lib/x86_64-linux-gnu/libc_malloc_debug.so.0"

#: what glibc, MALLOC_CHECK_ and valgrind print when the heap is misused
HEAP_ERRORS = re.compile(r"corrupted|double free|free\(\): invalid|malloc\(\)|munmap_chunk|"
                         r"Invalid (read|write|free)|ERROR SUMMARY: [1-9]|"
                         r"Aborted|Segmentation fault|core dumped")

CHILD = r"""
import shutil, sys
from fmpy import extract
from robocosim.orchestrator.core.pythonfmu_finaliser import Finaliser
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.core.fmu_check import check_fmu
from robocosim.orchestrator.system.scenario import load_scenario

runs, stop, no_fix = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3] == "1"
if no_fix:  # the behaviour before the fix: leave the pythonfmu finaliser to exit()
    Finaliser.run = lambda self: None
for fmu in ("Motor", "TwoLinkArm") * 2:
    path = f"{sys.argv[4]}/fmus/build/{fmu}.fmu"
    check_fmu(path)
    shutil.rmtree(extract(path))
sc = load_scenario(f"{sys.argv[4]}/scenarios/sim2_task_space.toml").copy(stop_time=stop)
for _ in range(runs):
    assert run_scenario(sc, logging_on=False).completed
print("runs done", flush=True)
"""


def child_command(runs: int, stop: float, no_fix: bool, valgrind: bool) -> list[str]:
    cmd = [sys.executable, "-c", CHILD, str(runs), str(stop), "1" if no_fix else "0", str(ROOT)]
    if valgrind:
        # uninitialised-value reports are CPython's and numpy's known noise; the
        # suppressions are glibc's own false positives (see the file)
        cmd = ["valgrind", "--error-exitcode=99", "--undef-value-errors=no",
               f"--suppressions={ROOT / 'dev' / 'valgrind-exit.supp'}", *cmd]
    return cmd


def child_env(valgrind: bool, perturb: int) -> dict[str, str]:
    env = dict(os.environ)
    if valgrind:
        env["PYTHONMALLOC"] = "malloc"  # valgrind sees every Python allocation
    else:
        # since glibc 2.34 MALLOC_CHECK_ works only with the debug malloc preloaded
        env["MALLOC_CHECK_"] = "3"
        env["MALLOC_PERTURB_"] = str(perturb)
        if Path(MALLOC_DEBUG).exists():
            env["LD_PRELOAD"] = MALLOC_DEBUG
    return env


def run_once(runs: int, stop: float, no_fix: bool, valgrind: bool, perturb: int,
             timeout: float) -> tuple[bool, int, str]:
    """(clean, exit code, the heap error lines) of one child process."""
    proc = subprocess.run(child_command(runs, stop, no_fix, valgrind), cwd=ROOT,
                          env=child_env(valgrind, perturb), capture_output=True, text=True,
                          timeout=timeout)
    errors = [line for line in proc.stderr.splitlines() if HEAP_ERRORS.search(line)]
    done = "runs done" in proc.stdout
    return proc.returncode == 0 and done and not errors, proc.returncode, "\n".join(errors[:6])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tries", type=int, default=20, help="child processes to run")
    ap.add_argument("--runs", type=int, default=8, help="Simulation 2 runs per child")
    ap.add_argument("--stop", type=float, default=0.05, help="stop time of each run, s")
    ap.add_argument("--valgrind", action="store_true", help="run each child under valgrind")
    ap.add_argument("--no-fix", action="store_true",
                    help="disable robocosim's pythonfmu finaliser (the behaviour before)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per child")
    args = ap.parse_args(argv)
    if args.valgrind and shutil.which("valgrind") is None:
        ap.error("valgrind is not installed")
    bad = 0
    for i in range(args.tries):
        perturb = 1 + (37 * i) % 254  # a different fill byte for freed memory each try
        clean, code, errors = run_once(args.runs, args.stop, args.no_fix, args.valgrind,
                                       perturb, args.timeout)
        bad += not clean
        print(f"try {i + 1:3d}: exit {code:4d} {'clean' if clean else 'NOT CLEAN'}"
              + (f"\n    {errors.replace(chr(10), chr(10) + '    ')}" if errors else ""),
              flush=True)
    mode = "valgrind" if args.valgrind else "MALLOC_CHECK_=3"
    print(f"{bad} of {args.tries} exits not clean ({mode}, {args.runs} runs of "
          f"{args.stop} s each, fix {'off' if args.no_fix else 'on'})")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
