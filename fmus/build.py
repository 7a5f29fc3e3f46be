"""Build the robocosim FMUs from the sources in this folder.

Each FMU is self-contained: the build bundles the slave script, the shared
slave support and a copy of ``models/`` (as the private package
``_robocosim_fmu``) into the FMU's resources, so it runs in any FMI host
that provides libpython, without robocosim installed.

pythonfmu writes neither units nor ``ModelStructure/InitialUnknowns``; this
step adds both (``<UnitDefinitions>`` from :mod:`units`), marks state
get/set as supported, and checks the result with ``fmpy validate``.
A build is skipped when the FMU already holds the digest of its sources.
"""

from __future__ import annotations

import hashlib
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

HERE = Path(__file__).resolve().parent
MODELS_DIR = HERE.parent / "models"
BUNDLE = "_robocosim_fmu"
DIGEST_ENTRY = "resources/robocosim_source_digest.txt"

#: FMU name -> slave script in this folder
SOURCES = {"Motor": "motor_fmu.py", "TwoLinkArm": "arm_fmu.py"}
#: FMI 3.0 FMUs built with pythonfmu3 (when it is installed)
SOURCES3 = {"Motor3": "motor_fmu3.py"}
#: C FMUs: name -> (model header, model description), compiled by fmus/cfmu.py
C_SOURCES = {"VendorMotor": ("vendor_motor/vendor_motor.h", "vendor_motor/modelDescription.xml")}


class BuildError(RuntimeError):
    """An FMU could not be built or did not validate."""


def default_build_dir() -> Path:
    return HERE / "build"


def _models_dir() -> Path:
    # in the source tree models/ sits beside fmus/; installed, robocosim.models does
    if MODELS_DIR.is_dir():
        return MODELS_DIR
    from robocosim import models

    return Path(models.__file__).resolve().parent


def _bundle_files(script: str) -> list[tuple[str, Path]]:
    """(path inside the bundle, source file) of everything an FMU carries."""
    files = [(script, HERE / script), (f"{BUNDLE}/slave_support.py", HERE / "slave_support.py")]
    for f in sorted(_models_dir().glob("*.py")):
        files.append((f"{BUNDLE}/models/{f.name}", f))
    return files


def _script(name: str) -> str:
    return SOURCES.get(name) or SOURCES3[name]


def source_digest(name: str) -> str:
    import pythonfmu

    if name in C_SOURCES:
        h = hashlib.sha256(b"c")
        for path in (*(HERE / f for f in C_SOURCES[name]), HERE / "c" / "fmi2_cs_skeleton.c",
                     HERE / "cfmu.py"):
            h.update(path.read_bytes())
        return h.hexdigest()
    h = hashlib.sha256(pythonfmu.__version__.encode())
    for arcname, path in _bundle_files(_script(name)) + [("build", HERE / "build.py"),
                                                          ("units", HERE / "units.py")]:
        h.update(arcname.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def built_digest(fmu: Path) -> str | None:
    try:
        with zipfile.ZipFile(fmu) as z:
            return z.read(DIGEST_ENTRY).decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def build_all(out_dir: Path | None = None, force: bool = False, log=print) -> dict[str, Path]:
    """Build (or keep, when up to date) every FMU; returns name -> path."""
    out_dir = Path(out_dir) if out_dir else default_build_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [*SOURCES, *C_SOURCES]
    try:
        import pythonfmu3  # noqa: F401

        names += list(SOURCES3)
    except ImportError:
        log("pythonfmu3 not installed: the FMI 3.0 motor is not built")
    return {name: build_fmu(name, out_dir, force=force, log=log) for name in names}


def build_fmu(name: str, out_dir: Path, force: bool = False, log=print) -> Path:
    target = Path(out_dir) / f"{name}.fmu"
    digest = source_digest(name)
    if not force and target.is_file() and built_digest(target) == digest:
        log(f"{target}: up to date")
        return target
    if name in C_SOURCES:
        _build_c(name, target, digest)
    else:
        _build_python(name, target, digest, fmi3=name in SOURCES3)
    problems = validate(target)
    if problems:
        raise BuildError(f"{target}: fmpy validate found {len(problems)} problem(s): "
                         + "; ".join(problems))
    log(f"{target}: built and validated")
    return target


def _build_c(name: str, target: Path, digest: str) -> None:
    from .cfmu import CompileError, build_c_fmu

    header, description = (HERE / f for f in C_SOURCES[name])
    try:
        build_c_fmu(header, description.read_text(), name, target)
    except CompileError as err:
        raise BuildError(f"{target}: {err}") from None
    with zipfile.ZipFile(target, "a") as z:
        z.writestr(DIGEST_ENTRY, digest + "\n")


def _build_python(name: str, target: Path, digest: str, fmi3: bool = False) -> None:
    with tempfile.TemporaryDirectory(prefix="robocosim_build_") as tmp:
        stage, raw = Path(tmp) / "stage", Path(tmp) / "raw"
        for arcname, src in _bundle_files(_script(name)):
            dst = stage / arcname
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
        (stage / BUNDLE / "__init__.py").write_text('"""Bundled by robocosim\'s FMU build."""\n')
        (stage / BUNDLE / "models" / "__init__.py").write_text(
            (_models_dir() / "__init__.py").read_text())
        if fmi3:  # pythonfmu3 writes units and structure itself
            raw_fmu = _run_pythonfmu(stage / _script(name), stage / BUNDLE, raw, fmi3=True)
            _finish(raw_fmu, target, digest, complete=False)
        else:
            raw_fmu = _run_pythonfmu(stage / _script(name), stage / BUNDLE, raw)
            _finish(raw_fmu, target, digest)


def _run_pythonfmu(script: Path, bundle: Path, dest: Path, fmi3: bool = False) -> Path:
    if fmi3:
        from pythonfmu3.builder import FmuBuilder
    else:
        from pythonfmu.builder import FmuBuilder

    saved_path = list(sys.path)
    try:
        options = ({} if fmi3 else {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True})
        return Path(FmuBuilder.build_FMU(script, dest=dest, project_files=[bundle], **options))
    finally:
        # the builder imports the slave from the stage; forget it, it is deleted next
        sys.path[:] = saved_path
        for mod in [m for m in sys.modules if m == script.stem or m.startswith(BUNDLE)]:
            del sys.modules[mod]


def _finish(raw_fmu: Path, target: Path, digest: str, complete: bool = True) -> None:
    """Copy the FMU with a completed model description and the source digest."""
    tmp_target = target.with_suffix(".fmu.part")
    with zipfile.ZipFile(raw_fmu) as src, zipfile.ZipFile(tmp_target, "w",
                                                          zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml" and complete:
                data = complete_model_description(data)
            dst.writestr(item, data)
        dst.writestr(DIGEST_ENTRY, digest + "\n")
    tmp_target.replace(target)


def complete_model_description(xml: bytes) -> bytes:
    """Add unit definitions and initial unknowns to a pythonfmu model description."""
    from .units import UNITS

    root = ET.fromstring(xml)
    used = sorted({r.get("unit") for r in root.iter("Real") if r.get("unit")})
    unknown = [u for u in used if u not in UNITS]
    if unknown:
        raise BuildError(f"unit(s) {unknown} have no entry in fmus/units.py")
    unit_defs = ET.Element("UnitDefinitions")
    for unit in used:
        u = ET.SubElement(unit_defs, "Unit", name=unit)
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
    cs_index = list(root).index(root.find("CoSimulation"))
    root.insert(cs_index + 1, unit_defs)

    # every output is initial="calculated", so every output is an initial unknown
    variables = list(root.find("ModelVariables"))
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = [str(k + 1) for k, v in enumerate(variables) if v.get("causality") == "output"]
    if outputs:
        out_node = ET.SubElement(structure, "Outputs")
        init_node = ET.SubElement(structure, "InitialUnknowns")
        for index in outputs:
            ET.SubElement(out_node, "Unknown", index=index)
            ET.SubElement(init_node, "Unknown", index=index)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def validate(fmu: Path) -> list[str]:
    """Problems `fmpy validate` finds in `fmu` (empty when it passes)."""
    from fmpy.validation import validate_fmu

    return [str(p) for p in validate_fmu(str(fmu))]
