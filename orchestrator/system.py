"""The plant's structure, read from SSP: which FMUs, how they connect.

Parsing is fmpy's (``fmpy.ssp.ssd.read_ssd``, with the SSP 1.0 schema); this
module turns its objects into a flat :class:`SystemStructure` and checks the
connections against the FMUs' model descriptions. A system reads from an
``.ssp`` archive, a bare ``.ssd`` file, or a folder holding
``SystemStructure.ssd``. Component sources are resolved relative to the SSD.

Connections to and from the system's own connectors may be standard SSP
connections, or sit in the annotation ``org.robocosim.system-connections``
(same attributes, namespace ``urn:robocosim:ssp``): libcosim and ecos reject
any connection without ``startElement``/``endElement``, and ignore
annotations, so an SSD written that way runs unchanged in them too.
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from .errors import SystemError_
from .slave import close_matches


@dataclass(frozen=True)
class Endpoint:
    """A connector: ``element`` is None for the system's own connectors."""

    element: str | None
    connector: str

    def __str__(self):
        return self.connector if self.element is None else f"{self.element}.{self.connector}"


@dataclass(frozen=True)
class Connection:
    start: Endpoint
    end: Endpoint
    factor: float = 1.0  # SSP LinearTransformation: end = factor * start + offset
    offset: float = 0.0


@dataclass
class SystemStructure:
    path: Path
    name: str
    components: dict[str, Path]  # instance name -> FMU file
    connectors: dict[str, str]  # system connector -> kind (input, output, parameter)
    connections: list[Connection] = field(default_factory=list)
    #: (element or None, connector) -> unit the SSD declares for it (ssc:Real unit)
    connector_units: dict = field(default_factory=dict)
    _tmp: object = None  # keeps an extracted .ssp alive

    def inputs_of_system(self):
        return [n for n, k in self.connectors.items() if k == "input"]


ANNOTATION = "org.robocosim.system-connections"
_REAL = {"Float64": "Real", "Float32": "Real"}  # FMI 3.0 names of FMI 2.0's Real
_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
       "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon", "rc": "urn:robocosim:ssp"}


def _connector_units(root) -> dict:
    units = {}
    for c in root.xpath("ssd:System/ssd:Connectors/ssd:Connector", namespaces=_NS):
        real = c.find("ssc:Real", _NS)
        units[(None, c.get("name"))] = real.get("unit") if real is not None else None
    for comp in root.xpath("ssd:System/ssd:Elements/ssd:Component", namespaces=_NS):
        for c in comp.xpath("ssd:Connectors/ssd:Connector", namespaces=_NS):
            real = c.find("ssc:Real", _NS)
            units[(comp.get("name"), c.get("name"))] = (real.get("unit") if real is not None
                                                        else None)
    return units


def _annotated_connections(root) -> list[Connection]:
    found = root.xpath(f"ssd:System/ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']"
                       "//rc:Connection", namespaces=_NS)
    return [Connection(Endpoint(c.get("startElement"), c.get("startConnector")),
                       Endpoint(c.get("endElement"), c.get("endConnector")),
                       float(c.get("factor", 1.0)), float(c.get("offset", 0.0)))
            for c in found]


def _ssd_archive(path: Path):
    """(file object fmpy can read as an .ssp, folder the sources are relative to, tmp)."""
    if path.is_dir():
        path = path / "SystemStructure.ssd"
    if not path.exists():
        raise SystemError_(f"{path}: system file not found")
    if path.suffix.lower() == ".ssp":
        tmp = tempfile.TemporaryDirectory(prefix="robocosim_ssp_")
        try:
            with zipfile.ZipFile(path) as z:
                for name in z.namelist():
                    if name.startswith("/") or ".." in Path(name).parts:
                        raise SystemError_(f"{path}: entry '{name}' escapes the archive")
                z.extractall(tmp.name)
        except zipfile.BadZipFile as err:
            raise SystemError_(f"{path}: not a valid .ssp archive: {err}") from None
        return str(path), Path(tmp.name), tmp
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        z.writestr("SystemStructure.ssd", path.read_bytes())
    buffer.seek(0)
    return buffer, path.parent, None


def _ssd_bytes(archive) -> bytes:
    if hasattr(archive, "seek"):
        archive.seek(0)
    with zipfile.ZipFile(archive) as z:
        return z.read("SystemStructure.ssd")


def read_system(path) -> SystemStructure:
    from fmpy.ssp.ssd import Component, read_ssd

    path = Path(path)
    archive, base, tmp = _ssd_archive(path)
    try:
        ssd = read_ssd(archive, validate=True)
    except SystemError_:
        raise
    except Exception as err:
        first = str(err).strip().splitlines()
        detail = " ".join(first[:2]) if first else type(err).__name__
        raise SystemError_(f"{path}: not a valid SSP system structure: {detail}") from None
    system = ssd.system
    components = {}
    for element in system.elements:
        if not isinstance(element, Component):
            raise SystemError_(f"{path}: nested systems are not supported ('{element.name}')")
        if element.name in components:
            raise SystemError_(f"{path}: component name '{element.name}' is used twice")
        if not element.source:
            raise SystemError_(f"{path}: component '{element.name}' has no source")
        components[element.name] = (base / element.source).resolve()
    connectors = {c.name: c.kind for c in system.connectors}
    connections = []
    for c in system.connections:
        t = getattr(c, "linearTransformation", None)
        connections.append(Connection(
            Endpoint(c.startElement, c.startConnector), Endpoint(c.endElement, c.endConnector),
            factor=t.factor if t else 1.0, offset=t.offset if t else 0.0))
    from lxml import etree

    root = etree.fromstring(_ssd_bytes(archive))
    connections += _annotated_connections(root)
    return SystemStructure(path=path, name=system.name or path.stem, components=components,
                           connectors=connectors, connections=connections,
                           connector_units=_connector_units(root), _tmp=tmp)


def check_connections(system: SystemStructure, variables: dict[str, dict]) -> None:
    """Check every connection against the FMUs' variables (instance -> name -> variable).

    Refused: an unknown instance or variable, an input connected twice, a
    connection that ends on an output or starts on an input, a type mismatch.
    """
    where = system.path

    def resolve(ep: Endpoint):
        if ep.element is None:
            kind = system.connectors.get(ep.connector)
            if kind is None:
                raise SystemError_(f"{where}: unknown system connector '{ep.connector}'"
                                   + close_matches(ep.connector, system.connectors))
            return kind, "Real"
        if ep.element not in variables:
            raise SystemError_(f"{where}: connection names unknown instance '{ep.element}'"
                               + close_matches(ep.element, variables))
        v = variables[ep.element].get(ep.connector)
        if v is None:
            raise SystemError_(f"{where}: instance '{ep.element}' has no variable "
                               f"'{ep.connector}'"
                               + close_matches(ep.connector, variables[ep.element]))
        return v.causality, v.type

    ends = {}
    for c in system.connections:
        start_kind, start_type = resolve(c.start)
        end_kind, end_type = resolve(c.end)
        # a system input or parameter feeds components; a system output is fed
        start_ok = (start_kind in ("output", "calculatedParameter") if c.start.element
                    else start_kind in ("input", "parameter"))
        end_ok = (end_kind in ("input", "parameter") if c.end.element else end_kind == "output")
        if not start_ok:
            raise SystemError_(f"{where}: connection {c.start} -> {c.end} starts at "
                               f"{c.start}, which is {start_kind}, not a source")
        if not end_ok:
            raise SystemError_(f"{where}: connection {c.start} -> {c.end} ends at {c.end}, "
                               f"which is {end_kind}: output to output is not allowed"
                               if end_kind == "output" else
                               f"{where}: connection {c.start} -> {c.end} ends at {c.end}, "
                               f"which is {end_kind}, not an input")
        start_type, end_type = (_REAL.get(t, t) for t in (start_type, end_type))
        if start_type != end_type:
            raise SystemError_(f"{where}: connection {c.start} -> {c.end} joins {start_type} "
                               f"to {end_type}")
        key = str(c.end)
        if key in ends:
            raise SystemError_(f"{where}: input {key} is connected twice "
                               f"(from {ends[key]} and from {c.start})")
        ends[key] = str(c.start)
