"""Implicit coupling on algebraic loops of known solution: the accepted fixed point is
the loop's solution, or the hold that cannot give it is refused by name.

Two static gains y = k u + c (tests/fmu_sources/FeedthroughGain.py) connected in a loop,
a.y -> b.u and b.y -> a.u, are the equations y_a = k_a y_b + c_a, y_b = k_b y_a + c_b:
for k_a = 0.5, k_b = 1, c = 0 the only solution is y_a = y_b = 0; with c_a = 1 it is
y_a = y_b = c_a / (1 - k_a k_b) = 2. Before this check the default mean hold
"converged" to y_a = 0.0714, y_b = 0.2857 on the first loop.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, build_pythonfmu, write_ssd
from robocosim.orchestrator.cli.main import main


@pytest.fixture(scope="module")
def gain_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gain")
    return build_pythonfmu(ROOT / "tests" / "fmu_sources" / "FeedthroughGain.py", out,
                           handle_state=True)


def _loop(tmp_path, gain_fmu, hold, c_a, inner="gauss-seidel"):
    ssd = write_ssd(tmp_path / "loop.ssd", {"a": gain_fmu, "b": gain_fmu},
                    [("a.y", "b.u"), ("b.y", "a.u")], connectors=[("ya", "output")])
    ssd.write_text(ssd.read_text().replace(
        "</ssd:Connections>",
        '<ssd:Connection startElement="a" startConnector="y" endConnector="ya"/>'
        "</ssd:Connections>"))
    out = tmp_path / f"run_{hold}_{c_a}_{inner}"
    scenario = tmp_path / f"loop_{hold}_{c_a}_{inner}.toml"
    scenario.write_text(f"""name = "loop"
system = "{ssd}"
[simulation]
stop_time = 0.01
step_size = 1e-3
algorithm = "implicit"
implicit_hold = "{hold}"
implicit_inner = "{inner}"
implicit_tolerance = 1e-10
implicit_max_iterations = 200
[start_values]
"a.k" = 0.5
"b.k" = 1.0
"a.c" = {c_a}
""")
    code = main(["run", str(scenario), "--no-plots", "--output-dir", str(out)])
    return code, out


@pytest.mark.parametrize("inner", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("c_a, solution", [(0.0, 0.0), (1.0, 2.0)])
def test_the_end_hold_converges_to_the_algebraic_loops_solution(
        tmp_path, gain_fmu, c_a, solution, inner):
    code, out = _loop(tmp_path, gain_fmu, "end", c_a, inner)
    assert code == 0
    rows = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    # every step after the first: y_a = c_a / (1 - 0.5), to the tolerance
    np.testing.assert_allclose(rows["ya"][1:], solution, atol=1e-8)


@pytest.mark.parametrize("c_a", [0.0, 1.0])
def test_the_mean_hold_on_an_algebraic_loop_is_refused_not_reported_converged(
        tmp_path, gain_fmu, capsys, c_a):
    code, out = _loop(tmp_path, gain_fmu, "mean", c_a)
    err = capsys.readouterr().err
    assert code == 1, err
    assert re.search(r'implicit_hold = "mean": the connections (a\.y -> b\.y -> a\.y|'
                     r'b\.y -> a\.y -> b\.y) form an algebraic loop', err), err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and "algebraic loop" in metrics["stop_reason"]


@pytest.fixture(scope="module")
def fixed_step_gain(tmp_path_factory) -> Path:
    """The same gain, declared unable to vary its step (it cannot be asked at h / 2) and
    with no dependencies in its ModelStructure (pythonfmu writes none: every input)."""
    out = tmp_path_factory.mktemp("fixed_gain")
    return build_pythonfmu(ROOT / "tests" / "fmu_sources" / "FeedthroughGain.py", out,
                           handle_state=True, flags=["--no-variable-step"])


def test_the_mean_hold_judges_an_fmu_without_variable_steps_by_its_model_structure(
        tmp_path, fixed_step_gain, capsys):
    code, out = _loop(tmp_path, fixed_step_gain, "mean", 1.0)
    err = capsys.readouterr().err
    assert code == 1 and "form an algebraic loop" in err, err
    code, out = _loop(tmp_path, fixed_step_gain, "end", 1.0)
    assert code == 0
    rows = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows["ya"][1:], 2.0, atol=1e-8)


def test_the_mean_hold_takes_a_feedthrough_in_a_chain_as_any_signal(tmp_path, gain_fmu):
    """a -> b, no way back: no algebraic loop, the mean hold runs. The source a is a
    constant 1.5 (k = 0.5, c = 1, its unconnected input at its start 1), which it outputs
    from its first step on (y is computed in do_step: 0 at t = 0); b holds the mean of
    a.y's two ends over each step: 0.75 after the first, 1.5 from then on."""
    ssd = write_ssd(tmp_path / "chain.ssd", {"a": gain_fmu, "b": gain_fmu},
                    [("a.y", "b.u")], connectors=[("yb", "output")])
    ssd.write_text(ssd.read_text().replace(
        "</ssd:Connections>",
        '<ssd:Connection startElement="b" startConnector="y" endConnector="yb"/>'
        "</ssd:Connections>"))
    scenario = tmp_path / "chain.toml"
    scenario.write_text(f"""name = "chain"
system = "{ssd}"
[simulation]
stop_time = 0.01
step_size = 1e-3
algorithm = "implicit"
implicit_hold = "mean"
[start_values]
"a.k" = 0.5
"a.c" = 1.0
"b.k" = 1.0
""")
    out = tmp_path / "run"
    assert main(["run", str(scenario), "--no-plots", "--output-dir", str(out)]) == 0
    rows = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    assert rows["yb"][0] == 0.0 and rows["yb"][1] == 0.75
    np.testing.assert_allclose(rows["yb"][2:], 1.5, rtol=1e-12)
