"""Unpacked FMUs, kept by content: an FMU is unzipped once, not at every instance.

Each instance still gets a folder of its own (slave.py removes it when the instance is
freed); here it is filled with hard links into ``<cache>/<sha256 of the FMU file>/``
instead of being unzipped again, so a run, or a sweep worker's thousandth run, costs a
few dozen links instead of an extraction, and the FMU's Python modules (pythonfmu)
are compiled once (their ``__pycache__`` lives in the cached copy).

Never stale: the key is the sha256 of the FMU's bytes, computed at every use, so an
edited or rebuilt FMU is unpacked afresh. A cached copy is checked against the manifest
written when it was unpacked (every file's size and mtime): one an FMU has written into
is unpacked again. Copies are made in a temporary folder and renamed into place, so
two processes never see half a copy. The cache lives in ``$ROBOCOSIM_FMU_CACHE``
(default ``~/.cache/robocosim/fmus``; ``off`` turns it off) and keeps the newest
``KEEP`` FMUs. Without a usable cache folder an FMU is unzipped as before.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

log = logging.getLogger("robocosim")
KEEP = 32  # FMUs kept unpacked (about 1 MB each for robocosim's)
MANIFEST = ".robocosim-manifest.json"


def cache_root() -> Path | None:
    where = os.environ.get("ROBOCOSIM_FMU_CACHE", "")
    if where.strip().lower() == "off":
        return None
    return Path(where) if where.strip() else Path.home() / ".cache" / "robocosim" / "fmus"


def _manifest(folder: Path) -> dict:
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != MANIFEST:
            st = p.stat()
            out[str(p.relative_to(folder))] = [st.st_size, st.st_mtime_ns]
    return out


def _intact(folder: Path) -> bool:
    try:
        recorded = json.loads((folder / MANIFEST).read_text())
        return recorded == _manifest(folder)
    except (OSError, ValueError):
        return False


def cached_copy(path: Path, digest: str | None = None) -> Path | None:
    """The folder holding the FMU `path` unpacked (made now if needed), or None when there
    is no usable cache. `digest`: the sha256 of its bytes, if the caller has it."""
    from fmpy import extract

    from ..common.provenance import file_digest

    root = cache_root()
    if root is None:
        return None
    digest = digest or file_digest(path)
    folder = root / digest
    if folder.is_dir() and _intact(folder):
        try:
            os.utime(folder)  # used now: the last to be pruned
        except OSError:
            pass
        return folder
    tmp = root / f".tmp-{digest}-{os.getpid()}"
    try:
        root.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)
        extract(str(path), unzipdir=str(tmp))
        _compile_python(tmp)
        (tmp / MANIFEST).write_text(json.dumps(_manifest(tmp)))
        if folder.exists():  # a copy an FMU has written into: replaced
            shutil.rmtree(folder, ignore_errors=True)
        try:
            os.rename(tmp, folder)
        except OSError:  # another process put its copy there first: use that one
            shutil.rmtree(tmp, ignore_errors=True)
            if not (folder.is_dir() and _intact(folder)):
                return None
        _prune(root)
        return folder
    except OSError as err:  # a cache folder that cannot be written: unzip per instance
        log.debug("FMU cache %s not used: %s", root, err)
        shutil.rmtree(tmp, ignore_errors=True)
        return None


def _compile_python(folder: Path) -> None:
    """Byte-compile a pythonfmu FMU's modules in the cached copy (once, not per run)."""
    import compileall

    resources = folder / "resources"
    if (resources / "slavemodule.txt").is_file():
        compileall.compile_dir(str(resources), quiet=2)


def _prune(root: Path) -> None:
    entries = sorted((p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")),
                     key=lambda p: p.stat().st_mtime, reverse=True)
    for old in entries[KEEP:]:
        shutil.rmtree(old, ignore_errors=True)


def unpack(path, dest: str) -> str:
    """The FMU `path` unpacked into the empty folder `dest` (returned): hard links into the
    cached copy (copies where links cannot be made), or unzipped when there is no cache."""
    from fmpy import extract

    source = cached_copy(Path(path))
    if source is not None:
        for copy in (os.link, shutil.copy2):  # hard links; copies on another file system
            try:
                shutil.copytree(source, dest, copy_function=copy, dirs_exist_ok=True,
                                ignore=shutil.ignore_patterns(MANIFEST))
                return dest
            except (OSError, shutil.Error):  # or pruned meanwhile by another process
                shutil.rmtree(dest, ignore_errors=True)
                os.makedirs(dest, exist_ok=True)
    return extract(str(path), unzipdir=dest)
