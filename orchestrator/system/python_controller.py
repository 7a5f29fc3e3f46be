"""robocosim's Python controller in the place of an SSD's controller component.

A closed-loop SSD (``scenarios/systems/closed_loop``) holds its controller as an
FMU, so that libcosim and ecos run the whole loop. robocosim runs it either way:
with the FMU (a scenario without ``[controller]``), or with the Python
controller standing in for that component (``[controller] replaces =
"controller"``), like any replaced FMU, by configuration only.

For the Python controller the component is taken out of the system, and its
connections become system connectors: a connection into the component
(``arm.q1 -> controller.q1``) makes a system output named as the component's
connector (``q1``), which the controller reads; a connection out of it
(``controller.u1 -> motor.u1``) makes a system input (``u1``), which the
controller drives; a system output the component fed (``x_d``) is dropped: the
controller records its commands and signals under its own names. What cannot
be carried over is refused by name: a component connector fed from a system
connector or by a transformation other than an existing system output's, a
parameter binding on the component (a Python controller takes its parameters
from ``[controller] parameters``), a system connector name already used
otherwise.
"""

from __future__ import annotations

import copy
from dataclasses import replace

from ..common.errors import ScenarioError
from ..core.slave import close_matches
from .ssd import ConnectorDecl, Endpoint, SystemStructure


def python_controller_in_place(system: SystemStructure, instance: str,
                               where: str = "scenario") -> SystemStructure:
    """`system` with component `instance` taken out and its connections made system
    connectors (see the module); ScenarioError naming what cannot be carried over."""
    ssd = system.where or str(system.path)
    lead = f"{where}: [controller] replaces = '{instance}'"
    if instance not in system.components:
        raise ScenarioError(f"{lead}: no component '{instance}' in {ssd}"
                            + close_matches(instance, system.components))
    bound = [p for p in system.parameter_values if p.target.startswith(f"{instance}.")]
    if bound:
        raise ScenarioError(f"{lead}: {bound[0].where}: the SSD binds {bound[0].target}; the "
                            "Python controller takes its parameters from [controller] "
                            "parameters, not from the component's bindings")
    connectors = dict(system.connectors)
    declarations = {k: v for k, v in system.declarations.items() if k[0] != instance}
    units = {k: v for k, v in system.connector_units.items() if k[0] != instance}
    feeding = {c.end.connector: c for c in system.connections if c.end.element is None}
    for c in system.connections:  # outputs the component fed lose their source
        if c.start.element == instance and c.end.element is None:
            name = c.end.connector
            connectors.pop(name, None)
            declarations.pop((None, name), None)
            units.pop((None, name), None)
            feeding.pop(name, None)

    def add(name: str, kind: str, line) -> None:
        if connectors.get(name, kind) != kind:
            raise ScenarioError(f"{lead}: its connector {name} would become a system {kind}, "
                                f"but {ssd} has a system {connectors[name]} named {name}")
        connectors[name] = kind
        decl = system.declarations.get((instance, name))
        declarations[(None, name)] = ConnectorDecl(
            name, kind, decl.type if decl is not None else "Real",
            decl.unit if decl is not None else None, line)
        unit = system.connector_units.get((instance, name))
        if unit is not None:
            units[(None, name)] = unit

    connections = []
    for c in system.connections:
        start, end = c.start, c.end
        at = f" (line {c.line})" if c.line else ""
        if instance not in (start.element, end.element):
            connections.append(c)
        elif start.element == instance and end.element is None:
            continue  # dropped above
        elif start.element == instance:  # a command: driven by the Python controller
            if system.connectors.get(start.connector) == "input":
                raise ScenarioError(f"{lead}: {c.start} -> {c.end}{at}: {ssd} already has a "
                                    f"system input {start.connector}; the controller's command "
                                    "would drive what it drives too")
            add(start.connector, "input", c.line)
            connections.append(replace(c, start=Endpoint(None, start.connector)))
        elif start.element is None:
            raise ScenarioError(f"{lead}: {c.start} -> {c.end}{at}: the component is fed "
                                f"from system connector {start.connector}; the Python "
                                "controller reads measurements from components only")
        else:  # a measurement: read by the Python controller from a system output
            name = end.connector
            same = feeding.get(name)
            if same is not None:
                if same.start != start or (same.factor, same.offset) != (c.factor, c.offset):
                    raise ScenarioError(f"{lead}: {c.start} -> {c.end}{at}: the system output "
                                        f"{name} carries {same.start} otherwise (line "
                                        f"{same.line}); the controller would read another "
                                        "signal than the component did")
                continue  # the system output already carries it, as the component read it
            add(name, "output", c.line)
            new = replace(c, end=Endpoint(None, name))
            feeding[name] = new
            connections.append(new)
    new_system = copy.copy(system)
    new_system.components = {k: v for k, v in system.components.items() if k != instance}
    new_system.connectors = connectors
    new_system.declarations = declarations
    new_system.connector_units = units
    new_system.connections = connections
    new_system.notes = [*system.notes, f"component '{instance}' ({system.components[instance]})"
                        " is replaced by robocosim's Python controller"]
    return new_system
