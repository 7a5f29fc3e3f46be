"""ECCO against Jacobi on Simulation 2: stable controller period, energy residual, cost.

    .venv/bin/python benchmarks/energy_coupling.py [--stop-time 2] \
        [--periods 1e-4,1.25e-4,1.5e-4,2e-4,2.4e-4,2.5e-4] [--reference] [--substeps N]

For each controller period T (the communication step of Jacobi, the macro step of
ECCO, whose micro steps lie in [T/100, T]): Jacobi with the Python stepper and with
the native one, ECCO, and with --reference the monolithic loop with the controller
sampled at T (studies/reference.py), with --substeps N Jacobi at a fixed step T/N
(the controller still sampling at T: as many steps as ECCO's micro steps, unadapted).
Each run is judged as the sweep judges it
(studies/sweep.py Stability: task error <= 200 mm, |u| <= 200 V, |i - i_d| <= 1 A
after 50 ms). Reported per run: the verdict, the current error after 50 ms, the
energy residual of the motor-arm bonds [J], ECCO's micro steps per controller
period, and the wall time per controller period against Jacobi's, all runs in this
one process (ratios from one run; the machine's load moves the absolute times).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
SCENARIO = HERE.parent / "scenarios" / "sim2_task_space.toml"


def run(scenario, period, stop, algorithm, stepper, substeps=1):
    from robocosim.orchestrator.outputs.metrics import compute_metrics
    from robocosim.orchestrator.run.execution import run_scenario

    sc = scenario.copy(stop_time=stop, step_size=period / substeps, controller_period=period,
                       algorithm=algorithm)
    result = run_scenario(sc, stepper=stepper)
    m = compute_metrics(result)
    m["status"] = "ok" if m["completed"] else "failed"
    m["per_period_s"] = result.wall_time * substeps / max(result.steps, 1)
    return m


def reference(scenario, period, stop):
    from robocosim.orchestrator.outputs.metrics import MetricsAccumulator
    from robocosim.orchestrator.studies.reference import run_reference

    ref = run_reference(scenario.copy(stop_time=stop, step_size=period,
                                      controller_period=period))
    acc = MetricsAccumulator(ref.dtype.names, float(ref["time"][0]), float(ref["time"][-1]))
    acc.add(ref)
    m = acc.metrics()
    m["status"] = "ok"
    return m


def main() -> int:
    import logging

    from robocosim.orchestrator.studies.sweep import Stability
    from robocosim.orchestrator.system.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=0.5)
    ap.add_argument("--periods", default="1e-4,1.25e-4,1.5e-4,2e-4,2.4e-4,2.5e-4")
    ap.add_argument("--reference", action="store_true")
    ap.add_argument("--substeps", type=int, default=0, help="also Jacobi at a step T/N")
    args = ap.parse_args()
    logging.getLogger("robocosim").setLevel(logging.ERROR)  # "not a whole number of steps"
    scenario = load_scenario(SCENARIO)
    if not scenario.power_bonds:
        raise SystemExit(f"{SCENARIO}: no [simulation] power_bonds")
    stable = Stability()
    periods = [float(p) for p in args.periods.split(",")]
    print(f"Simulation 2, {args.stop_time:g} s; stable = the sweep's thresholds\n")
    print("| T [ms] | run | stable | max \\|i - i_d\\| after 50 ms [A] | energy residual [J] "
          "| micro steps / T | wall / T vs Jacobi (python, native) |")
    print("|---|---|---|---|---|---|---|")
    verdicts = {}  # run -> [(T, stable)]
    for T in sorted(periods):
        rows = {"jacobi (python)": run(scenario, T, args.stop_time, "jacobi", "python"),
                "jacobi (native)": run(scenario, T, args.stop_time, "jacobi", "auto"),
                "ecco": run(scenario, T, args.stop_time, "ecco", "python")}
        if args.substeps > 1:
            rows[f"jacobi, T/{args.substeps} steps"] = run(scenario, T, args.stop_time, "jacobi",
                                                           "python", args.substeps)
        if args.reference:
            rows["monolithic reference"] = reference(scenario, T, args.stop_time)
        base_py = rows["jacobi (python)"]["per_period_s"]
        base_nat = rows["jacobi (native)"]["per_period_s"]
        for name, m in rows.items():
            ok = stable(m)
            verdicts.setdefault(name, []).append((T, ok))
            cost = (f"{m['per_period_s'] / base_py:.2f}, {m['per_period_s'] / base_nat:.2f}"
                    if "per_period_s" in m else "-")
            residual = m.get("energy_residual_J")
            micro = m.get("micro_steps")
            print(f"| {T * 1e3:.3g} | {name} | {'yes' if ok else 'no'} | "
                  f"{m['max_current_error_after_50ms_A']:.3g} | "
                  f"{'-' if residual is None else f'{residual:.3g}'} | "
                  f"{'-' if micro is None else f'{micro:.2f}'} | {cost} |")
    print("\nlargest period stable with every shorter one (of those run):")
    for name, seen in verdicts.items():
        good = [T for T, _ok in seen[:next((j for j, (_T, ok) in enumerate(seen) if not ok),
                                            len(seen))]]
        print(f"  {name}: {f'{good[-1] * 1e3:.3g} ms' if good else 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
