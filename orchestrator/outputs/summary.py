"""The one-screen summary ``robocosim run`` prints."""

from __future__ import annotations

from pathlib import Path

UNITS = (("max_task_error_mm", "max task error", "mm"),
         ("rms_task_error_mm", "rms task error", "mm"),
         ("final_task_error_mm", "final task error", "mm"),
         ("max_joint_error_mrad", "max joint error vs q_hat_d", "mrad"),
         ("max_voltage_V", "max |u|", "V"),
         ("max_current_A", "max |i|", "A"),
         ("max_current_error_A", "max |i - i_d|", "A"),
         ("max_current_error_after_50ms_A", "max |i - i_d| after 50 ms", "A"),
         ("cosim_error_mm", "co-simulation error vs reference", "mm"))


def print_header(sc, stream=None) -> None:
    """What is about to run, printed before the first step (a long run says what it is
    before it starts)."""
    import sys

    out = stream or sys.stdout
    if sc.controller:  # its sample period as the scenario (or command line) gave it
        period = sc.controller_period or sc.step_size
        ctl = f"{sc.controller} every {period:g} s"
    else:  # a controller FMU, if any, is one of the system's components
        ctl = "none in the master (a controller FMU, if any, is a component of the system)"
    print(f"scenario   {sc.name}  ({sc.path or 'the system alone, open loop'})", file=out)
    print(f"system     {sc.system}", file=out)
    print(f"controller {ctl}, step {sc.step_size:g} s, {sc.algorithm}, to "
          f"t = {sc.stop_time:g} s", file=out, flush=True)


def print_summary(result, metrics: dict, files=(), stream=None, header=False) -> None:
    """The verdict on the first line (``UNSTABLE: |i - i_d| after 50 ms 5.96 A > 1 A``),
    then the run and its numbers; `header`: the scenario's lines first (when they were not
    printed before the run)."""
    import sys

    out = stream or sys.stdout
    sc = result.scenario
    if header:
        print_header(sc, out)
    if "stable" in metrics:  # the one verdict (orchestrator/outputs/verdict.py)
        from .verdict import verdict_cell

        word = verdict_cell(metrics["stable"])
        print(f"{word if word != 'not judged' else 'NOT JUDGED'}: "
              f"{metrics.get('stability_reason', '')}", file=out)
    state = "completed" if result.completed else f"STOPPED: {result.stop_reason}"
    print(f"run        {result.steps} steps to t = {result.stop_time_reached:g} s in "
          f"{result.wall_time:.2f} s wall: {state}", file=out)
    for key, label, unit in UNITS:
        value = metrics.get(key)
        if value is not None:
            # 4 decimals, or 4 significant digits where those would round it away
            shown = (f"{value:12.4f}" if 1e-2 <= abs(value) < 1e7 or value == 0
                     else f"{value:12.4g}" if abs(value) < 1e7 else f"{value:12.4e}")
            print(f"  {label:<32s} {shown} {unit}", file=out)
    margin = metrics.get("stability_margin")
    if margin is not None:
        at = metrics.get("margin_at")
        where = f" (least stable window at t = {at:g} s)" if at is not None else ""
        print(f"  {'stability margin':<32s} {margin:12.4g} 1/s{where}", file=out)
    if files:  # as they are now: a file deleted during the run is said missing, not listed
        here = [f for f in files if Path(f).exists()]
        gone = [f for f in files if not Path(f).exists()]
        if here:
            print(f"files      {Path(here[0]).parent}/: " + ", ".join(Path(f).name
                                                               for f in here), file=out)
        if gone:
            print(f"missing    {', '.join(str(f) for f in gone)} (written, then removed "
                  "during the run)", file=out)
