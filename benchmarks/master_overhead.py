"""The master's own cost per communication step, beside ecospy and libcosimpy.

    .venv/bin/python benchmarks/master_overhead.py [--steps N] [--repeat R]
                                                   [--pinning both|pinned|unpinned]

Two small C FMUs (a lag and an integrator in a feedback loop, built here from
benchmarks/c_fmus/ with gcc and the FMI headers fmpy ships) do almost no work
per step, so each tool's time per step is its own overhead: getting, moving
and setting the coupled values and calling doStep. Each tool runs in a process
of its own, twice: pinned to one core (``taskset -c 0``: no thread hand-offs
between cores) and unpinned (both cores). Measured: robocosim's Execution
(Jacobi; native stepper with and without the time-series recorder; native
stepper returning to Python after every step; "controller in the loop": a
Python controller that reads y = int.y at every step and commands nothing, so
the dynamics stay the peers' and its cost is the master's plumbing -- measure,
call the law, check and hold its result -- in robocosim's C controller loop;
and the pure-Python stepper), ecospy, libcosimpy and a naive fmpy loop; best of
R repeats.

Every tool's trajectory (both outputs every STRIDE steps and at the end) is
checked against robocosim's: the benchmark fails, loudly, if any differs by more
than 1e-12 (relative); the largest difference is printed. ecospy needs libtbb12
(Debian's ``apt-get install libtbb12``, or ``LD_LIBRARY_PATH`` set to the lib
folder of PyPI's ``tbb`` wheel); a peer that cannot load is reported as such.
Ratios are from one run of this script; under load absolute numbers inflate.
"""

from __future__ import annotations

import argparse
import json
import os
import stat
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{guid}"
  generationTool="robocosim benchmark" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous"
      initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="{p}" valueReference="2" causality="parameter" variability="fixed">
      <Real start="{pv}"/></ScalarVariable>
    <ScalarVariable name="y_start" valueReference="3" causality="parameter" variability="fixed">
      <Real start="{y0}"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/></Outputs>
    <InitialUnknowns><Unknown index="2"/></InitialUnknowns></ModelStructure>
</fmiModelDescription>
"""

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
 xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="loop">
 <ssd:System name="loop">
  <ssd:Elements>
   <ssd:Component name="lag" source="Lag.fmu">
    <ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
     <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
   </ssd:Component>
   <ssd:Component name="int" source="Integrator.fmu">
    <ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
     <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
   </ssd:Component>
  </ssd:Elements>
  <ssd:Connections>
   <ssd:Connection startElement="lag" startConnector="y" endElement="int" endConnector="u"/>
   <ssd:Connection startElement="int" startConnector="y" endElement="lag" endConnector="u"/>
  </ssd:Connections>
 </ssd:System>
</ssd:SystemStructureDescription>
"""

H = 1e-3

#: the same loop with a system output y = int.y, for a controller that reads it every step
PROBE_SSD = SSD.replace(
    '<ssd:System name="loop">',
    '<ssd:System name="loop">\n  <ssd:Connectors><ssd:Connector name="y" kind="output">'
    '<ssc:Real/></ssd:Connector></ssd:Connectors>').replace(
    "  </ssd:Connections>",
    '   <ssd:Connection startElement="int" startConnector="y" endConnector="y"/>\n'
    "  </ssd:Connections>")


def _probe_controller():
    """A Python controller that reads y at every step and commands nothing: the loop's
    dynamics stay the peers', and what it costs is the master's plumbing (reading the
    measurements, calling the law, checking and holding its result) plus one call of a
    law that does nothing."""
    from robocosim.controllers import registry
    from robocosim.controllers.base import DiscreteController

    class Probe(DiscreteController):
        name = "bench_probe"
        inputs = ("y",)

        def step(self, t, y):
            return (), ()

    registry.CONTROLLERS[Probe.name] = Probe
    return Probe.name


def build_system(folder: Path) -> Path:
    from robocosim.fmus.cfmu import build_c_fmu

    build_c_fmu(HERE / "c_fmus" / "lag.h",
                MD.format(name="Lag", guid="{robocosim-bench-lag}", p="T", pv=0.05, y0=1.0),
                "Lag", folder / "Lag.fmu")
    build_c_fmu(HERE / "c_fmus" / "integrator.h",
                MD.format(name="Integrator", guid="{robocosim-bench-integrator}", p="k", pv=20.0,
                          y0=0.0), "Integrator", folder / "Integrator.fmu")
    (folder / "SystemStructure.ssd").write_text(SSD)
    (folder / "WithProbe.ssd").write_text(PROBE_SSD)
    return folder


def best_of(repeat, fn):
    times, value = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
    return min(times), value


def time_robocosim(system, steps, repeat, record, stepper="native", chunk=None,
                   controller=False):
    """Wall time of Execution.run per step (set-up is subtracted by the caller).

    ``chunk=1`` makes the native stepper return to Python after every step, without a
    controller; ``controller=True`` runs the probe controller at every step (the loop
    with a system output y: robocosim's controller loop, native/rcloop.c).
    """
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder
    from robocosim.orchestrator.run.execution import Execution
    from robocosim.orchestrator.system.scenario import Scenario

    def scenario(n):
        if controller:
            return Scenario(path=None, system=Path(system) / "WithProbe.ssd",
                            stop_time=n * H, step_size=H, controller=_probe_controller(),
                            controller_period=H, initial_from_controller=False)
        return Scenario(path=None, system=system, stop_time=n * H, step_size=H)

    def wall(n):
        ex = Execution(scenario(n), [TimeSeriesRecorder()] if record else [], stepper=stepper)
        if chunk:
            ex.CHUNK = chunk
        result = ex.run()
        assert result.completed, result.stop_reason
        return result.wall_time

    # per step: the difference of a run of `steps` and one of steps / 5 (set-up cancels)
    short = max(1, steps // 5)
    return min((wall(steps) - wall(short)) / (steps - short) for _ in range(repeat))


def time_naive_fmpy(system, steps, repeat):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves = {}
    for name, fmu in (("lag", "Lag.fmu"), ("int", "Integrator.fmu")):
        path = str(system / fmu)
        md = read_model_description(path)
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves[name] = s
    lag, integ = slaves["lag"], slaves["int"]

    def loop():
        for k in range(steps):
            t = k * H
            y_lag, y_int = lag.getReal([1])[0], integ.getReal([1])[0]
            integ.setReal([0], [y_lag])
            lag.setReal([0], [y_int])
            lag.doStep(t, H)
            integ.doStep(t, H)

    best, _ = best_of(repeat, loop)
    for s in slaves.values():
        s.terminate()
        s.freeInstance()
    return best / steps


def time_ecospy(system, steps, repeat):
    import ecospy

    bins = Path(ecospy.__file__).parent / "binaries"
    for f in bins.iterdir():  # the wheel ships its helper binaries without the x bit
        f.chmod(f.stat().st_mode | stat.S_IXUSR)
    from ecospy.EcosSimulation import EcosSimulation

    def run():
        with EcosSimulation(step_size=H, ssp_path=str(system)) as sim:
            sim.init()
            t0 = time.perf_counter()
            sim.step(steps)
            return time.perf_counter() - t0

    return min(run() for _ in range(repeat)) / steps


def time_libcosimpy(system, steps, repeat):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)

    def run():
        ex = CosimExecution.from_ssp_file(str(system), step_size=int(round(H * 1e9)))
        ex.step(1)
        t0 = time.perf_counter()
        ex.step(steps)
        return time.perf_counter() - t0

    return min(run() for _ in range(repeat)) / steps


STRIDE = 1000  # trajectory samples for the cross-tool check


def trajectory_robocosim(system, steps):
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder
    from robocosim.orchestrator.run.execution import Execution
    from robocosim.orchestrator.system.scenario import Scenario

    sc = Scenario(path=None, system=system, stop_time=steps * H, step_size=H)
    r = Execution(sc, [TimeSeriesRecorder()]).run().results
    return [[float(r["lag.y"][k]), float(r["int.y"][k])]
            for k in list(range(0, steps, STRIDE)) + [steps]]


def trajectory_fmpy(system, steps):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves = {}
    for name, fmu in (("lag", "Lag.fmu"), ("int", "Integrator.fmu")):
        path = str(system / fmu)
        md = read_model_description(path)
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves[name] = s
    lag, integ = slaves["lag"], slaves["int"]
    rows = []
    for k in range(steps + 1):
        y_lag, y_int = lag.getReal([1])[0], integ.getReal([1])[0]
        if k % STRIDE == 0 or k == steps:
            rows.append([y_lag, y_int])
        if k == steps:
            break
        integ.setReal([0], [y_lag])
        lag.setReal([0], [y_int])
        lag.doStep(k * H, H)
        integ.doStep(k * H, H)
    for s in slaves.values():
        s.terminate()
        s.freeInstance()
    return rows


def trajectory_ecospy(system, steps):
    _ecospy_ready()
    from ecospy.EcosSimulation import EcosSimulation

    rows = []
    with EcosSimulation(step_size=H, ssp_path=str(system)) as sim:
        sim.init()
        done = 0
        while True:
            rows.append([sim.get_real("lag::y"), sim.get_real("int::y")])
            if done == steps:
                break
            n = min(STRIDE, steps - done)
            sim.step(n)
            done += n
    return rows


def trajectory_libcosimpy(system, steps):
    """Rows at k = STRIDE, 2 STRIDE, ... and the end (libcosim shows no values before its
    first step: row 0 is None and is not compared)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(system), step_size=int(round(H * 1e9)))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    index = {n: ex.slave_index_from_instance_name(n) for n in ("lag", "int")}
    rows, done = [None], 0
    while done < steps:
        n = min(STRIDE - done % STRIDE, steps - done)
        ex.step(n)
        done += n
        rows.append([obs.last_real_values(index[name], [1])[0] for name in ("lag", "int")])
    return rows


def _ecospy_ready():
    import ecospy

    bins = Path(ecospy.__file__).parent / "binaries"
    for f in bins.iterdir():  # the wheel ships its helper binaries without the x bit
        f.chmod(f.stat().st_mode | stat.S_IXUSR)


TOOLS = {
    "robocosim native (no recording)":
        lambda sys_, n, r, setup: time_robocosim(sys_, n, r, False),
    "robocosim native (recording)":
        lambda sys_, n, r, setup: time_robocosim(sys_, n, r, True),
    "robocosim, Python every step":
        lambda sys_, n, r, setup: time_robocosim(sys_, n, r, True, chunk=1),
    "robocosim, controller in the loop":
        lambda sys_, n, r, setup: time_robocosim(sys_, n, r, True,
                                                         controller=True),
    "robocosim Python stepper (recording)":
        lambda sys_, n, r, setup: time_robocosim(sys_, n, r, True, "python"),
    "ecospy": lambda sys_, n, r, setup: time_ecospy(sys_, n, r),
    "libcosimpy": lambda sys_, n, r, setup: time_libcosimpy(sys_, n, r),
    "naive fmpy loop": lambda sys_, n, r, setup: time_naive_fmpy(sys_, n, r),
}
def trajectory_robocosim_controlled(system, steps):
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder
    from robocosim.orchestrator.run.execution import Execution
    from robocosim.orchestrator.system.scenario import Scenario

    sc = Scenario(path=None, system=Path(system) / "WithProbe.ssd", stop_time=steps * H,
                  step_size=H, controller=_probe_controller(), controller_period=H,
                  initial_from_controller=False)
    r = Execution(sc, [TimeSeriesRecorder()]).run().results
    return [[float(r["lag.y"][k]), float(r["y"][k])]
            for k in list(range(0, steps, STRIDE)) + [steps]]


TRAJECTORIES = {"robocosim": trajectory_robocosim,
                "robocosim, controller in the loop": trajectory_robocosim_controlled,
                "ecospy": trajectory_ecospy,
                "libcosimpy": trajectory_libcosimpy, "naive fmpy loop": trajectory_fmpy}


def child(args):
    """One tool (or one trajectory) in this process: prints one JSON line."""
    system = Path(args.system)
    try:
        if args.tool.startswith("trajectory:"):
            value = TRAJECTORIES[args.tool.split(":", 1)[1]](system, args.steps)
        else:
            setup = 0.0  # robocosim: set-up cancels in the difference of two run lengths
            if args.tool == "ecospy":
                _ecospy_ready()
            value = 1e6 * TOOLS[args.tool](system, args.steps, args.repeat, setup)
        print(json.dumps({"ok": value}))
    except Exception as err:  # a peer that cannot run here is reported, not hidden
        print(json.dumps({"error": f"unavailable: {type(err).__name__}: {err}"}))


def _in_child(system, tool, steps, repeat, pinned):
    import subprocess

    cmd = [sys.executable, __file__, "--child", tool, "--system", str(system),
           "--steps", str(steps), "--repeat", str(repeat)]
    if pinned:
        cmd = ["taskset", "-c", "0", *cmd]
    done = subprocess.run(cmd, capture_output=True, text=True)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        return {"error": f"unavailable: exit {done.returncode}: "
                         f"{(done.stderr.strip().splitlines() or ['?'])[-1]}"}
    return json.loads(lines[-1])


def check_trajectories(system, steps) -> dict:
    """Every tool's sampled trajectory against robocosim's; SystemExit when one differs."""
    import math

    got = {tool: _in_child(system, f"trajectory:{tool}", steps, 1, False)
           for tool in TRAJECTORIES}
    want = got["robocosim"].get("ok")
    if want is None:
        raise SystemExit(f"FAILED: robocosim's trajectory: {got['robocosim']['error']}")
    report = {}
    for tool, answer in got.items():
        if tool == "robocosim":
            continue
        if "error" in answer:
            report[tool] = answer["error"]
            continue
        rows = answer["ok"]
        start = 1 if rows[0] is None else 0  # libcosim: compared from its first step on
        pairs = list(zip(want[start:], rows[start:]))
        worst = max(abs(a - b) / max(1.0, abs(a)) for w, r in pairs for a, b in zip(w, r))
        if len(rows) != len(want) or not math.isfinite(worst) or worst > 1e-12:
            raise SystemExit(f"FAILED: {tool}'s trajectory differs from robocosim's "
                             f"(largest relative difference {worst:.3g}, {len(rows)} rows "
                             f"against {len(want)})")
        report[tool] = worst
    return report


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--pinning", choices=["both", "pinned", "unpinned"], default="both")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--system", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        args.tool = args.child
        return child(args)
    modes = {"both": (True, False), "pinned": (True,), "unpinned": (False,)}[args.pinning]
    with tempfile.TemporaryDirectory(prefix="robocosim_bench_") as tmp:
        system = build_system(Path(tmp))
        checked = check_trajectories(system, min(args.steps, 20_000))
        table = {}
        for pinned in modes:
            for tool in TOOLS:
                answer = _in_child(system, tool, args.steps, args.repeat, pinned)
                table[(tool, pinned)] = answer.get("ok", answer.get("error"))
    print(f"per communication step, 2 C FMUs, h = {H} s, {args.steps} steps, best of "
          f"{args.repeat}, each tool in its own process (pid {os.getpid()})")
    header = "".join(f"{'pinned (1 core)' if p else 'unpinned (2 cores)':>28}" for p in modes)
    print(f"  {'':<38}{header}")
    for tool in TOOLS:
        cells = ""
        for pinned in modes:
            v = table[(tool, pinned)]
            peer = table.get(("ecospy", pinned))
            if isinstance(v, float):
                ratio = f" ({v / peer:4.2f}x ecospy)" if isinstance(peer, float) else ""
                cells += f"{v:9.3f} us{ratio:>17}"
            else:
                cells += f"  {str(v)[:60]}"
        print(f"  {tool:<38}{cells}")
    print("  trajectories against robocosim's (largest relative difference): "
          + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                      for k, v in checked.items()))
    print(json.dumps({"per_step_us": {f"{t} | {'pinned' if p else 'unpinned'}": v
                                      for (t, p), v in table.items()},
                      "trajectory_check": checked}))


if __name__ == "__main__":
    main()
