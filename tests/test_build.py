"""`robocosim build` as a user meets it: no C compiler, broken sources, a bad --out."""

import shutil
import zipfile

import pytest
from conftest import ROOT, SCENARIOS, requires_c_compiler
from robocosim.fmus.build import NOT_BUILT_SUFFIX
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.core import native

FMUS = ROOT / "fmus"


def _build(capsys, *args):
    code = main(["build", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines()


def _one_error_line(err):
    assert len(err) == 1, err
    assert err[0].startswith("robocosim: error: ")
    return err[0]


@pytest.fixture
def no_compiler(request, monkeypatch, tmp_path):
    """The C compiler hidden, by $CC pointing nowhere or by a PATH without gcc/cc; the
    native stepper looked for in an empty folder, so it has to be compiled."""
    if request.param == "CC":
        monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    else:
        monkeypatch.delenv("CC", raising=False)
        (tmp_path / "empty-bin").mkdir()
        monkeypatch.setenv("PATH", str(tmp_path / "empty-bin"))
    monkeypatch.setattr(native, "library_path", lambda: tmp_path / "native" / "stepper.so")
    return request.param


@pytest.mark.parametrize("no_compiler", ["CC", "PATH"], indirect=True)
def test_without_a_c_compiler_build_succeeds_and_says_what_it_skipped(no_compiler, tmp_path,
                                                                      capsys):
    out = tmp_path / "fmus"
    code, text, err = _build(capsys, "--out", out)
    assert code == 0, err
    for name in ("Motor", "TwoLinkArm"):  # pythonfmu FMUs need no compiler
        assert f"{out / name}.fmu: built and validated" in text
    assert f"{out}/VendorMotor.fmu: not built: no C compiler" in text
    assert "native stepper: not built: no C compiler" in text
    assert "the Python stepper will be used" in text
    assert not (out / "VendorMotor.fmu").exists()
    assert "no C compiler" in (out / f"VendorMotor.fmu{NOT_BUILT_SUFFIX}").read_text()
    assert not (tmp_path / "native" / "stepper.so").exists()


@pytest.mark.parametrize("no_compiler", ["CC"], indirect=True)
@pytest.mark.parametrize("command", ["run", "check"])
def test_a_scenario_needing_the_unbuilt_c_fmu_fails_naming_it_and_why(no_compiler, tmp_path,
                                                                      capsys, command):
    out = tmp_path / "fmus"
    assert _build(capsys, "--out", out)[0] == 0
    scenario = tmp_path / "vendor.toml"
    scenario.write_text((SCENARIOS / "sim2_vendor_motor.toml").read_text()
                        .replace('"../fmus/build/VendorMotor.fmu"',
                                 f'"{out / "VendorMotor.fmu"}"')
                        .replace('"systems/motor_arm"',
                                 f'"{SCENARIOS / "systems" / "motor_arm"}"'))
    args = [command, str(scenario)] + (["--no-plots", "--output-dir", str(tmp_path / "r")]
                                       if command == "run" else [])
    code = main(args)
    out_text, err = capsys.readouterr()
    why = (f"{out / 'VendorMotor.fmu'}: FMU file not found; robocosim build skipped it: "
           "no C compiler: CC=")
    if command == "run":  # one line, no traceback
        assert code == 2 and why in _one_error_line(err.strip().splitlines())
    else:  # check lists it among its problems (exit code = their number) or stops on it
        assert code > 0 and why in out_text + err and "Traceback" not in out_text + err


@requires_c_compiler
def test_a_later_build_with_a_compiler_builds_the_c_fmu_and_drops_the_note(tmp_path, capsys,
                                                                          monkeypatch):
    out = tmp_path / "fmus"
    monkeypatch.setenv("CC", str(tmp_path / "nowhere"))
    assert _build(capsys, "--out", out)[0] == 0
    monkeypatch.delenv("CC")
    code, text, _ = _build(capsys, "--out", out)
    assert code == 0 and f"{out}/VendorMotor.fmu: built and validated" in text
    assert not (out / f"VendorMotor.fmu{NOT_BUILT_SUFFIX}").exists()


def _sources(tmp_path):
    """A copy of the FMU sources (as --sources takes them), without built FMUs."""
    src = tmp_path / "src"
    shutil.copytree(FMUS, src, ignore=shutil.ignore_patterns("build", "__pycache__"))
    return src


def _break_line(path, number, text):
    lines = path.read_text().splitlines()
    lines[number - 1] = text
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("file, line, text, error", [
    ("motor_fmu.py", 12, "def broken(:", "SyntaxError: invalid syntax"),
    ("slave_support.py", 9, "  import math", "IndentationError: unexpected indent"),
    ("arm_fmu.py", 11, 'x = "unterminated', "SyntaxError: unterminated string literal"),
])
def test_a_syntax_error_in_an_fmu_source_is_one_line_naming_file_and_line(tmp_path, capsys,
                                                                          file, line, text,
                                                                          error):
    src, out = _sources(tmp_path), tmp_path / "out"
    _break_line(src / file, line, text)
    code, _, err = _build(capsys, "--sources", src, "--out", out)
    assert code == 2
    assert _one_error_line(err).startswith(f"robocosim: error: {src / file}:{line}: {error}")
    assert not list(out.glob("*.fmu"))  # every source is checked before anything is built


def test_an_error_raised_while_pythonfmu_imports_a_source_names_its_line(tmp_path, capsys):
    src = _sources(tmp_path)
    n = len((src / "arm_fmu.py").read_text().splitlines())
    with open(src / "arm_fmu.py", "a") as f:
        f.write("value = undefined_name\n")
    code, _, err = _build(capsys, "--sources", src, "--out", tmp_path / "out")
    assert code == 2
    assert _one_error_line(err) == (f"robocosim: error: {src / 'arm_fmu.py'}:{n + 1}: "
                                    "NameError: name 'undefined_name' is not defined")


def test_sources_given_with_sources_are_the_ones_built(tmp_path, capsys):
    src = _sources(tmp_path)
    motor = src / "motor_fmu.py"
    motor.write_text(motor.read_text().replace(
        'description = "Two PM DC motors', 'description = "From --sources: Two PM DC motors'))
    out = tmp_path / "out"
    assert _build(capsys, "--sources", src, "--out", out)[0] == 0
    with zipfile.ZipFile(out / "Motor.fmu") as z:
        assert 'description="From --sources: Two PM DC motors' in \
            z.read("modelDescription.xml").decode()


@pytest.mark.parametrize("case, message", [
    ("missing folder", "{tmp}/nowhere: source folder not found"),
    ("a file", "{tmp}/file.txt: is a file, expected a folder of FMU sources"),
    ("missing source", "{tmp}/src/arm_fmu.py: FMU source not found (needed for "
                       "TwoLinkArm.fmu)"),
    ("missing C source", "{tmp}/src/vendor_motor/vendor_motor.h: FMU source not found "
                         "(needed for VendorMotor.fmu)"),
])
def test_a_bad_source_folder_is_one_line(tmp_path, capsys, case, message):
    (tmp_path / "file.txt").write_text("x")
    if case == "missing folder":
        sources = tmp_path / "nowhere"
    elif case == "a file":
        sources = tmp_path / "file.txt"
    else:
        sources = _sources(tmp_path)
        (sources / ("arm_fmu.py" if case == "missing source"
                    else "vendor_motor/vendor_motor.h")).unlink()
    code, _, err = _build(capsys, "--sources", sources, "--out", tmp_path / "out")
    assert code == 2
    assert _one_error_line(err) == "robocosim: error: " + message.format(tmp=tmp_path)


@pytest.mark.parametrize("out, message", [
    ("file.txt", "{tmp}/file.txt: is a file, expected an output folder"),
    ("file.txt/sub", "{tmp}/file.txt/sub: cannot write the FMUs here: Not a directory"),
])
def test_an_output_folder_that_cannot_be_used_is_one_line(tmp_path, capsys, out, message):
    (tmp_path / "file.txt").write_text("x")
    code, _, err = _build(capsys, "--out", tmp_path / out)
    assert code == 2
    assert _one_error_line(err) == "robocosim: error: " + message.format(tmp=tmp_path)


@requires_c_compiler
def test_a_compile_error_in_the_c_fmu_is_one_line_naming_file_and_line(tmp_path, capsys):
    src = _sources(tmp_path)
    header = src / "vendor_motor" / "vendor_motor.h"
    lines = header.read_text().splitlines()
    lines.append("this is not C;")
    header.write_text("\n".join(lines) + "\n")
    code, _, err = _build(capsys, "--sources", src, "--out", tmp_path / "out")
    assert code == 2
    line = _one_error_line(err)
    assert "VendorMotor.fmu: compiling vendor_motor.h failed: " in line
    assert f"vendor_motor.h:{len(lines)}:" in line and "error" in line


def test_a_source_without_a_slave_class_is_named_not_the_staging_copy(tmp_path, capsys):
    src = _sources(tmp_path)
    (src / "motor_fmu.py").write_text("x = 1\n")
    code, _, err = _build(capsys, "--sources", src, "--out", tmp_path / "out")
    assert code == 2
    assert _one_error_line(err) == (
        f"robocosim: error: {src / 'motor_fmu.py'}: pythonfmu cannot build it: ValueError: "
        f"No child class of Fmi2Slave found in module {src / 'motor_fmu.py'}")


@requires_c_compiler
def test_an_fmu_that_fails_validation_is_not_left_to_pass_as_up_to_date(tmp_path, capsys):
    src, out = _sources(tmp_path), tmp_path / "out"
    description = src / "vendor_motor" / "modelDescription.xml"
    description.write_text(description.read_text().replace('causality="output"',
                                                           'causality="outptu"'))
    for _ in range(2):  # the second build must not find a broken FMU "up to date"
        code, _, err = _build(capsys, "--sources", src, "--out", out)
        assert code == 2
        assert "VendorMotor.fmu: fmpy validate found 4 problem(s): " in _one_error_line(err)
        assert not (out / "VendorMotor.fmu").exists()


@requires_c_compiler
def test_force_without_a_compiler_keeps_what_is_up_to_date(tmp_path, capsys, monkeypatch):
    out = tmp_path / "fmus"
    assert _build(capsys, "--out", out)[0] == 0
    monkeypatch.setenv("CC", str(tmp_path / "nowhere"))
    code, text, _ = _build(capsys, "--out", out, "--force")
    assert code == 0
    assert f"{out}/VendorMotor.fmu: up to date, not rebuilt: no C compiler" in text
    assert (out / "VendorMotor.fmu").is_file()
    assert f"{out}/Motor.fmu: built and validated" in text  # the others are rebuilt
    assert "native stepper: " in text and "not built" not in text.split("native stepper:")[1]


def test_an_fmu_built_after_a_run_in_the_same_process_has_its_binaries(fmus, tmp_path):
    """A pythonfmu FMU run in a process imports the pythonfmu copy it carries (without
    binaries); a build in that process afterwards (the Python API building on demand)
    must still use the installed pythonfmu, or the new FMU has no binary at all."""
    import subprocess
    import sys

    code = f"""
import sys, zipfile
from pathlib import Path
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario
sc = load_scenario({str(ROOT / "scenarios" / "sim2_task_space.toml")!r})
sc.stop_time = 0.001
assert run_scenario(sc, stepper="python").completed
print("loaded", sys.modules["pythonfmu"].__file__)
from robocosim.fmus.build import build_fmu
fmu = build_fmu("Motor", Path({str(tmp_path)!r}), log=lambda m: None)
print("binaries", *[n for n in zipfile.ZipFile(fmu).namelist() if n.startswith("binaries/")])
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = dict(line.split(" ", 1) for line in done.stdout.splitlines()
                 if line.startswith(("loaded", "binaries")))
    assert "/resources/pythonfmu/" in lines["loaded"]  # the FMU's copy was the one loaded
    import fmpy

    ours = f"binaries/{fmpy.platform}/Motor{fmpy.sharedLibraryExtension}"
    assert ours in lines["binaries"].split(), lines["binaries"]
