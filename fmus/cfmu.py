"""Compile a C FMU: ``fmus/c/fmi2_cs_skeleton.c`` around one model header.

gcc and the FMI 2.0 headers that fmpy ships (``fmpy/c-code``) are all it
needs; the model description is given as text. Used for the vendor-style
motor FMU and for the benchmark FMUs.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

C_DIR = Path(__file__).resolve().parent / "c"


class CompileError(RuntimeError):
    pass


def fmi_headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def build_c_fmu(model_header: Path, model_description: str, identifier: str,
                out: Path) -> Path:
    """Compile `model_header` into ``out`` (an .fmu) with the given model description."""
    from fmpy import platform, sharedLibraryExtension

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise CompileError("no C compiler (gcc or cc) on PATH")
    model_header = Path(model_header).resolve()
    with tempfile.TemporaryDirectory(prefix="robocosim_cfmu_") as tmp:
        lib = Path(tmp) / f"{identifier}{sharedLibraryExtension}"
        cmd = [cc, "-O2", "-shared", "-fPIC", "-std=c99", "-Wall", f"-I{fmi_headers()}",
               f"-I{model_header.parent}", f'-DMODEL_FILE="{model_header.name}"',
               str(C_DIR / "fmi2_cs_skeleton.c"), "-o", str(lib), "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise CompileError(f"compiling {model_header.name} failed:\n{done.stderr}")
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", model_description)
            z.write(lib, f"binaries/{platform}/{lib.name}")
            z.write(model_header, f"sources/{model_header.name}")
            z.write(C_DIR / "fmi2_cs_skeleton.c", "sources/fmi2_cs_skeleton.c")
    return out
