"""The plant's structure, read from SSP 1.0: which FMUs, how they connect.

The SSD is checked against the SSP 1.0 schema (the XSD files fmpy ships) and
then read here with lxml, element by element, so that everything the standard
writes is either honoured or refused naming the element and its line:

- connections with ``ssc:LinearTransformation`` (end = factor * start + offset;
  ``ssd:LinearTransformation``, a spelling found in the wild and written by
  fmpy, is read the same way, with a note); map transformations (boolean,
  integer, enumeration) are refused;
- connectors with their type and unit, units from the SSD's ``ssd:Units``;
  a connector declared twice is refused;
- parameter bindings on the system or on a component, inline
  (``ssd:ParameterValues``) or from ``.ssv`` files, with parameter mappings
  (inline or ``.ssm``): they set the start values they name;
- ``ssd:DefaultExperiment`` (start, stop, and the base step of OSP's
  ``osp:FixedStepAlgorithm`` annotation): the defaults a scenario may leave out;
- nested systems, signal dictionary references, non-FMU components: refused.

A system reads from an ``.ssp`` archive, a bare ``.ssd`` file, or a folder
holding ``SystemStructure.ssd``. Component sources are resolved relative to the
SSD. Connections to and from the system's own connectors may be standard SSP
connections, or sit in the annotation ``org.robocosim.system-connections``
(same attributes, namespace ``urn:robocosim:ssp``): libcosim and ecos reject
any connection without ``startElement``/``endElement`` and ignore annotations,
so an SSD written that way runs unchanged in them too.
"""

from __future__ import annotations

import math
import tempfile
import zipfile
from pathlib import Path

from ..common.bounded_read import not_regular, read_regular
from ..common.errors import SystemError_
from ..core.slave import close_matches
from ..core.structure import (  # noqa: F401  (the SSD layer's names, read by its users)
    Connection,
    ConnectorDecl,
    Endpoint,
    ParameterValue,
    SystemStructure,
)
from ..core.units import EXPONENTS, Unit

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
      "rc": "urn:robocosim:ssp"}
ANNOTATION = "org.robocosim.system-connections"
OSP_ANNOTATION = "com.opensimulationplatform"
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
MAP_TRANSFORMATIONS = ("BooleanMappingTransformation", "IntegerMappingTransformation",
                       "EnumerationMappingTransformation")
FMU_TYPE = "application/x-fmu-sharedlibrary"
SYSTEM_KINDS = ("input", "output", "parameter")
COMPONENT_KINDS = ("input", "output", "parameter", "calculatedParameter")
_CONNECTION_ATTRIBUTES = {"startElement", "startConnector", "endElement", "endConnector",
                          "suppressUnitConversion", "description", "id"}
#: the largest SSD, .ssv or .ssm read (a system description is kilobytes)
MAX_XML_BYTES = 64 * 1024 * 1024


# -- reading files ----------------------------------------------------------------
def _parse_xml(data: bytes, where: str):
    from lxml import etree

    if len(data) > MAX_XML_BYTES:
        raise SystemError_(f"{where}: {len(data)} bytes, more than the {MAX_XML_BYTES} bytes "
                           "a system file may have")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False)
    try:
        return etree.fromstring(data, parser)
    except etree.XMLSyntaxError as err:
        raise SystemError_(f"{where}: not well-formed XML: {err}") from None


def _validate(root, schema_file: str, where: str) -> None:
    from fmpy.ssp.ssd import validate_tree

    try:
        validate_tree(root, schema_file)
    except Exception as err:
        lines = str(err).strip().splitlines()
        detail = lines[1].strip() if len(lines) > 1 else (lines[0] if lines else "invalid")
        raise SystemError_(f"{where}: not a valid SSP system structure: {detail}") from None


class _Source:
    """Where the SSD and the files it names are: a folder, or an extracted .ssp."""

    def __init__(self, path: Path):
        self.path, self.tmp = path, None
        if path.is_dir():
            if not (path / "SystemStructure.ssd").exists():
                others = sorted(p.name for p in path.glob("*.ssd")) + sorted(
                    p.name for p in path.glob("*.toml"))
                raise SystemError_(f"{path}: a folder without SystemStructure.ssd (an SSP "
                                   "system folder holds one)" + (
                                       f"; it has {', '.join(others[:4])}: name the file"
                                       if others else ""))
            path = path / "SystemStructure.ssd"
        if not path.exists():
            raise SystemError_(f"{path}: system file not found")
        if path.suffix.lower() not in (".ssd", ".ssp", ".xml"):
            raise SystemError_(f"{path}: a system is an .ssd or .ssp file or a folder holding "
                               "SystemStructure.ssd" + (" (this is an FMU)"
                                                        if path.suffix.lower() == ".fmu"
                                                        else ""))
        kind = not_regular(path)
        if kind is not None:  # a FIFO would block the reader for ever
            raise SystemError_(f"{path}: {kind}, not a regular file; a system is read from "
                               "an .ssd or .ssp file or a folder")
        if path.suffix.lower() == ".ssp":
            self.tmp = tempfile.TemporaryDirectory(prefix="robocosim_ssp_")
            _extract_ssp(path, Path(self.tmp.name))
            self.ssd = Path(self.tmp.name) / "SystemStructure.ssd"
            if not self.ssd.exists():
                raise SystemError_(f"{path}: no SystemStructure.ssd in the archive")
        else:
            self.ssd = path
        self.base = self.ssd.parent
        first = path if path.suffix.lower() == ".ssp" else self.ssd
        self.files = {first.name: first}

    def label(self, p: Path) -> str:
        """A file of the system as a user can find it: inside an .ssp, `X.ssp!/name`."""
        if self.tmp is not None and p.is_relative_to(Path(self.tmp.name).resolve()):
            return f"{self.path}!/{p.relative_to(Path(self.tmp.name).resolve())}"
        return str(p)

    def read(self, relative: str, where: str) -> tuple[bytes, Path]:
        p = (self.base / relative).resolve()
        inside = p.is_relative_to(self.base.resolve())
        self.files[str(p.relative_to(self.base.resolve())) if inside else str(p)] = p
        try:
            size = p.stat().st_size
        except OSError:
            raise SystemError_(f"{where}: file '{relative}' not found (looked in {self.base})"
                               ) from None
        if size > MAX_XML_BYTES:
            raise SystemError_(f"{where}: '{relative}' has {size} bytes, more than the "
                               f"{MAX_XML_BYTES} a parameter file may have")
        return read_regular(p, "parameter file", MAX_XML_BYTES, SystemError_), p


def _extract_ssp(path: Path, dest: Path) -> None:
    try:
        with zipfile.ZipFile(path) as z:
            total = 0
            for info in z.infolist():
                name = info.filename
                if name.startswith("/") or ".." in Path(name).parts:
                    raise SystemError_(f"{path}: entry '{name}' escapes the archive")
                total += info.file_size
            if total > 8 * 1024 ** 3:
                raise SystemError_(f"{path}: the archive unpacks to {total} bytes, more than "
                                   "8 GiB")
            z.extractall(dest)
    except zipfile.BadZipFile as err:
        raise SystemError_(f"{path}: not a valid .ssp archive: {err}") from None


# -- small readers -----------------------------------------------------------------
def _local(el) -> str:
    return el.tag.split("}", 1)[-1] if isinstance(el.tag, str) else ""


def _at(where: str, el) -> str:
    return f"{where}, line {el.sourceline}" if el is not None and el.sourceline else where


def _float(el, attr: str, where: str, default=None):
    text = el.get(attr)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        raise SystemError_(f"{_at(where, el)}: {_local(el)} {attr}=\"{text}\" is not a number"
                           ) from None
    if not math.isfinite(value):
        raise SystemError_(f"{_at(where, el)}: {_local(el)} {attr}=\"{text}\" is not finite")
    return value


def _units(root, where: str) -> dict[str, Unit]:
    units = {}
    for u in root.findall("ssd:Units/ssc:Unit", NS) + root.findall("ssv:Units/ssc:Unit", NS):
        b = u.find("ssc:BaseUnit", NS)
        name = u.get("name")
        if name in units:
            raise SystemError_(f"{_at(where, u)}: unit '{name}' is defined twice")
        exps = tuple(int(b.get(e, 0)) for e in EXPONENTS) if b is not None else (0,) * 8
        units[name] = Unit(name, exps, _float(b, "factor", where, 1.0) if b is not None else 1.0,
                           _float(b, "offset", where, 0.0) if b is not None else 0.0)
    return units


def _connector(c, where: str) -> ConnectorDecl:
    typed = [t for t in c if _local(t) in TYPES and t.tag.startswith("{" + NS["ssc"])]
    kind_type = _local(typed[0]) if typed else None
    if kind_type == "Binary":
        raise SystemError_(f"{_at(where, c)}: connector '{c.get('name')}' is Binary, which "
                           "robocosim cannot exchange")
    unit = typed[0].get("unit") if typed and kind_type == "Real" else None
    return ConnectorDecl(c.get("name"), c.get("kind"), kind_type, unit, c.sourceline)


def _connectors(owner, element: str | None, where: str, into: dict) -> None:
    for c in owner.findall("ssd:Connectors/ssd:Connector", NS):
        decl = _connector(c, where)
        allowed = SYSTEM_KINDS if element is None else COMPONENT_KINDS
        if decl.kind not in allowed:
            raise SystemError_(f"{_at(where, c)}: connector '{decl.name}' of kind "
                               f"'{decl.kind}' is not supported here (kinds: "
                               f"{', '.join(allowed)})")
        key = (element, decl.name)
        if key in into:
            first = into[key]
            same = (first.kind, first.type, first.unit) == (decl.kind, decl.type, decl.unit)
            label = f"{element}.{decl.name}" if element else decl.name
            raise SystemError_(
                f"{_at(where, c)}: connector '{label}' is declared twice (first on line "
                f"{first.line}" + (")" if same else f", as {first.kind} {first.type or ''} "
                                   f"{first.unit or ''}; here as {decl.kind} {decl.type or ''} "
                                   f"{decl.unit or ''})".replace("  ", " ")))
        into[key] = decl


def _transformation(c, where: str, notes: list) -> tuple[float, float, bool]:
    """(factor, offset, transformed) of a connection, or SystemError_ for what cannot be
    honoured (a map transformation)."""
    found = None
    for t in c:
        name = _local(t)
        if name in MAP_TRANSFORMATIONS:
            raise SystemError_(f"{_at(where, t)}: ssc:{name} on connection "
                               f"{_endpoints_text(c)} is not supported (only "
                               "ssc:LinearTransformation, on Real connections, is honoured)")
        if name == "LinearTransformation":
            if found is not None:
                raise SystemError_(f"{_at(where, t)}: connection {_endpoints_text(c)} has two "
                                   "transformations")
            if t.tag.startswith("{" + NS["ssd"]):
                notes.append(f"{_at(where, t)}: ssd:LinearTransformation read as the "
                             "standard ssc:LinearTransformation")
            found = t
    if found is None:
        return 1.0, 0.0, False
    factor = _float(found, "factor", where, 1.0)
    offset = _float(found, "offset", where, 0.0)
    if factor == 0.0:
        raise SystemError_(f"{_at(where, found)}: LinearTransformation factor 0 on connection "
                           f"{_endpoints_text(c)} cuts the signal")
    return factor, offset, True


def _endpoints_text(c) -> str:
    def ep(which):
        el, conn = c.get(f"{which}Element"), c.get(f"{which}Connector")
        return f"{el}.{conn}" if el else str(conn)

    return f"{ep('start')} -> {ep('end')}"


def _connection(c, where: str, notes: list) -> Connection:
    factor, offset, transformed = _transformation(c, where, notes)
    suppress = (c.get("suppressUnitConversion") or "false").strip() in ("true", "1")
    return Connection(Endpoint(c.get("startElement"), c.get("startConnector")),
                      Endpoint(c.get("endElement"), c.get("endConnector")),
                      factor, offset, c.sourceline, transformed, suppress)


# -- parameter bindings ------------------------------------------------------------
def _parameter_set(pset, where: str) -> list[tuple[str, str, object, str | None, str]]:
    """(name, type, value, unit, where) of each ssv:Parameter of a ParameterSet."""
    out = []
    for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
        typed = [t for t in p if _local(t) in TYPES]
        name, here = p.get("name"), _at(where, p)
        if not typed:
            raise SystemError_(f"{here}: parameter '{name}' has no value")
        t = typed[0]
        kind, text = _local(t), t.get("value")
        if kind == "Binary":
            raise SystemError_(f"{here}: parameter '{name}' is Binary, which robocosim cannot "
                               "set")
        if kind == "Real":
            value = _float(t, "value", where)
        elif kind == "Integer":
            try:
                value = int(text)
            except (TypeError, ValueError):
                raise SystemError_(f"{here}: Integer parameter '{name}' = {text!r}") from None
        elif kind == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise SystemError_(f"{here}: Boolean parameter '{name}' = {text!r} is not "
                                   "true or false")
            value = text in ("true", "1")
        else:
            value = text
        if any(o[0] == name for o in out):  # which one would win is nowhere said
            raise SystemError_(f"{here}: parameter '{name}' is given twice in one set")
        out.append((name, kind, value, t.get("unit") if kind == "Real" else None, here))
    return out


def _mapping(root, where: str) -> dict[str, tuple[str, float, float]]:
    """source parameter -> (target, factor, offset) of an ssm:ParameterMapping."""
    out = {}
    for m in root.findall("ssm:MappingEntry", NS):
        here = _at(where, m)
        factor, offset = 1.0, 0.0
        for t in m:
            name = _local(t)
            if name in MAP_TRANSFORMATIONS:
                raise SystemError_(f"{here}: ssc:{name} in a parameter mapping is not "
                                   "supported")
            if name == "LinearTransformation":
                factor = _float(t, "factor", where, 1.0)
                offset = _float(t, "offset", where, 0.0)
        if m.get("source") in out:
            raise SystemError_(f"{here}: parameter '{m.get('source')}' is mapped twice")
        out[m.get("source")] = (m.get("target"), factor, offset)
    return out


def _bindings(owner, element: str | None, src: _Source, where: str) -> list[ParameterValue]:
    out = []
    for b in owner.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        here = _at(where, b)
        kind = b.get("type", "application/x-ssp-parameter-set")
        if kind != "application/x-ssp-parameter-set":
            raise SystemError_(f"{here}: parameter binding of type '{kind}' is not supported")
        if b.get("sourceBase", "SSD") != "SSD":
            raise SystemError_(f"{here}: sourceBase=\"{b.get('sourceBase')}\" (relative to the "
                               "component) is not supported")
        source, inline = b.get("source"), b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
        if source and inline is not None:
            raise SystemError_(f"{here}: a parameter binding with both a source and inline "
                               "values")
        if source:
            data, file = src.read(source, here)
            label = src.label(file)
            root = _parse_xml(data, label)
            _validate(root, "SystemStructureParameterValues.xsd", label)
            params, units = _parameter_set(root, label), _units(root, label)
        elif inline is not None:
            params, units = _parameter_set(inline, where), _units(inline, where)
        else:
            raise SystemError_(f"{here}: a parameter binding without values")
        mapping = {}
        m = b.find("ssd:ParameterMapping", NS)
        if m is not None:
            if m.get("source"):
                data, file = src.read(m.get("source"), _at(where, m))
                label = src.label(file)
                mroot = _parse_xml(data, label)
                _validate(mroot, "SystemStructureParameterMapping.xsd", label)
                mapping = _mapping(mroot, label)
            else:
                inner = m.find("ssm:ParameterMapping", NS)
                mapping = _mapping(inner, where) if inner is not None else {}
        # SSP 1.0: "the specified prefix is prepended to all names in the parameter source
        # prior to name resolution and mapping"
        prefix = b.get("prefix", "")
        for name, ptype, value, unit, pwhere in params:
            name = prefix + name
            if name in mapping:
                name, f, o = mapping[name]
                if (f, o) != (1.0, 0.0):
                    if ptype != "Real":
                        raise SystemError_(f"{pwhere}: a LinearTransformation maps the "
                                           f"{ptype} parameter '{name}'")
                    value = f * value + o
            target = f"{element}.{name}" if element else name
            out.append(ParameterValue(target, ptype, value, unit, pwhere, units))
    return out


# -- the default experiment ----------------------------------------------------------
def _default_experiment(root, where: str) -> dict:
    out = {"start": None, "stop": None, "step": None}
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        return out
    out["start"] = _float(de, "startTime", where)
    out["stop"] = _float(de, "stopTime", where)
    for a in de.findall("ssd:Annotations/ssc:Annotation", NS):
        if a.get("type") != OSP_ANNOTATION:
            continue
        for el in a.iter():
            if _local(el) == "FixedStepAlgorithm" and el.get("baseStepSize") is not None:
                out["step"] = _float(el, "baseStepSize", where)
    if out["step"] is not None and not out["step"] > 0:
        raise SystemError_(f"{_at(where, de)}: baseStepSize {out['step']} must be > 0")
    return out


# -- the system ---------------------------------------------------------------------
def read_system(path) -> SystemStructure:
    path = Path(path)
    src = _Source(path)
    where = str(path if path.suffix.lower() in (".ssd", ".ssp") else src.ssd)
    try:
        data = read_regular(src.ssd, "system description", MAX_XML_BYTES, SystemError_)
    except OSError as err:
        raise SystemError_(f"{src.ssd}: cannot read: {err.strerror}") from None
    root = _parse_xml(data, where)
    notes: list[str] = []
    # the non-standard ssd:LinearTransformation spelling: read as the standard one
    ssd_lt, ssc_lt = (f"{{{NS[p]}}}LinearTransformation" for p in ("ssd", "ssc"))
    wild = list(root.iter(ssd_lt))
    for t in wild:
        t.tag = ssc_lt
    _validate(root, "SystemStructureDescription.xsd", where)
    for t in wild:
        t.tag = ssd_lt
    system = root.find("ssd:System", NS)
    declarations: dict = {}
    _connectors(system, None, where, declarations)
    components, values = {}, _bindings(system, None, src, where)
    for el in system.findall("ssd:Elements/*", NS):
        name, kind = el.get("name"), _local(el)
        here = _at(where, el)
        if kind != "Component":
            raise SystemError_(f"{here}: {kind} '{name}' is not supported (robocosim runs "
                               "flat systems of FMU components)")
        if name in components:
            raise SystemError_(f"{here}: component name '{name}' is used twice")
        if name and "." in name:  # instance.variable would be ambiguous (--set, results)
            raise SystemError_(f"{here}: component name '{name}' has a dot: robocosim names "
                               "variables instance.variable (--set, [ports], results.csv), "
                               "so an instance name cannot hold one; rename it (e.g. "
                               f"'{name.replace('.', '_')}')")
        if el.get("type", FMU_TYPE) != FMU_TYPE:
            raise SystemError_(f"{here}: component '{name}' is of type '{el.get('type')}', "
                               f"not an FMU ({FMU_TYPE})")
        if el.get("implementation", "any") == "ModelExchange":
            raise SystemError_(f"{here}: component '{name}' asks for implementation="
                               "\"ModelExchange\"; robocosim runs co-simulation FMUs")
        if not el.get("source"):
            raise SystemError_(f"{here}: component '{name}' has no source")
        components[name] = _component_source(src, el.get("source"), here)
        _connectors(el, name, where, declarations)
        values += _bindings(el, name, src, where)
    connections = [_connection(c, where, notes)
                   for c in system.findall("ssd:Connections/ssd:Connection", NS)]
    for a in root.iter(f"{{{NS['ssc']}}}Annotation"):
        kind = a.get("type", "")
        ours = any(isinstance(e.tag, str) and e.tag.startswith(f"{{{NS['rc']}}}")
                   for e in a.iter())
        if kind != ANNOTATION and (kind.startswith("org.robocosim") or ours):
            raise SystemError_(f"{_at(where, a)}: annotation type '{kind}' is not one robocosim "
                               f"knows (its connections are in '{ANNOTATION}')"
                               + close_matches(kind, [ANNOTATION]))
    for a in system.findall(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']", NS):
        for c in a.iter(f"{{{NS['rc']}}}Connection"):
            # not covered by the schema: check what an ssd:Connection may have, no more
            extra = sorted(set(c.attrib) - _CONNECTION_ATTRIBUTES)
            if extra:
                raise SystemError_(f"{_at(where, c)}: rc:Connection attribute(s) "
                                   f"{', '.join(extra)} not understood (a transformation is "
                                   "an ssc:LinearTransformation child, as in ssd:Connection)")
            connections.append(_connection(c, where, notes))
    _check_endpoints(connections, components, declarations, where)
    return SystemStructure(
        path=path, name=system.get("name") or path.stem, components=components,
        connectors={n: d.kind for (e, n), d in declarations.items() if e is None},
        connections=connections,
        connector_units={k: d.unit for k, d in declarations.items()},
        declarations=declarations, units=_units(root, where), parameter_values=values,
        default_experiment=_default_experiment(root, where), notes=notes, where=where,
        files=src.files, _tmp=src.tmp)


def _component_source(src: _Source, source: str, where: str) -> Path:
    """A component's FMU: a relative URI (percent-encoded, or file:), resolved against the
    SSD's folder; inside an .ssp it must stay inside the archive."""
    from urllib.parse import unquote, urlparse

    uri = urlparse(source)
    if uri.scheme not in ("", "file"):
        raise SystemError_(f"{where}: source '{source}': only relative or file: URIs are "
                           "supported")
    relative = unquote(uri.path if uri.scheme else source)
    path = (src.base / relative).resolve()
    if src.tmp is not None and not path.is_relative_to(Path(src.tmp.name).resolve()):
        raise SystemError_(f"{where}: source '{source}' escapes the .ssp archive")
    from robocosim.fmus.build import shipped_fmu

    return shipped_fmu(path)  # installed: the shipped fmus/build/ is the FMU cache


def _check_endpoints(connections, components, declarations, where) -> None:
    """Every connection names a component that exists, and (where the SSD declares a
    component's connectors) a declared connector; no connection is given twice."""
    declared = {}
    for el, name in declarations:
        if el is not None:
            declared.setdefault(el, set()).add(name)
    seen = {}
    for c in connections:
        here = f"{where}, line {c.line}" if c.line else where
        for ep in (c.start, c.end):
            if ep.element is None:
                if (None, ep.connector) not in declarations:
                    raise SystemError_(f"{here}: unknown system connector '{ep.connector}'"
                                       + close_matches(ep.connector,
                                                       [n for e, n in declarations if e is None]))
                continue
            if ep.element not in components:
                raise SystemError_(f"{here}: connection names unknown component "
                                   f"'{ep.element}'" + close_matches(ep.element, components))
            if ep.element in declared and ep.connector not in declared[ep.element]:
                raise SystemError_(f"{here}: component '{ep.element}' declares no connector "
                                   f"'{ep.connector}'"
                                   + close_matches(ep.connector, declared[ep.element]))
        key = (c.start, c.end)
        if key in seen:
            raise SystemError_(f"{here}: connection {c.start} -> {c.end} is given twice "
                               f"(also line {seen[key]})")
        seen[key] = c.line


def check_connections(system: SystemStructure, variables: dict[str, dict]) -> None:
    """Check every connection against the FMUs' variables (instance -> name -> variable);
    raises the first problem :func:`connection_problems` finds."""
    problems = connection_problems(system, variables)
    if problems:
        raise SystemError_(problems[0])


#: FMI 3.0 names of FMI 2.0's Real and Integer (the bus carries Int32 and Int64)
_REAL = {"Float64": "Real", "Float32": "Real", "Int32": "Integer", "Int64": "Integer"}
#: the signal types the bus carries (bus.discrete_port): Integer and Boolean as whole numbers
CARRIED = ("Real", "Integer", "Boolean", "Enumeration")


def connection_problems(system: SystemStructure, variables: dict[str, dict]) -> list[str]:
    """Every problem of the connections against the FMUs' variables: an unknown instance
    or variable, an input connected twice, a connection that ends on an output or starts
    on an input, a type mismatch."""
    where = system.where or system.path
    problems = []

    def at(c):
        return f"{where}, line {c.line}" if c.line else f"{where}"

    def resolve(ep: Endpoint, c):
        if ep.element is None:
            kind = system.connectors.get(ep.connector)
            if kind is None:
                problems.append(f"{at(c)}: unknown system connector '{ep.connector}'"
                                + close_matches(ep.connector, system.connectors))
                return None
            decl = system.declarations.get((None, ep.connector))
            return kind, (decl.type if decl and decl.type else "Real")
        if ep.element not in variables:
            problems.append(f"{at(c)}: connection names unknown instance '{ep.element}'"
                            + close_matches(ep.element, variables))
            return None
        v = variables[ep.element].get(ep.connector)
        if v is None:
            problems.append(f"{at(c)}: instance '{ep.element}' has no variable "
                            f"'{ep.connector}'" + close_matches(ep.connector,
                                                               variables[ep.element]))
            return None
        return v.causality, v.type

    ends = {}
    for c in system.connections:
        s, e = resolve(c.start, c), resolve(c.end, c)
        key = str(c.end)
        if key in ends:
            problems.append(f"{at(c)}: input {key} is connected twice "
                            f"(from {ends[key]} and from {c.start})")
        ends.setdefault(key, str(c.start))
        if s is None or e is None:
            continue
        (start_kind, start_type), (end_kind, end_type) = s, e
        # a system input or parameter feeds components; a system output is fed
        start_ok = (start_kind in ("output", "calculatedParameter") if c.start.element
                    else start_kind in ("input", "parameter"))
        end_ok = (end_kind in ("input", "parameter") if c.end.element else end_kind == "output")
        if not start_ok:
            problems.append(f"{at(c)}: connection {c.start} -> {c.end} starts at {c.start}, "
                            f"which is {start_kind}, not a source")
        elif not end_ok:
            if c.end.element is None:
                problems.append(f"{at(c)}: connection {c.start} -> {c.end} ends at system "
                                f"connector {c.end}, which is declared {end_kind}: a connection "
                                "from a component feeds a system output")
            else:
                problems.append(
                    f"{at(c)}: connection {c.start} -> {c.end} ends at {c.end}, which is "
                    f"{end_kind}: output to output is not allowed" if end_kind == "output" else
                    f"{at(c)}: connection {c.start} -> {c.end} ends at {c.end}, which is "
                    f"{end_kind}, not an input")
        start_type, end_type = (_REAL.get(t, t) for t in (start_type, end_type))
        if start_type != end_type:
            problems.append(f"{at(c)}: connection {c.start} -> {c.end} joins {start_type} "
                            f"to {end_type}")
        elif start_type not in CARRIED:
            problems.append(f"{at(c)}: connection {c.start} -> {c.end} is {start_type}; "
                            "robocosim exchanges Real, Integer, Boolean and Enumeration "
                            "signals")
        elif start_type != "Real" and c.transformed:
            problems.append(f"{at(c)}: connection {c.start} -> {c.end} is {start_type} and "
                            "has a LinearTransformation, which SSP 1.0 defines for Real "
                            "connections only: remove it (the value passes as it is)")
    return problems
