"""Where robocosim reads what it ships and writes what it builds.

Two layouts hold the same tree: a checkout (``fmus/``, ``scenarios/``, ... beside
``pyproject.toml``, used editable) and an installed wheel (``site-packages/robocosim/
fmus/``, ``.../scenarios/``, ...). :func:`root` is the folder that holds ``fmus/`` and
``scenarios/`` in either, so a path written relative to a shipped file (an SSD's
``../../../fmus/build/Motor.fmu``) means the same file in both.

What is built is never written into an installed package (it may be read-only, shared
between users, or replaced by the next ``pip install``): the FMUs and the compiled
native stepper go to the per-user cache, :func:`cache_root`, under a folder keyed by
the digest of their sources and by the Python and platform they were built for. In a
checkout they stay where the developer tools and tests expect them (``fmus/build/``,
``orchestrator/native/_build/``).

The one mapping between the two: in an installed robocosim, a path inside the
package's own ``fmus/build/`` (where the shipped SSDs and scenarios name their FMUs)
is read from the cache instead (``robocosim.fmus.build.shipped_fmu``). Nothing else is ever
substituted: robocosim writes nothing into the install, so no FMU of a user's can be
in that folder, and a path anywhere else is used as written.
"""

from __future__ import annotations

import hashlib
import os
import sys
import sysconfig
from pathlib import Path

#: overrides the per-user cache folder (an absolute or relative path)
CACHE_ENV = "ROBOCOSIM_CACHE"


def root() -> Path:
    """The folder holding ``fmus/``, ``scenarios/``, ``models/`` (checkout or install):
    the one above ``orchestrator/`` (pyproject.toml maps every package into it)."""
    return Path(__file__).resolve().parents[2]


def is_checkout() -> bool:
    """True when robocosim runs from a source tree (editable install, dev/setup)."""
    return (root() / "pyproject.toml").is_file()


def scenarios_dir() -> Path:
    """The shipped scenarios (and their SSP systems in ``systems/``)."""
    return root() / "scenarios"


def shipped_build_dir() -> Path:
    """The folder the shipped SSDs and scenarios name their FMUs in (``fmus/build``)."""
    return root() / "fmus" / "build"


def cache_root() -> Path:
    """``$ROBOCOSIM_CACHE``, or the user cache folder of platformdirs
    (``~/.cache/robocosim`` on Linux, ``~/Library/Caches/robocosim`` on macOS)."""
    where = os.environ.get(CACHE_ENV, "").strip()
    if where:
        return Path(where).expanduser().resolve()
    import platformdirs

    return Path(platformdirs.user_cache_dir("robocosim", appauthor=False))


def platform_tag() -> str:
    """The Python and platform a build is for, as ``cp311-linux-x86_64``: an FMU bundles
    Python sources for the host's libpython and the native stepper is machine code."""
    impl = sys.implementation.name[:2] if sys.implementation.name != "cpython" else "cp"
    return f"{impl}{sys.version_info[0]}{sys.version_info[1]}-" \
        + sysconfig.get_platform().replace(".", "_")


def keyed_cache_dir(kind: str, sources: list[Path]) -> Path:
    """``<cache>/<kind>/<platform tag>-<digest of the sources' names and bytes>``."""
    h = hashlib.sha256()
    for path in sources:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return cache_root() / kind / f"{platform_tag()}-{h.hexdigest()[:16]}"

