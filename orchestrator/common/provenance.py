"""Where a result came from: digests of the inputs, versions of the tools.

A sweep keys its runs by these digests (a changed scenario, system or FMU is a
new run, never a stale row), and ``run.json`` records them, so any result can be
traced to the exact files that produced it.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
from pathlib import Path

#: packages whose versions a result records
PACKAGES = ("robocosim", "fmpy", "pythonfmu", "pythonfmu3", "numpy", "scipy", "dask",
            "distributed", "lxml")


def file_digest(path) -> str | None:
    """sha256 of a file (or of every file of a folder, names included); None if missing."""
    path = Path(path)
    h = hashlib.sha256()
    if path.is_file():
        with path.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        return h.hexdigest()
    if path.is_dir():
        for p in sorted(q for q in path.rglob("*") if q.is_file()):
            h.update(str(p.relative_to(path)).encode() + b"\0")
            h.update((file_digest(p) or "").encode())
        return h.hexdigest()
    return None


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name).lower()


def _installed_from_folder_names() -> dict[str, str | None]:
    """{normalised name: version} from the ``NAME-VERSION.dist-info`` folders on sys.path,
    the first one on the path winning, as for importlib.metadata (None: the first is named
    otherwise, an .egg-info say; then importlib.metadata reads it). The installers name the
    folder after the METADATA's Name and Version (the wheel and the packaging specs), so
    this reads no file: importlib.metadata parses each METADATA with the email package,
    about 50 ms for these few packages, at every run."""
    found: dict[str, str | None] = {}
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for folder in names:
            stem, dot, ext = folder.rpartition(".")
            if not dot or ext.lower() not in ("dist-info", "egg-info"):
                continue
            name, _, version = stem.partition("-")
            plain = ext.lower() == "dist-info" and version and "-" not in version
            found.setdefault(_normalise(name), version if plain else None)
    return found


def package_versions() -> dict[str, str | None]:
    """The versions of PACKAGES installed (None: not installed)."""
    by_folder = _installed_from_folder_names()
    out = {}
    for name in PACKAGES:
        version = by_folder.get(_normalise(name))
        if version is None:  # an egg, a folder named otherwise: ask importlib.metadata
            from importlib import metadata  # (its import alone is 15 ms: email, zipfile)

            try:
                version = metadata.version(name)
            except metadata.PackageNotFoundError:
                version = None
        out[name] = version
    return out


def digests(scenario_path, system_path, components: dict) -> dict:
    """Digests of a run's inputs: the scenario file, the system's file and each FMU used
    (after ``[replace]``: `components` maps instance -> FMU path), and robocosim's version."""
    from robocosim import __version__

    system_path = Path(system_path)
    system_file = system_path / "SystemStructure.ssd" if system_path.is_dir() else system_path
    return {
        "scenario": file_digest(scenario_path) if scenario_path else None,
        "system": file_digest(system_file),
        "fmus": {inst: {"path": str(p), "sha256": file_digest(p)}
                 for inst, p in sorted(components.items())},
        "robocosim": __version__,
    }


def digest_of(d: dict) -> str:
    """One short digest of a :func:`digests` dictionary (for a run key)."""
    import json

    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
