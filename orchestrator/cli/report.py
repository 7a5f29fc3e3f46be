"""robocosim report: one self-contained HTML page of an output folder."""

from __future__ import annotations

import argparse
from pathlib import Path


def report_command(args) -> int:
    from ..outputs.report import write_report
    from ..outputs.run_folder import FolderBusy, busy

    who = busy(Path(args.folder))
    if who is not None:  # its files are still being written: a report now would be stale
        raise FolderBusy(f"{args.folder}: busy: {who} is writing into this folder; report "
                         "it when that has finished")
    path = write_report(Path(args.folder), args.scenario)
    print(f"written: {path}")
    return 0


def add_parser(sub, common) -> None:
    p = sub.add_parser("report", parents=[common],
                       help="one self-contained HTML page of an output folder",
                       description="Write DIR/report.html: every figure of the folder "
                                   "(embedded), its tables, its scenario and provenance.",
                       epilog="exit codes: 0 written, 2 not a folder or not writable",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", help="an output folder of run, sweep, robustness or reproduce")
    p.add_argument("--scenario", type=Path, default=None,
                   help="show this scenario file (a sweep's folder does not record one)")
    p.set_defaults(func=report_command)
