"""pythonfmu imports an FMU's slave module by name, once per process: a second build of the
same module in one process (a rebuilt FMU in a long-lived Dask worker) would silently run
the first build's code. robocosim refuses it by name instead."""

import shutil
import zipfile

from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main


def _rebuilt(fmu, tmp_path, extra: str):
    """A copy of `fmu` whose slave module's code differs (as after an edit and a rebuild)."""
    out = tmp_path / fmu.name
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "resources/motor_fmu.py":
                data += extra.encode()
            dst.writestr(item, data)
    return out


def test_a_rebuilt_pythonfmu_module_in_the_same_process_is_refused(fmus, tmp_path, capsys,
                                                                    monkeypatch):
    monkeypatch.setenv("ROBOCOSIM_IN_PROCESS", "1")  # one process (a run is a child of its own)
    args = ["--stop-time", "0.002", "--no-plots", "--overwrite"]
    same = tmp_path / "same.fmu"
    shutil.copy(fmus["Motor"], same)  # the same code in another file: fine
    assert main(["run", str(SCENARIOS / "sim2_task_space.toml"), *args,
                 "--output-dir", str(tmp_path / "a")]) == 0
    edited = _rebuilt(fmus["Motor"], tmp_path, "\n# an edit after the build\n")
    scenario = tmp_path / "edited.toml"
    text = (SCENARIOS / "sim2_task_space.toml").read_text().replace(
        'system = "systems/motor_arm"', f'system = "{SCENARIOS / "systems/motor_arm"}"')
    scenario.write_text(text + f'\n[replace]\nmotor = "{edited}"\n')
    capsys.readouterr()
    code = main(["run", str(scenario), *args, "--output-dir", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "Python module 'motor_fmu' differs from the one this process already imported" \
        in err and "new process" in err

