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
