"""Check an FMU file before anything of it is loaded.

Refused, each with a one-line reason naming the file: a missing or corrupt
file, a zip entry that would escape the extraction folder, a model
description that does not parse, an FMI version other than 2.0 or 3.0, no
co-simulation interface, no binary for this platform, a modelDescription.xml
or an archive whose uncompressed size (as the zip declares it, so nothing is
read) is beyond :data:`MAX_MODEL_DESCRIPTION_BYTES` or :data:`MAX_ARCHIVE_BYTES`.
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path, PurePosixPath

from ..common.errors import FmuError

SUPPORTED_FMI_VERSIONS = ("2.0", "3.0")
MAX_MODEL_DESCRIPTION_BYTES = 64 << 20  # 64 MiB: parsed into memory, several times its size
MAX_ARCHIVE_BYTES = 2 << 30  # 2 GiB uncompressed: extracted to a temporary folder


def _platform_folder(fmi_version: str) -> str:
    from fmpy import platform, platform_tuple

    return platform_tuple if fmi_version.startswith("3") else platform


def _mib(n: int) -> str:
    return f"{n / (1 << 20):.4g} MiB"


def _check_sizes(path: Path, infos) -> None:
    """Refuse, from the sizes the zip declares, what would be too big to read or extract."""
    total = sum(i.file_size for i in infos)
    if total > MAX_ARCHIVE_BYTES:
        raise FmuError(f"{path}: the FMU unpacks to {_mib(total)}, beyond the limit of "
                       f"{_mib(MAX_ARCHIVE_BYTES)}; not extracted")
    for i in infos:
        if i.filename == "modelDescription.xml" and i.file_size > MAX_MODEL_DESCRIPTION_BYTES:
            raise FmuError(f"{path}: modelDescription.xml is {_mib(i.file_size)}, beyond the "
                           f"limit of {_mib(MAX_MODEL_DESCRIPTION_BYTES)}; not read")


def _check_zip(path: Path) -> list[str]:
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
            _check_sizes(path, infos)
            names = [i.filename for i in infos]
            bad = z.testzip()
    except (zipfile.BadZipFile, OSError) as err:
        raise FmuError(f"{path}: not a valid FMU (zip) file: {err}") from None
    if bad is not None:
        raise FmuError(f"{path}: corrupt zip entry '{bad}'")
    for name in names:
        p = PurePosixPath(name.replace("\\", "/"))
        if p.is_absolute() or ".." in p.parts or (p.parts and p.parts[0].endswith(":")):
            raise FmuError(f"{path}: zip entry '{name}' would escape the extraction folder")
    if "modelDescription.xml" not in names:
        raise FmuError(f"{path}: no modelDescription.xml in the FMU")
    return names


def _declared_version(path: Path) -> str:
    """fmiVersion of the model description, read before fmpy parses it."""
    from xml.etree import ElementTree as ET

    try:
        with zipfile.ZipFile(path) as z:
            _check_sizes(path, z.infolist())  # open_slave calls this before check_fmu
            raw = z.read("modelDescription.xml")
        _check_no_entities(path, raw)
        root = ET.fromstring(raw)
        _check_unit_factors(path, raw)
    except KeyError:
        raise FmuError(f"{path}: no modelDescription.xml in the FMU") from None
    except (zipfile.BadZipFile, OSError) as err:
        raise FmuError(f"{path}: not a valid FMU (zip) file: {err}") from None
    except ET.ParseError as err:
        raise FmuError(f"{path}: modelDescription.xml is not well-formed XML: {err}") from None
    version = root.get("fmiVersion", "?")
    _check_version_matches_elements(path, version, root)
    return version


#: the variable elements of each FMI major version (FMI 2.0: ScalarVariable; FMI 3.0: one
#: element a type)
_VARIABLE_ELEMENTS = {"2": {"ScalarVariable"},
                      "3": {"Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32",
                            "UInt32", "Int64", "UInt64", "Boolean", "String", "Binary",
                            "Enumeration", "Clock"}}


def _check_version_matches_elements(path: Path, version: str, root) -> None:
    """A model description whose fmiVersion says one version and whose variables are
    written in the other's elements is refused saying so (fmpy would fail on the first
    element with a bare KeyError)."""
    variables = root.find("ModelVariables")
    major = version.split(".")[0]
    if variables is None or major not in _VARIABLE_ELEMENTS:
        return
    for other, tags in _VARIABLE_ELEMENTS.items():
        found = next((v.tag for v in variables if v.tag in tags), None)
        if other != major and found is not None \
                and not any(v.tag in _VARIABLE_ELEMENTS[major] for v in variables):
            raise FmuError(
                f"{path}: modelDescription.xml declares fmiVersion=\"{version}\" but its "
                f"variables are FMI {other}.0 elements (<{found}>): the fmiVersion or the "
                "variables are wrong")


def _line(text: str, index: int) -> int:
    return text.count("\n", 0, index) + 1


def _check_no_entities(path: Path, raw: bytes) -> None:
    """A DOCTYPE with entity declarations is refused before any parser sees it: an
    external entity (<!ENTITY x SYSTEM "file:///etc/passwd">) would read a file, nested
    internal ones expand exponentially; no FMI model description needs either."""
    import re

    text = raw.decode("utf-8", "replace")
    found = re.search(r"<!(DOCTYPE|ENTITY)\b", text)
    if found:
        kind = "external entities are not allowed" if re.search(
            r"<!ENTITY[^>]*\b(SYSTEM|PUBLIC)\b", text) else "entity declarations are not allowed"
        raise FmuError(f"{path}: modelDescription.xml line {_line(text, found.start())}: "
                       f"<!{found.group(1)} ...>: {kind} in a model description")


def _check_unit_factors(path: Path, raw: bytes) -> None:
    """FMI 2.0 2.2.2: a value in the unit is factor * v + offset in SI. A factor of 0 (or
    denormal: below 2.2e-308, its inverse overflows) makes every value 0 in SI and cannot be
    inverted; NaN or inf makes every value so: each is an invalid unit definition, refused
    with the line it is on."""
    import math
    import re
    import sys

    text = raw.decode("utf-8", "replace")
    for unit in re.finditer(r"<Unit\b[^>]*?\bname\s*=\s*[\"']([^\"']*)[\"'][^>]*?(/?)>", text):
        if unit.group(2):
            continue  # <Unit name="..."/>: no BaseUnit
        end = text.find("</Unit>", unit.end())
        body = text[unit.end():end if end >= 0 else len(text)]
        base = re.search(r"<BaseUnit\b[^>]*>", body)
        if base is None:
            continue
        factor = re.search(r"\bfactor\s*=\s*[\"']([^\"']*)[\"']", base.group(0))
        if factor is None:
            continue
        try:
            value = float(factor.group(1))
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or abs(value) < sys.float_info.min:
            line = _line(text, unit.end() + base.start())
            raise FmuError(f"{path}: modelDescription.xml line {line}: unit "
                           f"'{unit.group(1)}': factor=\"{factor.group(1)}\" is not a valid "
                           "unit definition (FMI 2.0 2.2.2: SI value = factor * value + "
                           "offset; a factor must be finite and nonzero)")


#: sha256 of an FMU's bytes -> its checked model description: a run checks each FMU when
#: it fits the system and again when it loads it. Keyed by content, never by name or time,
#: so an FMU edited or rebuilt in between is checked afresh (the model descriptions are
#: read, never changed, by robocosim).
_CHECKED: dict[tuple, object] = {}


def check_fmu(path) -> object:
    """Return the fmpy ModelDescription of a usable co-simulation FMU, or raise FmuError."""
    from ..common.provenance import file_digest

    path = Path(path)
    # the answer depends on the bytes and on the limits they are checked against
    key = (file_digest(path), MAX_ARCHIVE_BYTES, MAX_MODEL_DESCRIPTION_BYTES) \
        if path.is_file() else None
    if key is not None and key in _CHECKED:
        return _CHECKED[key]
    md = _check_fmu(path)
    if key is not None:
        if len(_CHECKED) >= 64:
            _CHECKED.clear()
        _CHECKED[key] = md
    return md


def _check_fmu(path: Path) -> object:
    from fmpy import read_model_description

    if not path.exists():
        from robocosim.fmus.build import BuildError, build_hint, build_on_demand, why_not_built

        why = why_not_built(path)  # e.g. a C FMU skipped for want of a compiler
        try:  # robocosim's own FMU in its default build folder (installed: the cache)
            built = not why and build_on_demand(path, log=_say)
        except BuildError as err:
            raise FmuError(f"{path}: FMU file not found and cannot be built: {err}") from None
        if not built:
            hint = build_hint(path)
            raise FmuError(f"{path}: FMU file not found" + (f"; {why}" if why else "")
                           + (f"; {hint}" if hint and not why else ""))
    if path.is_dir():
        raise FmuError(f"{path}: is a folder, expected an .fmu file")
    from ..common.bounded_read import not_regular

    kind = not_regular(path)
    if kind is not None:  # a FIFO would block the zip reader for ever
        raise FmuError(f"{path}: {kind}, not a regular file; an FMU is a zip file")
    names = _check_zip(path)
    version = _declared_version(path)
    if version not in SUPPORTED_FMI_VERSIONS:
        raise FmuError(f"{path}: FMI {version} is not supported here "
                       f"(supported: {', '.join(SUPPORTED_FMI_VERSIONS)})")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as err:  # fmpy raises plain Exceptions for parse errors
        raise FmuError(f"{path}: model description cannot be read: {err}") from None
    if md.coSimulation is None:
        kinds = "Model Exchange" if md.modelExchange is not None else "no"
        raise FmuError(f"{path}: has {kinds} interface but no Co-Simulation interface")
    identifier = md.coSimulation.modelIdentifier
    folder = _platform_folder(version)
    if not any(n.startswith(f"binaries/{folder}/{identifier}.") for n in names):
        found = sorted({n.split("/")[1] for n in names
                        if n.startswith("binaries/") and n.count("/") >= 2})
        if folder in found:  # the platform is there, the modelIdentifier's library is not
            there = sorted(n.split("/", 2)[2] for n in names
                           if n.startswith(f"binaries/{folder}/") and not n.endswith("/"))
            raise FmuError(f"{path}: no binaries/{folder}/{identifier}.* for modelIdentifier "
                           f"'{identifier}'; binaries/{folder}/ holds: {', '.join(there)}")
        raise FmuError(f"{path}: no binary for this platform ({folder}); "
                       f"the FMU has: {', '.join(found) or 'none'}")
    return md


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)
