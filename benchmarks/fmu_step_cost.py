"""Cost of one doStep of each robocosim FMU at h = 1 ms, called through fmpy.

    .venv/bin/python benchmarks/fmu_step_cost.py [--steps N] [--repeat R]

Reports the best of R repeats, in microseconds per call: doStep alone, and
the full exchange of one co-simulation step (setReal of the inputs, doStep,
getReal of the outputs) with fmpy's raw functions and preallocated arrays.
"""

from __future__ import annotations

import argparse
import json
import time

from robocosim.fmus.build import build_all
from robocosim.orchestrator.core.slave import Fmi2Slave

H = 1e-3
PORTS = {
    "Motor": (["u1", "u2", "qd1", "qd2"], ["i1", "i2", "tau1", "tau2"], {"u1": 2.0, "u2": 1.0}),
    "TwoLinkArm": (["tau1", "tau2"], ["q1", "q2", "qd1", "qd2", "x", "y", "vx", "vy"],
                   {"tau1": 5.0, "tau2": 2.0}),
}


def measure(path, name, steps, repeat):
    ins, outs, start = PORTS[name]
    s = Fmi2Slave(path, name)
    try:
        s.setup(0.0)
        s.enter_initialization_mode()
        s.set_value("q2_start" if name == "TwoLinkArm" else "i1_start", 0.5)
        s.exit_initialization_mode()
        for k, v in start.items():
            s.set_value(k, v)
        in_vrs, in_vals = s.real_port(ins)
        out_vrs, out_vals = s.real_port(outs)
        for j, n in enumerate(ins):
            in_vals[j] = start.get(n, 0.0)
        comp, do_step, set_real, get_real = s.component, s.raw_do_step, s.raw_set_real, \
            s.raw_get_real
        n_in, n_out = len(ins), len(outs)
        best_step = best_exchange = float("inf")
        k = 0
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(steps):
                do_step(comp, k * H, H, 1)
                k += 1
            best_step = min(best_step, (time.perf_counter() - t0) / steps)
            t0 = time.perf_counter()
            for _ in range(steps):
                set_real(comp, in_vrs, n_in, in_vals)
                do_step(comp, k * H, H, 1)
                get_real(comp, out_vrs, n_out, out_vals)
                k += 1
            best_exchange = min(best_exchange, (time.perf_counter() - t0) / steps)
        return {"do_step_us": 1e6 * best_step, "set_step_get_us": 1e6 * best_exchange}
    finally:
        s.free()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    fmus = build_all(log=lambda m: None)
    report = {name: measure(fmus[name], name, args.steps, args.repeat) for name in PORTS}
    print(f"{'FMU':<12} {'doStep [us]':>12} {'set+doStep+get [us]':>20}   (h = 1 ms, best of "
          f"{args.repeat} x {args.steps})")
    for name, r in report.items():
        print(f"{name:<12} {r['do_step_us']:12.2f} {r['set_step_get_us']:20.2f}")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
