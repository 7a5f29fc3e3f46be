"""Inputs that are not what they claim: read boundedly, refused by name, never a hang.

A FIFO as scenario, FMU or `info` argument blocked for ever; /dev/zero as scenario grew
to GBs; a deeply nested TOML was a RecursionError; a model description with an
external entity, or a unit of factor 0, 1e-320, NaN or inf, passed (the last zeroing the
currents a controller sees); a negative factor went unnoted.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import ROOT
from test_supervisor import MD, SSD

needs_fifo = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")


def _robocosim(*argv, timeout=60):
    """The command in a process of its own: a hang fails the test (timeout) instead of
    stopping the suite."""
    return subprocess.run([sys.executable, "-m", "robocosim", *map(str, argv)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def _one_line(done, *words):
    assert done.returncode == 2, (done.returncode, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    for w in words:
        assert w in lines[0], lines[0]


@needs_fifo
@pytest.mark.parametrize("command, name", [("run", "fifo.toml"), ("info", "fifo.fmu"),
                                           ("info", "fifo.ssd"), ("check", "fifo.toml")])
def test_a_fifo_is_refused_by_name_not_read(tmp_path, command, name):
    fifo = tmp_path / name
    os.mkfifo(fifo)
    _one_line(_robocosim(command, fifo), str(fifo), "a FIFO (named pipe), not a regular file")


def test_a_device_as_scenario_is_refused_unread():
    _one_line(_robocosim("run", "/dev/zero"), "/dev/zero: a character device, not a regular "
                                              "file")


def test_a_scenario_beyond_the_size_limit_is_refused(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (5 << 20) + "\n")
    _one_line(_robocosim("run", big), "larger than 4 MiB, the limit of a scenario")


def test_a_deeply_nested_toml_is_refused_without_a_traceback(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    _one_line(_robocosim("run", deep), "nested more than 32 deep")


def _fmu_with(tmp_path, md_text, name="Misbehave.fmu"):
    from robocosim.fmus.cfmu import CompileError, build_c_fmu

    try:
        return build_c_fmu(ROOT / "tests" / "fmu_sources" / "misbehave.h", md_text,
                           "Misbehave", tmp_path / name)
    except CompileError as err:
        if err.missing_compiler:
            pytest.skip(f"the C FMU needs a C compiler: {err}")
        raise


def test_an_external_entity_in_a_model_description_is_refused(tmp_path):
    md = MD.replace('<?xml version="1.0" encoding="UTF-8"?>\n',
                    '<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE x [\n'
                    '<!ENTITY secret SYSTEM "file:///etc/hostname">]>\n')
    md = md.replace('generationTool="robocosim tests"', 'generationTool="&secret;"')
    fmu = _fmu_with(tmp_path, md)
    _one_line(_robocosim("info", fmu), "modelDescription.xml line 2",
              "external entities are not allowed")


def _with_unit(factor):
    return MD.replace("  <ModelVariables>", f"""  <UnitDefinitions>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="mA"><BaseUnit A="1" factor="{factor}"/></Unit>
  </UnitDefinitions>
  <ModelVariables>""").replace(
        '<ScalarVariable name="y" valueReference="1" causality="output" '
        'variability="continuous"\n      initial="exact"><Real start="0"/>',
        '<ScalarVariable name="y" valueReference="1" causality="output" '
        'variability="continuous"\n      initial="exact"><Real unit="mA" start="0"/>')


@pytest.mark.parametrize("factor", ["0", "1e-320", "NaN", "INF", "-inf"])
def test_a_unit_factor_that_is_zero_denormal_or_not_finite_is_refused_with_its_line(
        tmp_path, factor):
    fmu = _fmu_with(tmp_path, _with_unit(factor))
    _one_line(_robocosim("info", fmu), "modelDescription.xml line 7", "unit 'mA'",
              f'factor="{factor}" is not a valid unit definition')


def test_a_negative_unit_factor_is_noted_in_check_and_in_run_json(tmp_path):
    fmu = _fmu_with(tmp_path, _with_unit("-0.001"))
    (tmp_path / "SystemStructure.ssd").write_text(SSD)
    check = _robocosim("check", tmp_path)
    words = "bad: Misbehave defines 'mA' with a negative factor"
    assert words in check.stdout, check.stdout + check.stderr
    assert check.returncode == 0  # noted, not a problem (an SSD without times: no set-up)
    out = tmp_path / "out"
    done = _robocosim("run", tmp_path, "--stop-time", "0.01", "--step-size", "1e-3",
                      "--no-plots", "--output-dir", out)
    assert done.returncode == 0, done.stderr
    assert any(words in n for n in json.loads((out / "run.json").read_text())["fit_notes"])
    assert fmu.is_file()


@pytest.mark.parametrize("answer, words", [
    (None, "no Dask handshake within 1 s (--scheduler-timeout)"),
    (b"\xff" * 16, "the port answers, but not as a Dask scheduler")])
def test_a_scheduler_port_that_does_not_speak_dask_is_refused_within_the_timeout(
        tmp_path, answer, words):
    """A port that accepts and never answers (before: the sweep waited for ever), or one
    that answers garbage (before: Dask allocated the 3 EiB its length prefix announced)."""
    import socket
    import threading
    import time

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    kept = []

    def serve():
        conn, _ = server.accept()
        kept.append(conn)
        if answer:
            conn.sendall(answer)

    threading.Thread(target=serve, daemon=True).start()
    t0 = time.monotonic()
    done = _robocosim("sweep", ROOT / "scenarios" / "sim2_task_space.toml", "--step-sizes",
                      "1e-4", "--scheduler", f"tcp://127.0.0.1:{server.getsockname()[1]}",
                      "--scheduler-timeout", "1", "--output-dir", tmp_path / "sweep")
    server.close()
    _one_line(done, words)
    assert time.monotonic() - t0 < 30
