"""The Modelica Association's Reference FMUs, run by robocosim as fmpy runs them (issue 18).

Six FMI 2.0 co-simulation FMUs written by no one here (tests/fmu_sources/reference_fmus:
a bouncing ball with state events inside the step, a Van der Pol oscillator, the
Dahlquist test equation, a stair counter with an Integer output, one that reads its
resource file, and a feedthrough block with Real, Integer, Boolean, Enumeration and
String ports), each as a plain SSP 1.0 system of one component. Every recorded column
of every row must equal fmpy's simulate_fmu on the same communication points, bit for
bit (both run t_k = t0 + k h and read the same FMU). Then a chain of two of them
against the FMI 2.0 master written in test_fmi_ssp_conformance.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import reference_fmus
import std_fmus
from conftest import STEPPERS, requires_native_stepper
from test_fmi_ssp_conformance import assert_same_rows, reference, run

#: model -> (stop time, communication step): the DefaultExperiment where it has both
CASES = {"BouncingBall": (3.0, 1e-2), "VanDerPol": (20.0, 1e-2), "Dahlquist": (10.0, 0.1),
         "Stair": (10.0, 0.2), "Resource": (1.0, 0.1), "Feedthrough": (2.0, 0.1)}
#: models with Real outputs only (the native stepper exchanges Real signals)
REAL_ONLY = ("BouncingBall", "VanDerPol", "Dahlquist")


@pytest.fixture(scope="module")
def ref(tmp_path_factory) -> dict[str, Path]:
    from robocosim.fmus.cfmu import CompileError

    try:
        return reference_fmus.build_all(tmp_path_factory.mktemp("reference_fmus"))
    except CompileError as err:
        if err.missing_compiler:
            pytest.skip(f"the Reference FMUs are C: {err}; install gcc (apt-get install gcc)")
        raise


def _fmpy(fmu: Path, stop: float, h: float):
    from fmpy import simulate_fmu

    return simulate_fmu(str(fmu), stop_time=stop, output_interval=h,
                        fmi_type="CoSimulation")


# the native stepper hands Integer and Boolean signals to the Python stepper
# (test_fmi_ssp_conformance.py checks that): it runs the Real-only models
@pytest.mark.parametrize("model, stepper",
                         [(m, "python") for m in CASES]
                         + [pytest.param(m, "native", marks=requires_native_stepper)
                            for m in REAL_ONLY])
def test_a_reference_fmu_gives_fmpys_rows_bit_for_bit(ref, tmp_path, model, stepper):
    stop, h = CASES[model]
    system = std_fmus.write_ssd(tmp_path / model, {"m": ref[model]}, [], stop=stop, step=h)
    result = run(system, stepper)
    assert result.completed, result.stop_reason
    ours, theirs = result.results, _fmpy(ref[model], stop, h)
    recorded = [c.split(".", 1)[1] for c in ours.dtype.names if c != "time"]
    # every output fmpy records that a table of numbers can hold (String cannot)
    assert sorted(recorded) == sorted(n for n in theirs.dtype.names if n != "time"
                                      and theirs.dtype[n].kind not in "UO")
    # Stair asks to terminate at t = 9 s (fmi2Terminated): both end there, complete
    end = 9.0 if model == "Stair" else stop
    assert len(ours) == len(theirs) == int(round(end / h)) + 1
    assert result.stop_time_reached == pytest.approx(end)
    np.testing.assert_array_equal(ours["time"], theirs["time"])
    for name in recorded:
        np.testing.assert_array_equal(ours[f"m.{name}"], theirs[name].astype(float),
                                      err_msg=f"{model}.{name}")


def test_the_bouncing_ball_bounces_and_its_resource_reader_reads(ref, tmp_path):
    """Not only equal to fmpy: what the models are. The ball starts at h = 1 m, falls and
    bounces (v changes sign upwards, h stays >= 0 up to the solver's step); Resource's y
    is the first character of its resources/y.txt ('a', 97)."""
    ball = run(std_fmus.write_ssd(tmp_path / "ball", {"m": ref["BouncingBall"]}, [],
                                  stop=3.0, step=1e-2)).results
    assert ball["m.h"][0] == 1.0 and ball["m.h"].min() > -1e-2
    assert np.any((ball["m.v"][:-1] < 0) & (ball["m.v"][1:] > 0))  # a bounce
    text = (reference_fmus.SOURCES / "Resource" / "y.txt").read_text()
    res = run(std_fmus.write_ssd(tmp_path / "res", {"m": ref["Resource"]}, [], stop=1.0,
                                 step=0.1)).results
    assert set(res["m.y"]) == {float(ord(text[0]))}


def test_a_string_output_is_said_not_recorded(ref, tmp_path, caplog):
    system = std_fmus.write_ssd(tmp_path / "ft", {"m": ref["Feedthrough"]}, [], stop=0.2,
                                step=0.1)
    with caplog.at_level("WARNING", logger="robocosim"):
        run(system)
    assert any("not recorded: m.String_output (String)" in r.getMessage()
               for r in caplog.records), caplog.text


@pytest.mark.parametrize("stepper", STEPPERS)
def test_a_chain_of_reference_fmus_gives_the_fmi_masters_rows(ref, tmp_path, stepper):
    """VanDerPol.x0 -> Feedthrough.Float64_continuous_input (direct feedthrough), through
    a linear transformation: robocosim against the FMI 2.0 master of
    test_fmi_ssp_conformance.py (Initialization Mode with the input set from its source,
    then Jacobi steps), every Real output on every row."""
    comps = {"osc": ref["VanDerPol"], "ft": ref["Feedthrough"]}
    links = [("osc.x0", "ft.Float64_continuous_input", 2.0, 0.5)]
    system = std_fmus.write_ssd(tmp_path / "chain", comps, links, stop=2.0, step=1e-2)
    result = run(system, stepper, outputs=["osc.x0", "osc.x1", "ft.Float64_*_output"])
    assert result.completed, result.stop_reason
    assert result.results["ft.Float64_continuous_output"][0] == 2.0 * 2.0 + 0.5  # x0(0) = 2
    expected = reference(comps, links, {}, 2.0, 1e-2)
    assert_same_rows(result, expected)
