"""Every shipped scenario gives the results it gave before a refactoring.

The digests in `data/results_digests.json` were recorded from the code before
the layers of issue 17; a deliberate change of results must update them in the
same commit and say why in its message.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SCENARIOS

DIGESTS = json.loads((Path(__file__).parent / "data" / "results_digests.json").read_text())
NAMES = sorted(k for k in DIGESTS if not k.startswith("_"))


def test_every_shipped_scenario_has_a_recorded_digest():
    assert sorted(p.stem for p in SCENARIOS.glob("*.toml")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_a_shipped_scenario_gives_its_recorded_results(name, fmus, tmp_path):
    if name == "sim2_vendor_motor" and "VendorMotor" not in fmus:
        pytest.skip("VendorMotor.fmu not built (no C compiler)")
    out = tmp_path / name
    done = subprocess.run([sys.executable, "-m", "robocosim", "run",
                           str(SCENARIOS / f"{name}.toml"), "--no-plots",
                           "--output-dir", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    digest = hashlib.sha256((out / "results.csv").read_bytes()).hexdigest()
    assert digest == DIGESTS[name]
