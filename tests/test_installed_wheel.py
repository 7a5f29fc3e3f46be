"""robocosim as a user installs it: the wheel, not editable, in a fresh venv.

SLOW (3.5 minutes on 2 busy cores, a third of it pip; marked ``installed``, deselect
with ``-m "not installed"``): builds the wheel of this checkout, installs it into a new venv
with the locked dependencies (requirements-lock.txt, so the results can be compared
number for number), and from an empty folder runs what docs/install.md promises: a
shipped scenario by its bare name, the list and an edited copy of the examples, and a
quick `robocosim reproduce` of that copy. Each result must equal the editable
checkout's, byte for byte, and nothing may be written into the install (its files,
sizes and mtimes are the same at the end). Needs the package index (pip), as CI has.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

pytestmark = [pytest.mark.installed, pytest.mark.timeout(900)]

CASES = ("torque_rigid_arm", "torque_law_on_motors", "sim1_joint_space",
         "sim1_joint_space_no_robust", "sim2_task_space")


def _sh(cmd, **kw) -> subprocess.CompletedProcess:
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    return done


def _ok(cmd, **kw) -> subprocess.CompletedProcess:
    done = _sh(cmd, **kw)
    assert done.returncode == 0, f"{cmd}: exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*"))}


class Installed:
    def __init__(self, tmp: Path):
        self.tmp = tmp
        # built from a copy of the sources: setuptools would write build/ and *.egg-info
        # into the checkout, and a stale build/lib there would go into the wheel
        src = tmp / "src"
        shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
            ".git", ".venv", "build", "_build", "out", "results", "*.egg-info", "__pycache__",
            ".pytest_cache", ".ruff_cache"))
        wheels = tmp / "wheel"
        _ok([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", wheels, src])
        (wheel,) = wheels.glob("robocosim-*.whl")
        venv = tmp / "venv"
        _ok([sys.executable, "-m", "venv", venv])
        self.python = venv / "bin" / "python"
        _ok([self.python, "-m", "pip", "install", "--quiet", "--require-hashes", "-r",
             ROOT / "requirements-lock.txt"])
        # no --no-deps: pip checks the wheel's own dependency list against what is there
        _ok([self.python, "-m", "pip", "install", "--quiet", wheel])
        purelib = _ok([self.python, "-c", "import sysconfig; print(sysconfig.get_paths()"
                       "['purelib'])"]).stdout.strip()
        self.package = Path(purelib) / "robocosim"
        self.cache = tmp / "cache"
        self.env = {k: v for k, v in os.environ.items()
                    if k not in ("PYTHONPATH", "VIRTUAL_ENV", "ROBOCOSIM_FMU_CACHE")}
        self.env.update(PATH=f"{venv / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}",
                        HOME=str(tmp / "home"), ROBOCOSIM_CACHE=str(self.cache),
                        MPLBACKEND="Agg")
        self.before = _snapshot(self.package)

    def robocosim(self, *args, cwd: Path, ok=True) -> subprocess.CompletedProcess:
        cwd.mkdir(parents=True, exist_ok=True)
        cmd = [self.python.parent / "robocosim", *args]
        return _ok(cmd, cwd=cwd, env=self.env) if ok else _sh(cmd, cwd=cwd, env=self.env)

    def assert_install_untouched(self):
        after = _snapshot(self.package)
        assert after == self.before, (
            "written into the install: "
            f"{sorted(set(after.items()) ^ set(self.before.items()))[:5]}")


@pytest.fixture(scope="module")
def installed(tmp_path_factory, fmus) -> Installed:
    return Installed(tmp_path_factory.mktemp("installed"))


def _checkout(*args, cwd: Path) -> subprocess.CompletedProcess:
    cwd.mkdir(parents=True, exist_ok=True)
    return _ok([sys.executable, "-m", "robocosim", *args], cwd=cwd)


def test_installed_runs_a_shipped_scenario_by_name_from_an_empty_folder_as_the_checkout(
        installed, tmp_path):
    assert installed.package.is_relative_to(installed.tmp)  # not the checkout's robocosim
    done = installed.robocosim("run", "sim2_task_space", "--stop-time", "0.2",
                               "--output-dir", "out", cwd=tmp_path / "empty")
    assert "is not built yet: building it into" in done.stderr  # on demand, said once
    _checkout("run", "sim2_task_space", "--stop-time", "0.2", "--output-dir", "out",
              cwd=tmp_path / "checkout")
    ours = (tmp_path / "empty" / "out" / "results.csv").read_bytes()
    assert ours == (tmp_path / "checkout" / "out" / "results.csv").read_bytes()
    assert len(ours.splitlines()) == 1 + 2001  # the header, t = 0, 1e-4, ..., 0.2 s
    for png in ("task_space_path.png", "voltages.png"):
        assert (tmp_path / "empty" / "out" / png).stat().st_size > 0
    # the Python API, installed, from the empty folder: the same run, the same numbers
    api = _ok([installed.python, "-c", "import robocosim; "
               "r = robocosim.run('sim2_task_space', stop_time=0.2); "
               "print(repr(float(r['x'][-1])), repr(float(r['i2'][-1])), r.verdict)"],
              cwd=tmp_path / "empty", env=installed.env).stdout.split()
    header, *_, last = ours.decode().splitlines()
    row = dict(zip([h.strip('"') for h in header.split(",")], last.split(",")))
    assert [float(api[0]), float(api[1])] == [float(row["x"]), float(row["i2"])]
    # the FMUs it ran were built into the cache, in a folder keyed by Python/platform
    # and the digest of the sources, and only those it needed
    built = sorted(installed.cache.glob("fmus/*/*.fmu"))
    assert {p.name for p in built} == {"Motor.fmu", "TwoLinkArm.fmu"}
    assert all(re.fullmatch(r"cp3\d+-.+-[0-9a-f]{16}", p.parent.name) for p in built), built
    components = json.loads((tmp_path / "empty" / "out" / "run.json").read_text())
    assert str(installed.cache) in json.dumps(components)  # run.json names what it ran
    installed.assert_install_untouched()


def test_installed_examples_list_copy_and_a_quick_reproduce_equal_the_checkouts(
        installed, tmp_path):
    listed = installed.robocosim("examples", cwd=tmp_path).stdout
    assert all(f"  {case} " in listed for case in CASES)
    # reproduce's default scenarios are the shipped ones, wherever it is started: all five
    # are read, then the output folder (a file here) is refused, before any run
    (tmp_path / "afile").write_text("")
    refused = installed.robocosim("reproduce", "--output-dir", "afile", cwd=tmp_path, ok=False)
    assert refused.returncode == 2 and "afile" in refused.stderr \
        and "--scenarios" not in refused.stderr, refused.stderr

    outputs = {}
    for who in ("installed", "checkout"):
        work = tmp_path / who
        run = installed.robocosim if who == "installed" else _checkout
        run("examples", "--copy", "ex", cwd=work)
        for case in CASES:  # the edit: a 0.2 s run of each case
            toml = work / "ex" / "scenarios" / f"{case}.toml"
            toml.write_text(toml.read_text().replace("stop_time = 2.0", "stop_time = 0.2"))
        if who == "installed":  # the copy's FMUs are its own: the error says how to build
            missing = run("reproduce", "--scenarios", "ex/scenarios", cwd=work, ok=False)
            assert missing.returncode == 2
            assert "ex/fmus/build/TwoLinkArm.fmu: FMU file not found; build it with " \
                   "`robocosim build --sources ex/fmus --out ex/fmus/build`" in missing.stderr
        run("build", "--sources", "ex/fmus", "--out", "ex/fmus/build", cwd=work)
        done = _sh([*((installed.python.parent / "robocosim",) if who == "installed" else
                      (sys.executable, "-m", "robocosim")),
                    "reproduce", "--scenarios", "ex/scenarios", "--output-dir", "rep"],
                   cwd=work, env=installed.env if who == "installed" else None)
        assert done.returncode in (0, 1), done.stderr  # 1: a claim fails on 0.2 s runs
        outputs[who] = work / "rep"
    # the system of one's own in the copy: its FMU built with pythonfmu where it is, as its
    # README says, then run by the installed robocosim
    own = tmp_path / "installed" / "ex" / "examples" / "pendulum"
    _ok([installed.python.parent / "pythonfmu", "build", "-f", "MotorPendulum.py"], cwd=own,
        env=installed.env)
    ran = installed.robocosim("run", "pendulum.toml", "--stop-time", "0.1", "--no-plots",
                              cwd=own)
    assert "100 steps to t = 0.1 s" in ran.stdout and "completed" in ran.stdout
    a, b = (json.loads((outputs[w] / "reproduction.json").read_text())
            for w in ("installed", "checkout"))
    for report in (a, b):  # how long a run took is the one number that may differ
        for metrics in report["metrics"].values():
            metrics.pop("wall_time_s")
    assert a == b
    for case in CASES:
        assert (outputs["installed"] / case / "results.csv").read_bytes() == \
            (outputs["checkout"] / case / "results.csv").read_bytes(), case
    installed.assert_install_untouched()
