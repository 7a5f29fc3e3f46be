"""Reading an input file without hanging on it or filling memory with it.

A FIFO (named pipe) blocks the reader until something writes into it; a device such as
/dev/zero never ends; a socket cannot be opened at all. Every file robocosim reads is
asked first whether it is a regular file (``stat``, which does not open it), refused by
name if not, and read up to a limit of bytes.
"""

from __future__ import annotations

import stat
from pathlib import Path

from .errors import RobocosimError

#: a scenario (TOML) larger than this is no scenario: refused unread
MAX_SCENARIO_BYTES = 4 << 20
#: TOML tables and arrays nested deeper than this are refused (Python's tomllib recurses:
#: a deep enough nesting is a RecursionError)
MAX_TOML_DEPTH = 32

_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISDIR, "a folder"))


def not_regular(path) -> str | None:
    """What `path` is when it exists and is not a regular file ("a FIFO (named pipe)", ...);
    None for a regular file or a path that does not exist (the caller says that)."""
    try:
        mode = Path(path).stat().st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode):
        return None
    return next((kind for test, kind in _KINDS if test(mode)), "not a regular file")


def read_regular(path, what: str, limit: int, error=RobocosimError) -> bytes:
    """The bytes of the regular file `path` (at most `limit`), or `error` naming `what` and
    why: not a regular file, or larger than the limit."""
    kind = not_regular(path)
    if kind is not None:
        raise error(f"{path}: {kind}, not a regular file; a {what} is read from a file")
    with open(path, "rb") as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise error(f"{path}: larger than {limit >> 20} MiB, the limit of a {what}; not read")
    return data


def toml_depth(text: str) -> int:
    """The deepest nesting of brackets and braces outside strings and comments, a bound
    on how deep tomllib would recurse (dotted keys nest without brackets, but tomllib
    builds those without recursing)."""
    depth = deepest = 0
    quote = None
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if quote:
            if c == "\\" and quote == '"':
                i += 2
                continue
            if c == quote:
                quote = None
        elif c in "\"'":
            quote = c
        elif c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth -= 1
        elif c == "\n":
            if depth <= 0:
                depth = 0
        i += 1
    return deepest
