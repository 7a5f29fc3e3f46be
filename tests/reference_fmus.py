"""The Reference FMUs (tests/fmu_sources/reference_fmus, the Modelica Association's),
compiled here as their CMake file compiles them, one FMI 2.0 FMU a model."""

from __future__ import annotations

import subprocess
import tempfile
import zipfile
from pathlib import Path

SOURCES = Path(__file__).resolve().parent / "fmu_sources" / "reference_fmus"
MODELS = ("BouncingBall", "VanDerPol", "Dahlquist", "Stair", "Resource", "Feedthrough")


def build(name: str, out: Path) -> Path:
    """`name`.fmu in `out`; raises robocosim.fmus.cfmu.CompileError (missing_compiler
    when there is no C compiler)."""
    from fmpy import platform, sharedLibraryExtension
    from robocosim.fmus.cfmu import CompileError, c_compiler, first_error

    cc, why = c_compiler()
    if cc is None:
        raise CompileError(why, missing_compiler=True)
    model = SOURCES / name
    fmu = Path(out) / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="robocosim_reffmu_") as tmp:
        lib = Path(tmp) / f"{name}{sharedLibraryExtension}"
        cmd = [*cc, "-O2", "-shared", "-fPIC", "-DFMI_VERSION=2", "-DDISABLE_PREFIX",
               f"-I{SOURCES / 'include'}", f"-I{model}", str(SOURCES / "src" / "fmi2Functions.c"),
               str(SOURCES / "src" / "cosimulation.c"), str(model / "model.c"), "-o", str(lib),
               "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise CompileError(f"compiling the Reference FMU {name} failed: "
                               f"{first_error(done.stderr)}")
        fmu.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(model / "FMI2.xml", "modelDescription.xml")
            z.write(lib, f"binaries/{platform}/{lib.name}")
            for extra in sorted(model.glob("*.txt")):  # Resource's y.txt
                z.write(extra, f"resources/{extra.name}")
    return fmu


def build_all(out: Path) -> dict[str, Path]:
    return {name: build(name, out) for name in MODELS}
