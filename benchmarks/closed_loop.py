"""The whole closed loop of Simulation 2 side by side: robocosim, libcosimpy, ecospy.

    .venv/bin/python benchmarks/closed_loop.py [--steps N] [--repeat R] [--json FILE]
    .venv/bin/python benchmarks/closed_loop.py --stable-step     # the delay's stable step

One SSD for every tool (scenarios/systems/closed_loop: Controller.fmu, Motor.fmu,
TwoLinkArm.fmu), 0.1 ms steps, controller sampling every step. Measured, in one run
of this script, once pinned to one core (``taskset -c 0``) and once unpinned, each
in a fresh process that runs every tool in turn (best of R):

- robocosim, Python controller in the FMU's place (sim2_closed_loop_python: the
  native stepper, back in Python at every sample);
- robocosim, controller FMU, plain Jacobi (sim2_closed_loop: native stepper);
- robocosim, controller FMU stepped first (sim2_closed_loop_controller_first:
  Python stepper, a Gauss-Seidel stage);
- libcosimpy (the SSD as it is; its time-series observer records the signals);
- ecospy (the SSD as it is, parameter set ``start_on_path`` named at init; the
  signals read with get_real after every step, as a Python user records them);
  skipped, saying why, without Debian's libtbb12.

Each time is the run's wall time from loading the FMUs to freeing them. The
trajectories are checked before any time is printed, and the script fails (exit
1) naming the tool and signal when they differ: the controller-first run must be
the Python-controller run to the last bit (the FMU's commands one row later);
libcosim and ecos must give robocosim's plain-Jacobi trajectory to the last bit
when robocosim steps on their clocks (libcosim: integer nanoseconds, t_k = k h_ns /
1e9 and h = t_k+1 - t_k; ecos: t += h); their difference to robocosim's run on its
own clock t0 + k h is printed. Timings on a loaded machine: compare the ratios of one
run (each column is one process), not the absolute times across runs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
SCENARIOS = ROOT / "scenarios"
SYSTEM = SCENARIOS / "systems" / "closed_loop"
H = 1e-4
SIGNALS = {"x": ("arm", "x"), "y": ("arm", "y"), "q1": ("arm", "q1"), "q2": ("arm", "q2"),
           "i1": ("motor", "i1"), "i2": ("motor", "i2"), "u1": ("controller", "u1"),
           "u2": ("controller", "u2")}
PLANT = ("x", "y", "q1", "q2", "i1", "i2")
CONTROLLER_OUTPUTS = ("u1", "u2", "x_d", "y_d", "q1_d", "q2_d", "i1_d", "i2_d")
TOOLS = ("robocosim, Python controller", "robocosim, controller FMU, plain Jacobi",
         "robocosim, controller FMU first", "libcosimpy", "ecospy")


# -- one tool, one run: (wall time [s], {signal: values at t_1 .. t_N}) ---------------
def robocosim_run(scenario: str, steps: int):
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.system.scenario import load_scenario

    sc = load_scenario(SCENARIOS / scenario)
    sc.stop_time = steps * H
    result = run_scenario(sc, logging_on=False)
    if not result.completed:
        raise SystemExit(f"closed_loop: {scenario}: {result.stop_reason}")
    r = result.results
    return result.wall_time, {n: [float(v) for v in r[n][1:]] for n in SIGNALS}, result.stepper


def libcosim_run(steps: int):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    t0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(str(SYSTEM), step_size=int(round(H * 1e9)))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for name, i in index.items()}
    obs = CosimObserver.create_time_series(buffer_size=steps + 2)
    ex.add_observer(obs)
    for inst, var in SIGNALS.values():
        obs.start_time_series(index[inst], refs[inst][var], CosimVariableType.REAL)
    ex.step(steps)
    wall = time.perf_counter() - t0
    out = {}
    for name, (inst, var) in SIGNALS.items():
        _, step_numbers, values = obs.time_series_real_samples(index[inst], refs[inst][var],
                                                               from_step=1, sample_count=steps)
        if list(step_numbers) != list(range(1, steps + 1)):
            raise SystemExit(f"closed_loop: libcosim's time series of {name} is not steps 1 .. "
                             f"{steps}")
        out[name] = [float(v) for v in values]
    ex.stop()
    return wall, out


def ecos_run(steps: int):
    import importlib.util
    import stat

    spec = importlib.util.find_spec("ecospy")
    if spec is None:
        raise ImportError("ecospy not installed (pip install ecospy)")
    for f in (Path(spec.origin).parent / "binaries").iterdir():  # the wheel drops the x bit
        f.chmod(f.stat().st_mode | stat.S_IXUSR)
    try:
        from ecospy.EcosSimulation import EcosSimulation
    except OSError as err:
        raise ImportError(f"{err}; ecos needs Debian's libtbb12 (apt-get install libtbb12)") \
            from None
    t0 = time.perf_counter()
    names = [f"{i}::{v}" for i, v in SIGNALS.values()]
    rows = []
    with EcosSimulation(step_size=H, ssp_path=str(SYSTEM)) as sim:
        sim.init(parameter_set="start_on_path")  # ecos applies a parameter set when named
        get = sim.get_real
        for _ in range(steps):
            sim.step(1)
            rows.append([get(n) for n in names])
        sim.terminate()
    wall = time.perf_counter() - t0
    return wall, {n: [row[j] for row in rows] for j, n in enumerate(SIGNALS)}


def measure(steps: int, repeat: int) -> dict:
    """Every tool in this process, best of `repeat`; trajectories of the last repeat."""
    runs = {"robocosim, Python controller": lambda: robocosim_run(
                "sim2_closed_loop_python.toml", steps),
            "robocosim, controller FMU, plain Jacobi": lambda: robocosim_run(
                "sim2_closed_loop.toml", steps),
            "robocosim, controller FMU first": lambda: robocosim_run(
                "sim2_closed_loop_controller_first.toml", steps),
            "libcosimpy": lambda: libcosim_run(steps),
            "ecospy": lambda: ecos_run(steps)}
    out = {"affinity": sorted(os.sched_getaffinity(0)), "tools": {}}
    for tool, run in runs.items():
        best, traj, extra = math.inf, None, ""
        try:
            for _ in range(repeat):
                wall, traj, *rest = run()
                best = min(best, wall)
                extra = rest[0] if rest else ""
        except ImportError as err:
            out["tools"][tool] = {"skipped": str(err)}
            continue
        out["tools"][tool] = {"wall_s": best, "stepper": extra, "trajectory": traj}
    return out


# -- the comparison ------------------------------------------------------------------
def libcosim_clock(k: int, h: float) -> tuple[float, float]:
    """libcosim's time arithmetic: t_k = k * h_ns / 1e9, step t_k+1 - t_k in double."""
    ns = round(h * 1e9)
    t, t_next = (k * ns) / 1e9, ((k + 1) * ns) / 1e9
    return t, t_next - t


def ecos_clock():
    """ecos's: t_k+1 = t_k + h accumulated in double, h passed as it is."""
    now = [0.0]

    def clock(k: int, h: float) -> tuple[float, float]:
        t = now[0]
        now[0] = t + h
        return t, h
    return clock


def run_on_clock(steps: int, clock) -> dict:
    """robocosim's plain-Jacobi run of sim2_closed_loop with each step's (t, h) from
    `clock(k, h)` instead of t0 + k h (Python stepper); signals at t_1 .. t_N."""
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder
    from robocosim.orchestrator.run.execution import Execution
    from robocosim.orchestrator.system.scenario import load_scenario

    class OnClock(Execution):
        def _instantiate(self):
            super()._instantiate()
            step, t0 = self.algorithm.step, self.scenario.start_time

            def step_on_clock(t, h):
                step(*clock(round((t - t0) / h), h))
            self.algorithm.step = step_on_clock

    sc = load_scenario(SCENARIOS / "sim2_closed_loop.toml")
    sc.stop_time = steps * H
    recorder = TimeSeriesRecorder()
    OnClock(sc, [recorder], False, "python").run()
    r = recorder.results()
    return {n: [float(v) for v in r[n][1:]] for n in SIGNALS}


def check_trajectories(tools: dict, on_clock: dict) -> list[str]:
    """Every difference, in words (empty: all agree): the controller-first run is the
    Python controller's to the last bit; each peer is robocosim's plain Jacobi on the
    peer's clock to the last bit. Also notes each peer's largest difference to
    robocosim's run on its own clock t0 + k h (the clocks' last bits, amplified)."""
    import numpy as np

    problems = []
    py = tools["robocosim, Python controller"]["trajectory"]
    first = tools["robocosim, controller FMU first"]["trajectory"]
    jacobi = tools["robocosim, controller FMU, plain Jacobi"]["trajectory"]
    for n in PLANT:
        if first[n] != py[n]:
            problems.append(f"controller FMU first: {n} differs from the Python controller's "
                            "run (it must be equal to the last bit)")
    for n in ("u1", "u2"):  # the FMU's output after step k is its sample at t_k
        if first[n][1:] != py[n][:-1]:
            problems.append(f"controller FMU first: {n} is not the Python controller's "
                            "command one row later")
    for tool in ("libcosimpy", "ecospy"):
        theirs = tools[tool].get("trajectory")
        if theirs is None:
            continue
        for n in SIGNALS:
            if theirs[n] != on_clock[tool][n]:
                problems.append(f"{tool}: {n} differs from robocosim's plain Jacobi run on "
                                f"{tool}'s clock (it must be equal to the last bit)")
            a, b = np.asarray(jacobi[n]), np.asarray(theirs[n])
            tools[tool].setdefault("max_difference_own_clock", {})[n] = \
                float(np.max(np.abs(a - b))) / max(1.0, float(np.max(np.abs(a))))
    return problems


def task_error_mm(traj: dict, steps: int) -> float:
    """max |X_d(t_k) - X(t_k)| [mm] against the analytic path (models/trajectory)."""
    from robocosim.models.trajectory import Circle

    path = Circle()
    worst = 0.0
    for k in range(steps):
        (xd, yd), _, _ = path((k + 1) * H)
        worst = max(worst, math.hypot(xd - traj["x"][k], yd - traj["y"][k]))
    return 1e3 * worst


def worker(args) -> int:
    print(json.dumps(measure(args.steps, args.repeat)))
    return 0


def run_measurement(pinned: bool, args) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--steps",
           str(args.steps), "--repeat", str(args.repeat)]
    if pinned:
        if shutil.which("taskset") is None:
            raise SystemExit("closed_loop: taskset not found (apt-get install util-linux)")
        cmd = ["taskset", "-c", "0", *cmd]
    env = dict(os.environ)
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"closed_loop: the {'pinned' if pinned else 'unpinned'} measurement "
                         f"failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def report(args) -> int:
    columns = {"pinned (taskset -c 0)": run_measurement(True, args),
               "unpinned": run_measurement(False, args)}
    on_clock = {"libcosimpy": run_on_clock(args.steps, libcosim_clock),
                "ecospy": run_on_clock(args.steps, ecos_clock())}
    failed = False
    for label, m in columns.items():
        problems = check_trajectories(m["tools"], on_clock)
        for p in problems:
            print(f"closed_loop: {label}: trajectories differ: {p}", file=sys.stderr)
        failed = failed or bool(problems)
    if failed:
        print("closed_loop: FAILED: the tools did not compute the same closed loop",
              file=sys.stderr)
        return 1
    base = "robocosim, Python controller"
    print(f"Simulation 2 closed loop, {args.steps} steps of {H:g} s, best of {args.repeat}; "
          "wall time from loading the FMUs to freeing them")
    head = f"| {'tool':<42} |" + "".join(f" {c:<30} |" for c in columns)
    print(head)
    print("|" + "-" * 44 + "|" + "".join("-" * 32 + "|" for _ in columns))
    for tool in TOOLS:
        cells = []
        for m in columns.values():
            t = m["tools"][tool]
            if "skipped" in t:
                cells.append("skipped")
                continue
            per_step = 1e6 * t["wall_s"] / args.steps
            ratio = t["wall_s"] / m["tools"][base]["wall_s"]
            cells.append(f"{t['wall_s']:.2f} s, {per_step:.0f} us/step, {ratio:.2f}x")
        print(f"| {tool:<42} |" + "".join(f" {c:<30} |" for c in cells))
    for label, m in columns.items():
        for tool in TOOLS:
            t = m["tools"][tool]
            if "skipped" in t:
                print(f"{label}: {tool} skipped: {t['skipped']}")
    m = columns["unpinned"]["tools"]
    print("trajectories equal to the last bit: controller FMU first = Python controller "
          "(commands one row later); each peer = robocosim plain Jacobi on the peer's clock")
    for tool, t in m.items():
        if "max_difference_own_clock" in t:
            d = t["max_difference_own_clock"]
            print(f"{tool} against robocosim's plain Jacobi on t0 + k h: largest difference "
                  "relative to the signal's peak: "
                  + ", ".join(f"{n} {v:.1e}" for n, v in d.items()))
    print("max task error vs the analytic path: "
          + ", ".join(f"{tool}: {task_error_mm(m[tool]['trajectory'], args.steps):.4f} mm"
                      for tool in TOOLS[:3]))
    if args.json:
        for col in columns.values():
            for t in col["tools"].values():
                t.pop("trajectory", None)
        Path(args.json).write_text(json.dumps(columns, indent=2, allow_nan=False) + "\n")
    return 0


# -- the stable step of each coupling ------------------------------------------------
def stable(scenario: str, h: float, stop: float) -> tuple[bool, dict]:
    """One run at step (and controller period) h, judged as the sweep judges it."""
    from robocosim.orchestrator.outputs.metrics import compute_metrics
    from robocosim.orchestrator.run.execution import run_scenario
    from robocosim.orchestrator.studies.sweep import Stability
    from robocosim.orchestrator.system.scenario import load_scenario

    sc = load_scenario(SCENARIOS / scenario)
    steps = round(stop / h)  # a whole number of steps: the same end for every step
    sc.step_size, sc.stop_time = h, steps * h
    if sc.controller:
        sc.controller_period = h
    else:
        sc.start_values["controller.period"] = h
    result = run_scenario(sc, logging_on=False)
    if result.interrupted:  # Ctrl-C / SIGTERM stop the run; stop the bisection too
        raise SystemExit(128 + int(result.interrupted))
    # compute_metrics judges a controller FMU's sample at t_k (row k + 1) against the
    # measurements it was computed from, as the Python controller's rows (metrics.py)
    metrics = compute_metrics(result)
    row = {"status": "ok" if result.completed else "failed", **metrics}
    return Stability()(row), metrics


def bisect_stable_step(scenario: str, lo: float, hi: float, stop: float, tol: float = 0.1):
    """Geometric bisection between a stable `lo` and an unstable `hi` to `tol` relative."""
    ok_lo, _ = stable(scenario, lo, stop)
    ok_hi, _ = stable(scenario, hi, stop)
    if not ok_lo or ok_hi:
        raise SystemExit(f"closed_loop: {scenario}: {lo:g} s must be stable and {hi:g} s not "
                         f"(got {ok_lo}, {ok_hi}); widen the bracket")
    while hi / lo > 1 + tol:
        mid = math.sqrt(lo * hi)
        if stable(scenario, mid, stop)[0]:
            lo = mid
        else:
            hi = mid
    return lo, hi


def stable_step_report(args) -> int:
    print("maximum stable step (the sweep's criterion: task error <= 200 mm, |u| <= 200 V, "
          f"|i - i_d| <= 1 A after 50 ms), over {args.stable_stop:g} s, bisected to 10 %:")
    for scenario, lo, hi in (("sim2_closed_loop_python.toml", 1e-4, 2e-4),
                             ("sim2_closed_loop_controller_first.toml", 1e-4, 2e-4),
                             ("sim2_closed_loop.toml", 2.5e-5, 1e-4)):
        a, b = bisect_stable_step(scenario, lo, hi, args.stable_stop)
        print(f"  {scenario:<42} stable at {a * 1e3:.3f} ms, not at {b * 1e3:.3f} ms")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps of 0.1 ms (default: 2 s)")
    ap.add_argument("--repeat", type=int, default=1, help="best of R runs per tool")
    ap.add_argument("--json", help="also write the times here")
    ap.add_argument("--stable-step", action="store_true",
                    help="bisect the stable step of each coupling instead of timing")
    ap.add_argument("--stable-stop", type=float, default=2.0, help="run length [s] there")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.steps < 2 or args.repeat < 1:
        ap.error("--steps must be >= 2 and --repeat >= 1")
    if args.worker:
        return worker(args)
    if args.stable_step:
        return stable_step_report(args)
    return report(args)


if __name__ == "__main__":
    sys.exit(main())
