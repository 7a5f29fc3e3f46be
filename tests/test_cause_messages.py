"""Messages that name the cause: the FMU's own log line for a failed instantiation (a
GUID that does not match), the architecture of a binary that cannot load."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT, STEPPERS
from test_bounded_inputs import _fmu_with
from test_supervisor import MD, SSD


def _run(folder, timeout=60):
    return subprocess.run([sys.executable, "-m", "robocosim", "run", str(folder),
                           "--stop-time", "0.01", "--step-size", "1e-3", "--no-plots",
                           "--output-dir", str(folder / "out")],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_a_guid_mismatch_quotes_the_fmus_own_log_line(tmp_path):
    # the model description's GUID is not the one compiled into the binary
    _fmu_with(tmp_path, MD.replace('guid="{robocosim-test-misbehave}"', 'guid="{other}"'))
    (tmp_path / "SystemStructure.ssd").write_text(SSD)
    done = _run(tmp_path)
    assert done.returncode == 2, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert "cannot instantiate 'bad'" in line and "(the FMU said: wrong GUID {other})" in line, \
        line


def test_a_binary_for_another_architecture_says_so(tmp_path):
    import platform

    if platform.machine() not in ("x86_64", "aarch64"):
        pytest.skip(f"the test flips x86-64 and AArch64 binaries; this is {platform.machine()}")
    good = _fmu_with(tmp_path, MD, name="Good.fmu")
    bad = tmp_path / "Misbehave.fmu"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename.endswith(".so"):  # e_machine, at byte 18, of the other one
                other = 183 if platform.machine() == "x86_64" else 62
                data = data[:18] + other.to_bytes(2, "little") + data[20:]
            dst.writestr(info, data)
    good.unlink()
    (tmp_path / "SystemStructure.ssd").write_text(SSD)
    done = _run(tmp_path)
    assert done.returncode == 2, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    other = "AArch64" if platform.machine() == "x86_64" else "x86-64"
    assert f"Misbehave.so is built for {other} (64-bit), this machine is " \
        f"{platform.machine()}" in line, line
    shutil.rmtree(tmp_path / "out", ignore_errors=True)


def test_a_path_the_terminal_cannot_encode_is_printed_escaped_not_a_traceback(tmp_path):
    """PYTHONIOENCODING=ascii and an output folder whose name is neither ASCII nor UTF-8:
    the run's summary names it with backslash escapes, exit 0 (before: a
    UnicodeEncodeError traceback after the run had written its files)."""
    import os

    _fmu_with(tmp_path, MD)
    (tmp_path / "SystemStructure.ssd").write_text(SSD)
    out = Path(os.fsdecode(bytes(tmp_path) + b"/r\xe9sultat\xff"))
    done = subprocess.run([sys.executable, "-m", "robocosim", "run", str(tmp_path),
                           "--stop-time", "0.01", "--step-size", "1e-3", "--no-plots",
                           "--output-dir", str(out)],
                          capture_output=True, timeout=60, cwd=ROOT,
                          env={**os.environ, "PYTHONIOENCODING": "ascii",
                               "ROBOCOSIM_IN_PROCESS": "1"})  # main()'s own streams
    text = (done.stdout + done.stderr).decode("ascii")
    assert done.returncode == 0 and "Traceback" not in text, text
    assert "r\\udce9sultat\\udcff" in text or "r\\xe9sultat" in text, text
    assert (out / "metrics.json").is_file()


@pytest.mark.parametrize("stepper", STEPPERS)
def test_a_failing_get_real_names_the_variables(tmp_path, stepper):
    _fmu_with(tmp_path, MD)
    (tmp_path / "SystemStructure.ssd").write_text(SSD)
    done = subprocess.run([sys.executable, "-m", "robocosim", "run", str(tmp_path),
                           "--stop-time", "0.2", "--step-size", "1e-3", "--no-plots",
                           "--set", "bad.mode=8", "--set", "bad.at=0.1", "--stepper", stepper,
                           "--output-dir", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 1, done.stderr
    assert "bad: fmi2GetReal of y returned error (outputs refused on purpose) at t = 0.101 s" \
        in done.stderr, done.stderr


def test_an_instance_name_with_a_dot_is_refused_when_the_system_is_read(tmp_path):
    _fmu_with(tmp_path, MD)
    (tmp_path / "SystemStructure.ssd").write_text(SSD.replace('name="bad"', 'name="bad.one"')
                                                  .replace('startElement="bad"',
                                                           'startElement="bad.one"'))
    done = _run(tmp_path)
    assert done.returncode == 2, done.stderr
    assert "component name 'bad.one' has a dot" in done.stderr, done.stderr


def test_an_fmi_3_version_on_a_2_0_description_says_which_elements_it_found(fmus, tmp_path):
    """fmiVersion="3.0" over FMI 2.0 ScalarVariable elements: named, not a bare
    KeyError from the parser; the FMU as built (2.0 on 2.0) is read."""
    source, edited = fmus["Motor"], tmp_path / "Motor3.fmu"
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(edited, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                assert b'fmiVersion="2.0"' in data
                data = data.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"')
            zout.writestr(item, data)
    done = subprocess.run([sys.executable, "-m", "robocosim", "info", str(edited)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        f"robocosim: error: {edited}: modelDescription.xml declares fmiVersion=\"3.0\" but "
        "its variables are FMI 2.0 elements (<ScalarVariable>): the fmiVersion or the "
        "variables are wrong")
    ok = subprocess.run([sys.executable, "-m", "robocosim", "info", str(source)],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
