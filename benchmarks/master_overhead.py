"""The master's own cost per communication step, beside ecospy and libcosimpy.

    .venv/bin/python benchmarks/master_overhead.py [--steps N] [--repeat R]

Two small C FMUs (a lag and an integrator in a feedback loop, built here from
benchmarks/c_fmus/ with gcc and the FMI headers fmpy ships) do almost no work
per step, so each tool's time per step is its own overhead: getting, moving
and setting the coupled values and calling doStep. Measured in one run:
robocosim's Execution (Jacobi; native stepper with and without the
time-series recorder, native stepper returning to Python after every step as
with a controller sampling every step, and the pure-Python stepper), ecospy,
libcosimpy and a naive fmpy loop; best of R repeats. ecospy needs
Debian's libtbb12 (``apt-get install libtbb12``); a peer that cannot load is
reported as such.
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


def build_system(folder: Path) -> Path:
    from robocosim.fmus.cfmu import build_c_fmu

    build_c_fmu(HERE / "c_fmus" / "lag.h",
                MD.format(name="Lag", guid="{robocosim-bench-lag}", p="T", pv=0.05, y0=1.0),
                "Lag", folder / "Lag.fmu")
    build_c_fmu(HERE / "c_fmus" / "integrator.h",
                MD.format(name="Integrator", guid="{robocosim-bench-integrator}", p="k", pv=20.0,
                          y0=0.0), "Integrator", folder / "Integrator.fmu")
    (folder / "SystemStructure.ssd").write_text(SSD)
    return folder


def best_of(repeat, fn):
    times, value = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
    return min(times), value


def time_robocosim(system, steps, repeat, record, stepper="native", chunk=None):
    """Wall time of Execution.run per step (set-up is subtracted by the caller).

    ``chunk=1`` makes the native stepper return to Python after every step, as it
    does when a controller samples at every step (the controller's own time is not
    part of the master's cost, so no controller runs here).
    """
    from robocosim.orchestrator.execution import Execution
    from robocosim.orchestrator.observers import TimeSeriesRecorder
    from robocosim.orchestrator.scenario import Scenario

    sc = Scenario(path=None, system=system, stop_time=steps * H, step_size=H)
    times = []
    for _ in range(repeat):
        ex = Execution(sc, [TimeSeriesRecorder()] if record else [], stepper=stepper)
        if chunk:
            ex.CHUNK = chunk
        result = ex.run()
        assert result.completed, result.stop_reason
        times.append(result.wall_time)
    return min(times) / steps


def time_setup(system):
    """Instantiate and initialize, without stepping: subtracted from robocosim's wall time."""
    from robocosim.orchestrator.execution import Execution
    from robocosim.orchestrator.scenario import Scenario

    sc = Scenario(path=None, system=system, stop_time=H, step_size=H)
    t0 = time.perf_counter()
    Execution(sc, []).run()
    return time.perf_counter() - t0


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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="robocosim_bench_") as tmp:
        system = build_system(Path(tmp))
        setup = min(time_setup(system) for _ in range(3))
        report = {}
        for label, fn in (
            ("robocosim native (no recording)",
             lambda: time_robocosim(system, args.steps, args.repeat, False) - setup / args.steps),
            ("robocosim native (recording)",
             lambda: time_robocosim(system, args.steps, args.repeat, True) - setup / args.steps),
            ("robocosim native, Python every step",
             lambda: time_robocosim(system, args.steps, args.repeat, True, chunk=1)
             - setup / args.steps),
            ("robocosim Python stepper (recording)",
             lambda: time_robocosim(system, args.steps, args.repeat, True, "python")
             - setup / args.steps),
            ("ecospy", lambda: time_ecospy(system, args.steps, args.repeat)),
            ("libcosimpy", lambda: time_libcosimpy(system, args.steps, args.repeat)),
            ("naive fmpy loop", lambda: time_naive_fmpy(system, args.steps, args.repeat)),
        ):
            try:
                report[label] = 1e6 * fn()
            except Exception as err:  # a peer that cannot run here is reported, not hidden
                report[label] = f"unavailable: {type(err).__name__}: {err}"
    peers = [v for k, v in report.items() if k in ("ecospy", "libcosimpy")
             and isinstance(v, float)]
    fastest = min(peers) if peers else None
    print(f"per communication step, 2 C FMUs, h = {H} s, {args.steps} steps, "
          f"best of {args.repeat} (pid {os.getpid()})")
    for label, v in report.items():
        if isinstance(v, float):
            ratio = f"  ratio to fastest peer {v / fastest:5.2f}" if fastest else ""
            print(f"  {label:<34} {v:7.2f} us{ratio}")
        else:
            print(f"  {label:<34} {v}")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
