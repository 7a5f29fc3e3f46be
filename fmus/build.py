"""Build the robocosim FMUs from the sources in this folder.

Each FMU is self-contained: the build bundles the slave script, the shared
slave support and a copy of ``models/`` (as the private package
``_robocosim_fmu``) into the FMU's resources, so it runs in any FMI host
that provides libpython, without robocosim installed.

pythonfmu writes neither units nor ``ModelStructure/InitialUnknowns``; this
step adds both (``<UnitDefinitions>`` from :mod:`units`), marks state
get/set as supported, and checks the result with ``fmpy validate``.
A build is skipped when the FMU already holds the digest of its sources and is the
file the build wrote: its sha256 is recorded beside it (``NAME.fmu.sha256``, as
``sha256sum`` writes it), so a built FMU edited or replaced in the output folder is
rebuilt, and the build says so.

The sources are read from a folder laid out as this one (default: this
folder; ``robocosim build --sources DIR``); the bundled ``models/`` always come
from robocosim. A C FMU needs a C compiler: without one it is skipped with a
note (and a ``NAME.fmu.not-built`` file in the output folder saying why, which
the error of a run that needs it quotes). A source that does not compile is an
error naming its file and line.
"""

from __future__ import annotations

import hashlib
import re
import sys
import tempfile
import traceback
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

HERE = Path(__file__).resolve().parent
MODELS_DIR = HERE.parent / "models"
BUNDLE = "_robocosim_fmu"
DIGEST_ENTRY = "resources/robocosim_source_digest.txt"

#: FMU name -> slave script in this folder
SOURCES = {"Motor": "motor_fmu.py", "TwoLinkArm": "arm_fmu.py", "Controller": "controller_fmu.py"}
#: slave scripts that also carry robocosim's controllers/, in a bundle of their own:
#: pythonfmu FMUs in one Python host share sys.modules, so a bundle named like the
#: plant FMUs' (which have no controllers/) would be found first and lack them
CONTROLLER_BUNDLES = {"controller_fmu.py": "_robocosim_ctl"}
CONTROLLERS_DIR = HERE.parent / "controllers"
#: FMI 3.0 FMUs built with pythonfmu3 (when it is installed)
SOURCES3 = {"Motor3": "motor_fmu3.py"}
#: C FMUs: name -> (model header, model description), compiled by fmus/cfmu.py
C_SOURCES = {"VendorMotor": ("vendor_motor/vendor_motor.h", "vendor_motor/modelDescription.xml")}


NOT_BUILT_SUFFIX = ".not-built"
SHA256_SUFFIX = ".sha256"


class BuildError(RuntimeError):
    """An FMU could not be built or did not validate."""


class CompilerMissing(BuildError):
    """A C FMU cannot be built here: there is no C compiler."""


def all_names() -> list[str]:
    """Every FMU robocosim builds (the FMI 3.0 one only with pythonfmu3 installed)."""
    return [*SOURCES, *C_SOURCES, *SOURCES3]


def default_build_dir() -> Path:
    """Where `robocosim build` writes and the shipped systems read their FMUs: in a
    checkout ``fmus/build/``; installed, the per-user cache, in a folder keyed by the
    digest of every FMU's sources and by the Python and platform (locations.py), so an
    upgrade or another Python never reads FMUs built from other sources."""
    from robocosim.orchestrator.common.locations import cache_root, is_checkout, platform_tag

    if is_checkout():
        return HERE / "build"
    h = hashlib.sha256()
    for name in all_names():
        h.update(f"{name}={source_digest(name)};".encode())
    return cache_root() / "fmus" / f"{platform_tag()}-{h.hexdigest()[:16]}"


def shipped_fmu(path: Path) -> Path:
    """`path`, or, in an installed robocosim, its place in the FMU cache when it lies in
    the package's own ``fmus/build/``, where the shipped SSDs and scenarios name their
    FMUs and which robocosim never writes to (so no FMU of a user's can be there)."""
    from robocosim.orchestrator.common.locations import is_checkout, shipped_build_dir

    path = Path(path)
    build = shipped_build_dir()
    if is_checkout() or not path.is_relative_to(build):
        return path
    return default_build_dir() / path.relative_to(build)


def build_hint(fmu: Path) -> str:
    """How to build the missing `fmu`, when it is one of robocosim's ("" otherwise)."""
    fmu = Path(fmu)
    if fmu.suffix != ".fmu" or fmu.stem not in all_names():
        return ""
    folder, sources = fmu.parent, fmu.parent.parent
    if folder.resolve() == default_build_dir().resolve():
        return "build it with `robocosim build`"
    if (sources / "build.py").is_file() or (sources / SOURCES["Motor"]).is_file():
        return f"build it with `robocosim build --sources {shown(sources)} --out {shown(folder)}`"
    return f"build it with `robocosim build --out {shown(folder)}`"


def build_on_demand(fmu: Path, log=print) -> bool:
    """Build the missing `fmu` when it is one of robocosim's own FMUs in the default
    build folder (installed: the cache); False when it is not such an FMU."""
    fmu = Path(fmu)
    if fmu.suffix != ".fmu" or fmu.stem not in all_names() \
            or fmu.parent.resolve() != default_build_dir().resolve():
        return False
    import fcntl

    from robocosim.orchestrator.common.locations import CACHE_ENV, is_checkout

    try:
        out = _output_folder(fmu.parent)
    except BuildError as err:
        if is_checkout():
            raise
        raise BuildError(f"{err}; the cache is there: set {CACHE_ENV} to a folder you can "
                         "write") from None
    with open(out / ".build.lock", "w") as lock:  # one builder at a time (sweep workers)
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not fmu.is_file():
            log(f"robocosim: {fmu.name} is not built yet: building it into {out} (once)")
            build_fmu(fmu.stem, out, log=lambda m: None)
    return True


def shown(path: Path) -> str:
    """`path` relative to the working folder when it is below it (as a user typed it)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def source_folder(sources: Path | None) -> Path:
    """The folder the FMU sources are read from; refused when it is not one."""
    if sources is None:
        return HERE
    folder = Path(sources)
    if not folder.exists():
        raise BuildError(f"{folder}: source folder not found")
    if not folder.is_dir():
        raise BuildError(f"{folder}: is a file, expected a folder of FMU sources")
    for own in ("units.py", "build.py", "cfmu.py"):  # the build's own: never read from DIR
        theirs = folder / own
        if theirs.is_file() and theirs.resolve() != (HERE / own).resolve() \
                and theirs.read_bytes() != (HERE / own).read_bytes():
            raise BuildError(f"{theirs}: differs from robocosim's fmus/{own}, which the build "
                             "always uses (units are defined in robocosim's fmus/units.py)")
    return folder


def not_built_note(fmu: Path) -> Path:
    """The file beside `fmu` that says why `robocosim build` skipped it."""
    fmu = Path(fmu)
    return fmu.with_name(fmu.name + NOT_BUILT_SUFFIX)


def why_not_built(fmu: Path) -> str:
    """Why the build skipped `fmu` (e.g. no C compiler), or "" when it did not."""
    try:
        return not_built_note(fmu).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError):
        return ""


def sha256_record(fmu: Path) -> Path:
    """The file beside `fmu` holding the sha256 of the FMU the build wrote."""
    fmu = Path(fmu)
    return fmu.with_name(fmu.name + SHA256_SUFFIX)


def _file_sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _record_sha256(fmu: Path) -> None:
    sha256_record(fmu).write_text(f"{_file_sha256(fmu)}  {fmu.name}\n", encoding="utf-8")


def not_the_built_file(fmu: Path) -> str:
    """Why `fmu` is not confirmed as the file the build wrote, or "" when it is."""
    try:
        recorded = sha256_record(fmu).read_text(encoding="utf-8").split()[0]
    except (OSError, UnicodeDecodeError, IndexError):
        return f"not confirmed as the build's (no {sha256_record(fmu).name} beside it)"
    if recorded != _file_sha256(fmu):
        return "edited or replaced since the build wrote it (sha256 differs)"
    return ""


def _models_dir() -> Path:
    # in the source tree models/ sits beside fmus/; installed, robocosim.models does
    if MODELS_DIR.is_dir():
        return MODELS_DIR
    from robocosim import models

    return Path(models.__file__).resolve().parent


def _controllers_dir() -> Path:
    if CONTROLLERS_DIR.is_dir():
        return CONTROLLERS_DIR
    from robocosim import controllers

    return Path(controllers.__file__).resolve().parent


def bundle_name(script: str) -> str:
    """The private package an FMU's slave imports its support from."""
    return CONTROLLER_BUNDLES.get(script, BUNDLE)


def _bundle_files(script: str, sources: Path = HERE) -> list[tuple[str, Path]]:
    """(path inside the bundle, source file) of everything an FMU carries."""
    bundle = bundle_name(script)
    files = [(script, sources / script),
             (f"{bundle}/slave_support.py", sources / "slave_support.py")]
    for f in sorted(_models_dir().glob("*.py")):
        files.append((f"{bundle}/models/{f.name}", f))
    if script in CONTROLLER_BUNDLES:
        for f in sorted(_controllers_dir().glob("*.py")):
            files.append((f"{bundle}/controllers/{f.name}", f))
    return files


_ROBOCOSIM_IMPORT = re.compile(r"^\s*(from|import)\s+robocosim\b(?!\.models\b)", re.MULTILINE)


def bundled_source(arcname: str, src: Path) -> bytes:
    """A source as the bundle holds it: a bundled controller imports the bundle's own
    copy of models/ (``robocosim.models`` -> ``<bundle>.models``); any other import of
    robocosim is refused by file and line (an FMU runs without robocosim installed)."""
    data = src.read_bytes()
    bundle, _, rest = arcname.partition("/")
    if not rest.startswith("controllers/"):
        return data
    text = data.decode("utf-8")
    bad = _ROBOCOSIM_IMPORT.search(text)
    if bad:
        line = text.count("\n", 0, bad.start()) + 1
        raise BuildError(f"{shown(src)}:{line}: imports robocosim beyond robocosim.models; "
                         "a controller bundled into Controller.fmu may import only the "
                         "models and its own package")
    return re.sub(r"\brobocosim\.models\b", f"{bundle}.models", text).encode("utf-8")


def _script(name: str) -> str:
    return SOURCES.get(name) or SOURCES3[name]


def _c_files(name: str, sources: Path = HERE) -> list[Path]:
    """Model header, model description and the FMI skeleton of the C FMU `name`."""
    return [*(sources / f for f in C_SOURCES[name]), sources / "c" / "fmi2_cs_skeleton.c"]


def _source_files(name: str, sources: Path) -> list[Path]:
    if name in C_SOURCES:
        return _c_files(name, sources)
    return [path for _, path in _bundle_files(_script(name), sources)]


def check_sources(name: str, sources: Path = HERE) -> None:
    """Refuse a missing source file, or a Python source that does not compile, by name
    and line (as ``fmus/motor_fmu.py:12: SyntaxError: ...``)."""
    for path in _source_files(name, sources):
        if not path.is_file():
            raise BuildError(f"{shown(path)}: FMU source not found (needed for {name}.fmu)")
        if path.suffix == ".py":
            try:
                compile(path.read_bytes(), shown(path), "exec", dont_inherit=True)
            except SyntaxError as err:  # IndentationError, bad encoding, ... too
                raise BuildError(f"{shown(path)}:{err.lineno or '?'}: "
                                 f"{type(err).__name__}: {err.msg}") from None
            except ValueError as err:  # null bytes in the source
                raise BuildError(f"{shown(path)}: cannot be compiled: {err}") from None


def source_digest(name: str, sources: Path = HERE) -> str:
    import pythonfmu

    if name in C_SOURCES:
        h = hashlib.sha256(b"c")
        for path in (*_c_files(name, sources), HERE / "cfmu.py"):
            h.update(path.read_bytes())
        return h.hexdigest()
    h = hashlib.sha256(pythonfmu.__version__.encode())
    for arcname, path in _bundle_files(_script(name), sources) + [("build", HERE / "build.py"),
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


def _output_folder(out_dir: Path | None) -> Path:
    """The output folder, made if needed; a file or an uncreatable path is refused."""
    out = Path(out_dir) if out_dir else default_build_dir()
    if out.exists() and not out.is_dir():
        raise BuildError(f"{out}: is a file, expected an output folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out, prefix=".robocosim_write_test_")
        probe.close()
    except OSError as err:
        raise BuildError(f"{out}: cannot write the FMUs here: {err.strerror or err}") from None
    return out


def build_all(out_dir: Path | None = None, force: bool = False, log=print,
              sources: Path | None = None) -> dict[str, Path]:
    """Build (or keep, when up to date) every FMU; returns name -> path of those built.

    A C FMU is skipped, with a note, when there is no C compiler."""
    sources = source_folder(sources)
    out_dir = _output_folder(out_dir)
    names = [*SOURCES, *C_SOURCES]
    try:
        import pythonfmu3  # noqa: F401

        names += list(SOURCES3)
    except ImportError:
        log("pythonfmu3 not installed: the FMI 3.0 motor is not built")
    for name in names:  # every source is checked before any FMU is built
        check_sources(name, sources)
    built = {}
    for name in names:
        try:
            built[name] = build_fmu(name, out_dir, force=force, log=log, sources=sources)
        except CompilerMissing as err:
            log(f"{err}; scenarios that use it fail until it is built "
                "(the pythonfmu FMUs need no compiler)")
    return built


def build_fmu(name: str, out_dir: Path, force: bool = False, log=print,
              sources: Path | None = None) -> Path:
    sources = source_folder(sources)
    target = Path(out_dir) / f"{name}.fmu"
    check_sources(name, sources)
    digest = source_digest(name, sources)
    note = not_built_note(target)
    altered = ""  # why a file built from these sources is not the one the build wrote
    if target.is_file() and built_digest(target) == digest:
        altered = not_the_built_file(target)  # then it is rebuilt, and the build says why
    if target.is_file() and built_digest(target) == digest and not altered:
        if not force:
            note.unlink(missing_ok=True)
            log(f"{target}: up to date")
            return target
        if name in C_SOURCES:
            from .cfmu import c_compiler

            why = c_compiler()[1]
            if why:  # --force cannot rebuild it; the one there is built from these sources
                log(f"{target}: up to date, not rebuilt: {why}")
                return target
    if name in C_SOURCES:
        _build_c(name, target, digest, sources)
    else:
        _build_python(name, target, digest, sources, fmi3=name in SOURCES3)
    note.unlink(missing_ok=True)
    problems = validate(target)
    if problems:
        target.unlink()  # else the next build would find it "up to date"
        sha256_record(target).unlink(missing_ok=True)
        raise BuildError(f"{target}: fmpy validate found {len(problems)} problem(s): "
                         + "; ".join(problems))
    _record_sha256(target)
    log(f"{target}: {altered}: rebuilt and validated" if altered
        else f"{target}: built and validated")
    return target


def _build_c(name: str, target: Path, digest: str, sources: Path = HERE) -> None:
    from .cfmu import CompileError, build_c_fmu

    header, description, skeleton = _c_files(name, sources)
    try:
        build_c_fmu(header, description.read_text(encoding="utf-8"), name, target,
                    skeleton=skeleton)
    except CompileError as err:
        if err.missing_compiler:
            # an FMU from older sources must not pass for this one
            stale = target.is_file()
            target.unlink(missing_ok=True)
            sha256_record(target).unlink(missing_ok=True)
            not_built_note(target).write_text(f"robocosim build skipped it: {err}\n",
                                              encoding="utf-8")
            raise CompilerMissing(f"{target}: not built: {err}"
                                  + ("; the outdated one was removed" if stale else ""))\
                from None
        raise BuildError(f"{target}: {err}") from None
    with zipfile.ZipFile(target, "a") as z:
        z.writestr(DIGEST_ENTRY, digest + "\n")


def _build_python(name: str, target: Path, digest: str, sources: Path = HERE,
                  fmi3: bool = False) -> None:
    with tempfile.TemporaryDirectory(prefix="robocosim_build_") as tmp:
        stage, raw = Path(tmp) / "stage", Path(tmp) / "raw"
        staged = {}  # staged copy -> the source it came from, for error messages
        bundle = bundle_name(_script(name))
        for arcname, src in _bundle_files(_script(name), sources):
            dst = stage / arcname
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(bundled_source(arcname, src))
            staged[str(dst)] = src
        (stage / bundle / "__init__.py").write_text('"""Bundled by robocosim\'s FMU build."""\n')
        (stage / bundle / "models" / "__init__.py").write_text(
            (_models_dir() / "__init__.py").read_text())
        script = stage / _script(name)
        try:
            raw_fmu = _run_pythonfmu(script, stage / bundle, raw, fmi3=fmi3)
        except Exception as err:  # pythonfmu imports the slave: any error of the source
            # -v shows the source's own traceback (the chained cause)
            raise BuildError(_describe_source_error(err, staged, sources / _script(name))) \
                from err
        # pythonfmu3 writes units and structure itself
        _finish(raw_fmu, target, digest, complete=not fmi3)


def _describe_source_error(err: Exception, staged: dict, script: Path) -> str:
    """`file:line: Type: message` at the deepest line of an FMU source in the traceback."""
    where = None
    if isinstance(err, SyntaxError) and err.filename in staged:
        where = f"{shown(staged[err.filename])}:{err.lineno or '?'}"
    else:
        for frame in traceback.extract_tb(err.__traceback__):
            if frame.filename in staged:
                where = f"{shown(staged[frame.filename])}:{frame.lineno}"
    message = err.msg if isinstance(err, SyntaxError) else str(err)
    for copy, source in staged.items():  # the staging folder is gone: name the source
        message = message.replace(copy, shown(source))
    if where is None:
        return f"{shown(script)}: pythonfmu cannot build it: {type(err).__name__}: {message}"
    return f"{where}: {type(err).__name__}: {message}"


def _installed_builder(package: str):
    """The FmuBuilder of the installed `package` (pythonfmu or pythonfmu3). A pythonfmu FMU
    run in this process (a Python API session, a test) imports the copy of pythonfmu it
    carries in its resources, and that copy has no binaries to put into a new FMU: built
    with it, the FMU would have none. So a copy that is not the installed one is dropped
    from sys.modules (the FMUs that imported it keep their references) and the installed
    one is imported."""
    import importlib
    from importlib import metadata

    home = Path(metadata.distribution(package).locate_file(package)).resolve()
    loaded = sys.modules.get(package)
    if loaded is not None and Path(loaded.__file__).resolve().parent != home:
        for name in [m for m in sys.modules if m == package or m.startswith(package + ".")]:
            del sys.modules[name]
    saved_path = list(sys.path)
    sys.path.insert(0, str(home.parent))
    try:
        return importlib.import_module(f"{package}.builder").FmuBuilder
    finally:
        sys.path[:] = saved_path


def _run_pythonfmu(script: Path, bundle: Path, dest: Path, fmi3: bool = False) -> Path:
    FmuBuilder = _installed_builder("pythonfmu3" if fmi3 else "pythonfmu")  # noqa: N806

    def forget_slave():  # an FMU of the same source run here has its modules loaded
        for mod in [m for m in sys.modules if m == script.stem or m.startswith(bundle.name)]:
            del sys.modules[mod]

    forget_slave()  # so the builder imports the staged source, on the installed pythonfmu
    saved_path = list(sys.path)
    try:
        options = ({} if fmi3 else {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True})
        return Path(FmuBuilder.build_FMU(script, dest=dest, project_files=[bundle], **options))
    finally:
        # the builder imports the slave from the stage; forget it, it is deleted next
        sys.path[:] = saved_path
        forget_slave()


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
