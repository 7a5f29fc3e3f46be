"""``robocosim plot RESULTS [SIGNAL ...] [--output PNG]``: signals of a results.csv (or
results.npz) against time, with matplotlib (fmpy.util.plot_result needs plotly, which
robocosim does not install)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..common.errors import RobocosimError


def read_results(path: Path):
    """results.csv (fmpy.util.read_csv's layout, 'time' first) or results.npz."""
    import numpy as np

    if not path.is_file():
        raise RobocosimError(f"{path}: results file not found")
    if path.suffix.lower() == ".npz":
        with np.load(path) as data:
            return data[data.files[0]]
    if path.suffix.lower() != ".csv":
        raise RobocosimError(f"{path}: plot takes a results.csv or results.npz")
    from fmpy.util import read_csv

    with open(path, "rb") as f:
        lines = f.read(1 << 16).count(b"\n")
    if lines < 2 and path.stat().st_size < (1 << 16):  # a header only (a run killed early)
        raise RobocosimError(f"{path}: no rows to plot (a header only: the run recorded "
                             "none)")
    try:
        r = read_csv(str(path))
    except (ValueError, IndexError) as err:
        raise RobocosimError(f"{path}: not a results table: {err}") from None
    if r.dtype.names is None or r.dtype.names[0] != "time" or r.ndim != 1:
        raise RobocosimError(f"{path}: not a results table (its first column is not time)")
    return r


def command(args) -> int:
    from ..outputs.plots import plot_columns

    if args.output is not None and args.output.suffix.lower() != ".png":
        raise RobocosimError(f"--output {args.output}: plot writes a PNG; name it .png")
    results = read_results(args.results)
    out = args.output or args.results.with_name(
        args.results.stem + ("-" + "-".join(args.signals) if args.signals else "") + ".png")
    print(f"written: {plot_columns(results, args.signals or None, path=out)}")
    return 0


def add_parser(sub, common) -> None:
    p = sub.add_parser("plot", parents=[common],
                       help="signals of a results.csv against time, as a PNG",
                       description=__doc__.split("\n\n")[0],
                       epilog="exit codes: 0 written, 2 no such file or signal",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", type=Path, help="results.csv (or results.npz) of a run")
    p.add_argument("signals", nargs="*", help="columns to plot (default: every one)")
    p.add_argument("--output", type=Path, default=None,
                   help="the PNG (default: beside RESULTS, named after it and the signals)")
    p.set_defaults(func=command)
