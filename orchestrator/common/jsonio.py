"""Strict JSON for every file robocosim writes: no NaN, no Infinity.

JSON has no non-finite numbers; Python's ``json`` writes them as ``NaN`` and
``Infinity``, which other readers reject. :func:`strict` turns them into
``null`` and :func:`dumps_strict` then dumps with ``allow_nan=False``, so a
value that slips through fails loudly instead of writing invalid JSON.
"""

from __future__ import annotations

import json
import math
from pathlib import Path


def strict(obj):
    """`obj` with every non-finite float (NumPy's included) replaced by None."""
    if isinstance(obj, float):  # numpy.float64 is a float
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if hasattr(obj, "dtype") and hasattr(obj, "tolist"):  # NumPy scalars and arrays
        return strict(obj.tolist())
    return obj


def dumps_strict(obj, indent: int | None = 2, **kwargs) -> str:
    """JSON text of `obj`, non-finite numbers as null; other objects (paths) as str."""
    kwargs.setdefault("default", str)
    return json.dumps(strict(obj), indent=indent, allow_nan=False, **kwargs)


def write_json(path, obj, indent: int | None = 2) -> Path:
    """Write `obj` as strict JSON (with a final newline) to `path`, whole or not at all: the
    text goes to a file beside it that then takes its name, so a full disk or a kill leaves
    the earlier file (or none), never a truncated one."""
    path = Path(path)
    text = dumps_strict(obj, indent=indent) + "\n"
    write_atomically(path, text.encode())
    return path


def write_atomically(path: Path, data: bytes) -> None:
    """`data` into `path` by a temporary file beside it and a rename (os.replace)."""
    import os

    tmp = path.with_name(f".{path.name}.part")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError as err:  # named by the file meant, not the temporary one
        tmp.unlink(missing_ok=True)
        raise OSError(err.errno, err.strerror, str(path)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
