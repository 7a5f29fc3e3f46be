"""robocosim reproduce: every case of the paper's Section 5."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

log = logging.getLogger("robocosim")


def _reproduce(args) -> int:
    from ..outputs.run_folder import claim_study_folder
    from ..studies.reproduce import SCENARIO_DIR, load_cases, reproduce

    folder = Path(args.scenarios or SCENARIO_DIR)
    load_cases(folder)  # a missing case: said before the lock
    print(f"scenarios  {folder}" + ("" if args.scenarios else
                                    " (the shipped ones; --scenarios DIR for a copy)"))
    with claim_study_folder(Path(args.output_dir), "reproduction"):  # locked while it runs
        return reproduce(Path(args.output_dir), args.scenarios)


REPRODUCE_DESCRIPTION = """\
Run the five cases of the paper's Section 5 (the shipped scenarios, or those of
--scenarios DIR),
write each run's files, Figures 1-12, and reproduction.md / reproduction.json:
the paper's claims beside ours, with whether each holds."""


REPRODUCE_EXIT_CODES = """\
exit codes:
  0    every claim holds
  1    at least one claim does not hold (reproduction.md says which)
  2    a mistake: a missing or malformed scenario, an unwritable folder
  130  interrupted (Ctrl-C)"""


def add_parser(sub, common, command) -> None:
    rp = sub.add_parser("reproduce", parents=[common],
                        help="run every case of the paper's Section 5",
                        description=REPRODUCE_DESCRIPTION, epilog=REPRODUCE_EXIT_CODES,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    rp.add_argument("--output-dir", default="out/reproduction",
                    help="folder of the runs, figures and reproduction.md/json "
                         "(default out/reproduction)")
    rp.add_argument("--scenarios", type=Path, default=None,
                    help="folder with the five scenario files, e.g. the scenarios/ of a "
                         "`robocosim examples --copy` (default: the shipped scenarios, "
                         "wherever it runs; a scenarios/ in the current folder is not "
                         "read unless named)")
    rp.set_defaults(func=_reproduce)
