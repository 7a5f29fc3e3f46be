"""Trust at the edges: a value typed twice, a folder of another kind or still being written,
a mistake every run of a sweep would hit: each refused by name, before any work."""

import argparse
import json
import os
import re

import pytest
from conftest import SCENARIOS
from robocosim.orchestrator import run_folder
from robocosim.orchestrator.cli import main, make_parser
from robocosim.orchestrator.run_folder import LOCK_NAME, FolderBusy, FolderLock
from robocosim.orchestrator.studies.robustness_table import StudyTable
from robocosim.orchestrator.studies.table import RunTable

SIM2 = SCENARIOS / "sim2_task_space.toml"
RIGID = SCENARIOS / "torque_rigid_arm.toml"
CLOSED = SCENARIOS / "sim2_closed_loop.toml"


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# -- 1. an option given twice ------------------------------------------------------------------

def _single_valued_options():
    """(subcommand, option, two values) for every option of every subcommand that takes one
    value, read from the parser itself: an option added later is covered too."""
    parser = make_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    found = [(None, a) for a in parser._actions]
    found += [(name, a) for name, p in sub.choices.items() for a in p._actions]
    for name, a in found:
        if type(a).__name__ == "GivenOnceStore" or (
                isinstance(a, argparse._StoreAction) and a.option_strings):
            values = list(a.choices)[:2] if a.choices else ["1", "2"]
            yield name, max(a.option_strings, key=len), values


OPTIONS = list(_single_valued_options())


def test_every_subcommand_has_its_single_valued_options_covered():
    commands = {c for c, _, _ in OPTIONS}
    assert {None, "run", "sweep", "robustness", "report", "reproduce", "build"} <= commands
    assert len(OPTIONS) > 40  # run, sweep and robustness alone have over 40


@pytest.mark.parametrize("command, option, values", OPTIONS,
                         ids=[f"{c or 'robocosim'} {o}" for c, o, _ in OPTIONS])
def test_a_single_valued_option_given_twice_is_refused_naming_both_values(command, option,
                                                                          values, capsys):
    first, second = values
    argv = [option, first, option, second]
    argv = argv + ["info", "x"] if command is None else [command, *argv]
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    line = _one_error_line(capsys)
    assert f"argument {option}" in line or f"/{option}" in line, line
    assert f"given twice ({option} {first} and {option} {second}); give it once" in line


def test_the_same_option_twice_by_an_abbreviation_or_with_equals_is_refused(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", str(SIM2), "--stop-time=1", "--stop-t", "2"])
    assert stop.value.code == 2
    assert "--stop-time: given twice (--stop-time 1 and --stop-time 2)" in _one_error_line(capsys)


def test_repeatable_options_stay_repeatable_and_set_twice_is_refused(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", str(RIGID), "--stop-time", "0.002", "--no-plots", "--output-dir",
                 str(out), "--set", "arm.m2=0.5", "--set", "arm.m1=1.5"]) == 0
    assert json.loads((out / "run.json").read_text())["start_values"]["arm.m2"] == 0.5
    capsys.readouterr()
    assert main(["run", str(RIGID), "--stop-time", "0.002", "--no-plots", "--output-dir",
                 str(tmp_path / "p"), "--set", "arm.m2=0.5", "--set", "arm.m2=0.75"]) == 2
    assert "--set arm.m2: given twice ('0.5' and '0.75')" in _one_error_line(capsys)


# -- 2. whose folder it is -------------------------------------------------------------------

def _run(out, *more):
    return main(["run", str(RIGID), "--stop-time", "0.002", "--no-plots", "--output-dir",
                 str(out), *more])


def _sweep_args(out):
    return ["sweep", str(SIM2), "--step-sizes", "2e-4", "--stop-time", "0.01", "--no-margin",
            "--no-bisect", "--workers", "1", "--output-dir", str(out)]


def test_a_finished_run_leaves_no_lock_file(fmus, tmp_path):
    out = tmp_path / "o"
    assert _run(out) == 0
    assert (out / "results.csv").exists() and not (out / LOCK_NAME).exists()


@pytest.mark.parametrize("table, kind", [(RunTable, "sweep"), (StudyTable, "robustness study")])
def test_a_run_into_a_study_folder_is_refused_naming_what_it_holds(fmus, tmp_path, capsys,
                                                                   table, kind):
    out = tmp_path / "study"
    out.mkdir()
    table(out / "runs.csv").close()  # what a sweep or study writes first
    before = sorted(p.name for p in out.iterdir())
    for more in ((), ("--overwrite",)):  # --overwrite replaces a run, never a study
        assert _run(out, *more) == 2
        line = _one_error_line(capsys)
        assert line == (f"robocosim: error: {out}: holds a {kind} (runs.csv), not a run; "
                        "choose another --output-dir"), line
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_sweep_into_a_run_folder_is_refused_before_anything_is_written(fmus, tmp_path,
                                                                         capsys):
    out = tmp_path / "o"
    assert _run(out) == 0
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    assert main(_sweep_args(out)) == 2
    assert _one_error_line(capsys) == (f"robocosim: error: {out}: holds a run (results.csv), "
                                       "not a sweep's results; choose another --output-dir")
    assert sorted(p.name for p in out.iterdir()) == before  # no runs.csv left in it


def test_a_robustness_study_into_a_sweep_folder_is_refused(fmus, tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    (out / "max_stable_step.json").write_text("{}")
    assert main(["robustness", str(SIM2), "--step-sizes", "2e-4", "--stop-time", "0.06",
                 "--vary", "arm.m2=0.5:1", "--criterion", "max_task_error_mm<=20",
                 "--output-dir", str(out)]) == 2
    assert (f"{out}: holds a sweep (max_stable_step.json), not a robustness study's results"
            in _one_error_line(capsys))
    assert not (out / "runs.csv").exists()


def test_a_sweep_into_a_folder_a_sweep_is_writing_is_refused_as_busy(fmus, tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    with FolderLock(out, "sweep"):
        assert main(_sweep_args(out)) == 2
        line = _one_error_line(capsys)
    assert line == (f"robocosim: error: {out}: busy: another robocosim sweep (pid "
                    f"{os.getpid()}) is writing into this folder; wait for it or choose "
                    "another --output-dir")
    assert not (out / "runs.csv").exists() and not (out / LOCK_NAME).exists()


def test_a_run_into_a_folder_a_sweep_is_writing_is_refused_as_busy(fmus, tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    with FolderLock(out, "robustness study"):
        assert _run(out) == 2
        assert "busy: another robocosim robustness study (pid" in _one_error_line(capsys)


def test_a_report_of_a_folder_still_being_written_is_refused_as_busy(fmus, tmp_path, capsys):
    out = tmp_path / "o"
    assert _run(out) == 0
    with FolderLock(out, "run"):  # a run writing into it, as far as flock can tell
        capsys.readouterr()
        assert main(["report", str(out)]) == 2
        line = _one_error_line(capsys)
        assert not (out / "report.html").exists()
    assert re.fullmatch(rf"robocosim: error: {re.escape(str(out))}: busy: another robocosim "
                        r"run \(pid \d+\) is writing into this folder; report it when that "
                        "has finished", line), line
    assert main(["report", str(out)]) == 0 and (out / "report.html").exists()


def test_only_the_holder_removes_the_lock_file(tmp_path):
    holder = FolderLock(tmp_path, "sweep").acquire()
    with pytest.raises(FolderBusy, match="another robocosim sweep"):
        FolderLock(tmp_path, "run").acquire()
    assert (tmp_path / LOCK_NAME).exists()  # the refused one left it alone
    holder.release()
    assert not (tmp_path / LOCK_NAME).exists()


def test_a_lock_taken_on_a_removed_lock_file_is_taken_again(tmp_path, monkeypatch):
    """The race of removing a lock file: B opens it, its holder A removes it and lets go,
    C makes a new one and locks it, then B's flock succeeds on the removed file. B must see
    that and find C's lock, not hold a lock of its own beside C's."""
    a = FolderLock(tmp_path, "run").acquire()
    real_open, others = os.open, []

    def open_then_race(path, flags, mode=0o777):
        fd = real_open(path, flags, mode)
        if not others:  # between B's open and B's flock: A lets go, C takes the folder
            others.append(FolderLock(tmp_path, "sweep"))
            a.release()
            others[0].acquire()
        return fd

    monkeypatch.setattr(run_folder.os, "open", open_then_race)
    with pytest.raises(FolderBusy, match="another robocosim sweep"):
        FolderLock(tmp_path, "run").acquire()
    monkeypatch.undo()
    others[0].release()
    assert not (tmp_path / LOCK_NAME).exists()
