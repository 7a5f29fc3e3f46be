"""Shared fixtures: the FMUs, built once per test session from fmus/."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="session")
def fmus() -> dict[str, Path]:
    from robocosim.fmus.build import build_all

    return build_all(log=lambda m: None)


@pytest.fixture
def motor_fmu(fmus):
    return fmus["Motor"]


@pytest.fixture
def arm_fmu(fmus):
    return fmus["TwoLinkArm"]


@pytest.fixture
def slave_factory():
    """Instantiate FMUs by path; every one is freed at the end of the test."""
    from robocosim.orchestrator.slave import Fmi2Slave

    made = []

    def make(path, name, **start):
        s = Fmi2Slave(path, name)
        s.setup(0.0)
        s.enter_initialization_mode()
        for k, v in start.items():
            s.set_value(k, v)
        s.exit_initialization_mode()
        made.append(s)
        return s

    yield make
    for s in made:
        s.free()


@pytest.fixture(scope="session")
def faulty_fmu(tmp_path_factory) -> Path:
    """tests/fmu_sources/Faulty.py built with pythonfmu (no model description fix-up)."""
    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("faulty")
    return Path(FmuBuilder.build_FMU(ROOT / "tests" / "fmu_sources" / "Faulty.py", dest=out,
                                     canGetAndSetFMUstate=True))


def write_ssd(path: Path, components: dict, connections, connectors=()) -> Path:
    """A small SSD: components {name: fmu path}, connections [(a.b, c.d)], system
    connectors [(name, kind)]; an endpoint without a dot is a system connector."""
    def end(name, which):
        if "." in name:
            el, c = name.split(".", 1)
            return f'{which}Element="{el}" {which}Connector="{c}"'
        return f'{which}Connector="{name}"'

    comps = "\n".join(f'<ssd:Component name="{n}" source="{p}"/>' for n, p in components.items())
    conns = "\n".join(f"<ssd:Connection {end(a, 'start')} {end(b, 'end')}/>"
                      for a, b in connections)
    sysc = "\n".join(f'<ssd:Connector name="{n}" kind="{k}"/>' for n, k in connectors)
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
 xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="t">
<ssd:System name="t">
{'<ssd:Connectors>' + sysc + '</ssd:Connectors>' if connectors else ''}
<ssd:Elements>{comps}</ssd:Elements>
<ssd:Connections>{conns}</ssd:Connections>
</ssd:System></ssd:SystemStructureDescription>
""")
    return path
