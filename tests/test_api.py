"""The Python API (robocosim.run, sweep, robustness) and `robocosim plot`: the same runs
and the same one-line mistakes as the command line, and the README's example runs."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common.errors import RobocosimError

import robocosim

SIM2 = SCENARIOS / "sim2_task_space.toml"


def readme_python_example() -> str:
    """The README's Python example: the python block under its "From Python" heading."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## From Python", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_importing_robocosim_loads_neither_the_api_nor_numpy():
    code = ("import sys, robocosim; "
            "print(sorted(m for m in ('numpy', 'robocosim.api', 'fmpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
    assert callable(robocosim.run) and "run" in dir(robocosim)


def test_api_run_gives_the_command_lines_results(tmp_path):
    r = robocosim.run(SIM2, stop_time=0.1, set={"controller.beta": 100.0})
    assert main(["run", str(SIM2), "--stop-time", "0.1", "--set", "controller.beta=100",
                 "--no-plots", "--output-dir", str(tmp_path / "cli")]) == 0
    from fmpy.util import read_csv

    cli = read_csv(str(tmp_path / "cli" / "results.csv"))
    assert r.columns == cli.dtype.names
    for name in r.columns:
        np.testing.assert_allclose(r[name], cli[name], rtol=1e-15, atol=0, err_msg=name)
    assert r.status == "completed" and r.completed and r.stop_reason == "completed"
    # the one stability verdict: the command's, margin included
    cli_metrics = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    assert (r.stable, r.stability_reason) == (cli_metrics["stable"],
                                              cli_metrics["stability_reason"])
    assert r.metrics["stability_margin"] == cli_metrics["stability_margin"]
    assert r.verdict == {True: "stable", False: "UNSTABLE", None: "not judged"}[r.stable]
    assert r.metrics["max_task_error_mm"] > 0
    assert r.provenance["stop_time_s"] == 0.1 and r.provenance["digests"]
    assert not (tmp_path / "api").exists() and r.output_dir is None


def test_api_run_writes_the_run_files_only_when_asked(tmp_path):
    r = robocosim.run(SIM2, stop_time=0.05, output_dir=tmp_path / "run")
    assert {p.name for p in (tmp_path / "run").iterdir()} == {"results.csv", "metrics.json",
                                                              "run.json"}
    back = r.to_csv(tmp_path / "again.csv")
    assert back.read_text() == (tmp_path / "run" / "results.csv").read_text()


@pytest.mark.parametrize("options, words", [
    ({"step_size": 0}, "--step-size 0: must be a finite number > 0 [s]"),
    ({"step_size": "1e-4"}, "step_size='1e-4': must be a number"),
    ({"stop_time": 0.20005}, "stop time 0.20005 s is not a whole number of 0.0001 s steps"),
    ({"set": {"arm.nope": 1}}, "arm has no variable 'nope'"),
    ({"set": {"controller.beta": "x"}}, "parameter beta = 'x'"),
    ({"set": [("arm.m2", 1)]}, "must be a dict NAME -> value"),
    ({"algorithm": "foo"}, "algorithm 'foo' is not one of jacobi"),
    ({"record_every": 0}, "--record-every 0: record every n-th step needs a whole number"),
])
def test_api_mistakes_are_the_command_lines_one_line_errors(options, words):
    with pytest.raises(RobocosimError) as err:
        robocosim.run(SIM2, **options)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_api_missing_scenario_and_unknown_column_are_named():
    with pytest.raises(RobocosimError, match="nope.toml: scenario file not found"):
        robocosim.run("nope.toml")
    r = robocosim.run(SIM2, stop_time=0.01)
    with pytest.raises(RobocosimError, match="no column 'xx'"):
        r["xx"]
    with pytest.raises(RobocosimError, match="no column 'xx'"):
        r.plot(["x", "xx"])


def test_api_study_options_are_the_commands_and_refused_by_name(tmp_path):
    with pytest.raises(RobocosimError, match=r"robocosim.sweep\(\): no option 'step_sizs' "
                                             r"\(options: .*step_sizes"):
        robocosim.sweep(SIM2, step_sizs=[1e-4], output_dir=tmp_path)
    with pytest.raises(RobocosimError, match="argument --workers: invalid whole number: 'x'"):
        robocosim.sweep(SIM2, step_sizes=[1e-4], workers="x", output_dir=tmp_path)
    with pytest.raises(RobocosimError, match="give output_dir"):
        robocosim.robustness(SIM2, step_sizes=[1e-4], output_dir=None)


def test_api_sweep_returns_its_tables(tmp_path):
    s = robocosim.sweep(SIM2, step_sizes=[1e-4, 2e-4], stop_time=0.05, workers=1,
                        no_margin=True, no_bisect=True, output_dir=tmp_path / "sw")
    runs = s["runs"]
    assert s.status == 0 and len(runs) == 2 and "max_stable_step" in s.tables
    assert sorted(runs["step_size"]) == [1e-4, 2e-4]
    assert np.all(runs["max_task_error_mm"] > 0)


def test_plot_command_writes_a_png_and_refuses_an_unknown_signal(tmp_path, capsys):
    r = robocosim.run(SIM2, stop_time=0.02)
    csv = r.to_csv(tmp_path / "results.csv")
    assert main(["plot", str(csv), "x", "x_d"]) == 0
    png = tmp_path / "results-x-x_d.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(csv), "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("robocosim: error: no column 'nope'") and "\n" not in err
    assert main(["plot", str(tmp_path / "missing.csv")]) == 2
    capsys.readouterr()
    assert main(["plot", str(csv), "x", "--output", str(tmp_path / "x.pdf")]) == 2
    assert "plot writes a PNG; name it .png" in capsys.readouterr().err
    assert not (tmp_path / "x.pdf").exists()
    with pytest.raises(RobocosimError, match=r"x\.svg: the plot is written as a PNG"):
        r.plot(["x"], path=tmp_path / "x.svg")
    header_only = tmp_path / "header.csv"
    header_only.write_text('"time","x"\n')
    assert main(["plot", str(header_only), "x"]) == 2
    assert "no rows to plot (a header only" in capsys.readouterr().err


def test_readme_python_example_runs(tmp_path, monkeypatch):
    code = readme_python_example()
    assert 5 <= len(code.strip().splitlines()) <= 12  # "a ten-line example"
    (tmp_path / "scenarios").symlink_to(SCENARIOS)  # it names the scenario as a clone has it
    monkeypatch.chdir(tmp_path)  # and writes its files here
    names = {"__name__": "__readme__"}
    exec(compile(code, "README.md", "exec"), names)
    assert isinstance(names["r"], robocosim.Result) and names["r"].status == "completed"
    written = sorted(p.name for p in tmp_path.iterdir() if p.name != "scenarios")
    assert written and all((tmp_path / n).stat().st_size > 0 for n in written)


def test_api_run_that_stops_early_returns_what_it_recorded_and_says_why():
    r = robocosim.run(SIM2, step_size=2e-3)  # the loop diverges at this step
    assert r.status == "stopped" and not r.completed
    assert r.stable is False and r.verdict == "UNSTABLE"  # an unfinished run is not stable
    assert "non-finite" in r.stop_reason
    assert 1 < len(r["time"]) < 1001 and r.metrics["completed"] is False
    assert r.provenance["completed"] is False and r.provenance["stop_reason"] == r.stop_reason


def test_api_study_keywords_spell_the_commands_options():
    from robocosim.api import _argv

    argv = _argv("robustness", "s.toml", {
        "step_sizes": [1e-4, 1.25e-4], "vary": {"arm.m2": "0.5:2", "controller.motor_factor":
                                               "0.9:3"},
        "criterion": ["max_task_error_mm<=20"], "no_margins": True, "no_report": False,
        "samples": None, "output_dir": "out/rb"})
    assert argv == ["robustness", "s.toml", "--step-sizes", "0.0001,0.000125",
                    "--vary", "arm.m2=0.5:2", "--vary", "controller.motor_factor=0.9:3",
                    "--criterion", "max_task_error_mm<=20", "--no-margins",
                    "--output-dir", "out/rb"]


def test_a_study_from_a_script_without_a_main_guard_says_so(tmp_path):
    """Dask's workers are new Python processes that import the script again: without
    `if __name__ == "__main__":` each would run the study (and every run before it)
    once more. The workers' copies stop at once with one line; the script is told why."""
    script = tmp_path / "unguarded.py"
    script.write_text(
        "import robocosim\n"
        "print('body', flush=True)\n"
        f"robocosim.sweep({str(SIM2)!r}, step_sizes=[1e-4], stop_time=0.01, "
        f"no_margin=True, no_bisect=True, workers=1, output_dir={str(tmp_path / 'sw')!r})\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 1
    assert done.stdout.count("body") >= 1
    assert "robocosim.sweep: called again by a worker process importing" in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert "the Dask workers did not start" in last and '__name__ == "__main__"' in last
    runs = tmp_path / "sw" / "runs.csv"  # no run was made
    assert not runs.exists() or len(runs.read_text().strip().splitlines()) <= 1


def test_api_keywords_take_numpy_numbers_and_refuse_what_is_not_meant():
    # 0.0625 is exact in float32; the value is honoured as given (float32(1e-4) is not 1e-4)
    r = robocosim.run(SIM2, stop_time=np.float32(0.0625), step_size=np.float64(1e-4),
                      margin=False)
    assert r.completed and r.provenance["stop_time_s"] == 0.0625
    with pytest.raises(RobocosimError, match=r"output_dir=5: must be a path"):
        robocosim.run(SIM2, stop_time=0.005, output_dir=5)
    for key in ("margin", "overwrite", "strict_units", "plots"):  # "no" would be true
        with pytest.raises(RobocosimError, match=rf"{key}='no': give True or False"):
            robocosim.run(SIM2, stop_time=0.005, **{key: "no"})
    with pytest.raises(RobocosimError, match=r"no_margin='yes': a flag, give True or False"):
        robocosim.sweep(SIM2, step_sizes=[1e-4], no_margin="yes", output_dir="unused")
