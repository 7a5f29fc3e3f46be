"""A system's structure as the master steps it (libcosim's system_structure): its
components, connectors, connections with their linear transformations, parameter values
and default experiment. Read from an SSD by system/ssd.py; built by hand in tests."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .units import Unit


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
    line: int | None = None  # in the SSD
    transformed: bool = False  # carries an explicit LinearTransformation
    suppress_unit_conversion: bool = False


@dataclass(frozen=True)
class ConnectorDecl:
    """A connector as the SSD declares it."""

    name: str
    kind: str
    type: str | None = None  # Real, Integer, ... (None: not declared)
    unit: str | None = None
    line: int | None = None


@dataclass(frozen=True)
class ParameterValue:
    """One value of a parameter binding: `target` is ``element.variable`` or a system
    connector; `value` typed as its SSV type says; `where` names the file and line."""

    target: str
    type: str
    value: object
    unit: str | None
    where: str
    units: dict = field(default_factory=dict)  # the parameter set's own ssv:Units


@dataclass
class SystemStructure:
    path: Path
    name: str
    components: dict[str, Path]  # instance name -> FMU file
    connectors: dict[str, str]  # system connector -> kind (input, output, parameter)
    connections: list[Connection] = field(default_factory=list)
    #: (element or None, connector) -> unit the SSD declares for it (ssc:Real unit)
    connector_units: dict = field(default_factory=dict)
    #: (element or None, connector) -> ConnectorDecl
    declarations: dict = field(default_factory=dict)
    units: dict[str, Unit] = field(default_factory=dict)  # ssd:Units
    parameter_values: list[ParameterValue] = field(default_factory=list)
    #: DefaultExperiment: start, stop, step (None where the SSD says nothing)
    default_experiment: dict = field(default_factory=lambda: {"start": None, "stop": None,
                                                               "step": None})
    notes: list[str] = field(default_factory=list)  # what was read in a non-standard form
    where: str = ""  # the SSD file (or .ssp), for messages
    #: every file read (the SSD or .ssp, .ssv, .ssm): a name stable across reads -> path
    files: dict = field(default_factory=dict)
    _tmp: object = None  # keeps an extracted .ssp alive

    def inputs_of_system(self):
        return [n for n, k in self.connectors.items() if k == "input"]
