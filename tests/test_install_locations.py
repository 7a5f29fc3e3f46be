"""Where robocosim reads its shipped files and writes what it builds (locations.py).

The installed layout is simulated here by `is_checkout` returning False, with
$ROBOCOSIM_CACHE in a temporary folder; tests/test_installed_wheel.py runs the real
wheel. The truth they check against: the XDG base directory spec (the user cache is
$XDG_CACHE_HOME/robocosim on Linux) and the shipped files themselves.
"""

from __future__ import annotations

import sys

import pytest
from conftest import ROOT, SCENARIOS
from robocosim.fmus import build
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.common import locations
from robocosim.orchestrator.common.errors import ScenarioError
from robocosim.orchestrator.system.scenario import load_scenario


@pytest.fixture
def installed_layout(monkeypatch, tmp_path):
    """robocosim as if installed from the wheel, its cache in tmp_path/cache."""
    monkeypatch.setattr(locations, "is_checkout", lambda: False)
    monkeypatch.setenv("ROBOCOSIM_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_the_user_cache_is_xdg_unless_robocosim_cache_says_where(monkeypatch, tmp_path):
    monkeypatch.delenv("ROBOCOSIM_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    if sys.platform.startswith("linux"):
        assert locations.cache_root() == tmp_path / "xdg" / "robocosim"
    monkeypatch.setenv("ROBOCOSIM_CACHE", str(tmp_path / "mine"))
    assert locations.cache_root() == tmp_path / "mine"


def test_a_checkout_builds_into_fmus_build_as_before():
    assert locations.is_checkout() and locations.root() == ROOT
    assert build.default_build_dir() == ROOT / "fmus" / "build"
    assert build.shipped_fmu(ROOT / "fmus" / "build" / "Motor.fmu") == \
        ROOT / "fmus" / "build" / "Motor.fmu"


def test_installed_the_shipped_fmus_are_read_from_the_cache_and_no_other_path(
        installed_layout, tmp_path):
    from robocosim.orchestrator.core.native import build_dir, library_path, loop_path

    cache_dir = build.default_build_dir()
    assert cache_dir.parent == installed_layout / "fmus"
    assert cache_dir.name.startswith(locations.platform_tag() + "-")
    assert build.shipped_fmu(locations.shipped_build_dir() / "Motor.fmu") == \
        cache_dir / "Motor.fmu"
    theirs = tmp_path / "fmus" / "build" / "Motor.fmu"  # a user's folder of the same shape
    assert build.shipped_fmu(theirs) == theirs
    assert build_dir().parent == installed_layout / "native"
    assert library_path().parent == loop_path().parent == build_dir()


def test_the_cache_key_changes_with_a_source(tmp_path):
    a, b = tmp_path / "a.c", tmp_path / "b.c"
    a.write_text("int x;")
    b.write_text("int x;")
    same = locations.keyed_cache_dir("native", [a])
    assert locations.keyed_cache_dir("native", [a]) == same
    b.write_text("int y;")
    assert locations.keyed_cache_dir("native", [b]) != same


def test_installed_a_missing_shipped_fmu_is_built_on_demand_into_the_cache(
        installed_layout, capsys):
    from robocosim.orchestrator.core.fmu_check import check_fmu

    path = build.shipped_fmu(locations.shipped_build_dir() / "TwoLinkArm.fmu")
    assert not path.exists()
    md = check_fmu(path)
    assert md.modelName == "TwoLinkArm" and path.is_file()
    assert build.built_digest(path) == build.source_digest("TwoLinkArm")
    assert "TwoLinkArm.fmu is not built yet: building it into" in capsys.readouterr().err
    assert path.is_relative_to(installed_layout)  # the cache, not the package


def test_a_bare_name_is_the_shipped_scenario_and_a_file_of_that_name_comes_first(
        tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_scenario("sim2_task_space").path == SCENARIOS / "sim2_task_space.toml"
    own = tmp_path / "sim2_task_space"  # what the user typed is a file here: it is used
    own.write_text((SCENARIOS / "sim1_joint_space.toml").read_text().replace(
        'system = "systems/motor_arm"', f'system = "{SCENARIOS / "systems" / "motor_arm"}"'))
    assert load_scenario("sim2_task_space").name == "sim1_joint_space"
    with pytest.raises(ScenarioError, match=r"sim2_task_spac: no such scenario file, and no "
                       r"shipped scenario of that name \(shipped: sim1_joint_space, "):
        load_scenario("sim2_task_spac")


def test_examples_lists_and_copies_the_shipped_files_and_never_overwrites(tmp_path, capsys,
                                                                         monkeypatch):
    assert main(["examples"]) == 0
    listed = capsys.readouterr().out
    assert all(f"  {p.stem} " in listed for p in SCENARIOS.glob("*.toml"))
    monkeypatch.chdir(tmp_path)
    assert main(["examples", "--copy", "ex"]) == 0
    assert "robocosim build --sources ex/fmus --out ex/fmus/build" in capsys.readouterr().out
    for src in [*SCENARIOS.rglob("*.toml"), *SCENARIOS.rglob("*.ssd"),
                ROOT / "fmus" / "motor_fmu.py", ROOT / "fmus" / "c" / "fmi2_cs_skeleton.c",
                *(ROOT / "examples" / "pendulum").glob("*.[pt]*")]:
        rel = src.relative_to(ROOT)
        assert (tmp_path / "ex" / rel).read_bytes() == src.read_bytes(), rel
    assert not (tmp_path / "ex" / "fmus" / "build.py").exists()  # the build's, not a source
    edited = tmp_path / "ex" / "scenarios" / "sim2_task_space.toml"
    edited.write_text("# mine\n" + edited.read_text())
    assert main(["examples", "--copy", "ex"]) == 2
    assert "ex/scenarios/" in capsys.readouterr().err
    assert edited.read_text().startswith("# mine\n")  # nothing was written over
    # the copy's SSDs name the copy's FMUs: not built yet, the error says how
    assert main(["run", "ex/scenarios/sim2_task_space.toml", "--stop-time", "0.01",
                 "--no-plots", "--output-dir", "o"]) == 2
    assert "ex/fmus/build/Motor.fmu: FMU file not found; build it with `robocosim build " \
           "--sources ex/fmus --out ex/fmus/build`" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["sweep", "robustness"])
def test_a_study_takes_the_shipped_scenario_by_name_as_its_path(command, tmp_path, monkeypatch):
    """A study hands its SCENARIO to workers and keys: the bare name becomes the shipped
    file's path at the command line (before: 'scenario file not found' in every run)."""
    from robocosim.orchestrator.cli.main import make_parser

    monkeypatch.chdir(tmp_path)
    argv = [command, "sim2_task_space", "--step-sizes", "1e-4", "--output-dir", "o"]
    args = make_parser().parse_args(argv)
    assert args.scenario == SCENARIOS / "sim2_task_space.toml"
    (tmp_path / "sim2_task_space").mkdir()  # a folder of that name here: what was typed
    args = make_parser().parse_args(argv)
    assert str(args.scenario) == "sim2_task_space"


def test_installed_a_cache_that_cannot_be_written_is_refused_saying_how_to_move_it(
        installed_layout, monkeypatch, tmp_path):
    from robocosim.orchestrator.common.errors import FmuError
    from robocosim.orchestrator.core.fmu_check import check_fmu

    (tmp_path / "afile").write_text("")
    monkeypatch.setenv("ROBOCOSIM_CACHE", str(tmp_path / "afile"))  # a file: no folder in it
    with pytest.raises(FmuError, match=r"Motor.fmu: FMU file not found and cannot be built: "
                       r".*afile/fmus/.*: cannot write the FMUs here: .*; the cache is there: "
                       r"set ROBOCOSIM_CACHE to a folder you can write"):
        check_fmu(build.shipped_fmu(locations.shipped_build_dir() / "Motor.fmu"))
