"""``python -m robocosim``: the ``robocosim`` command."""

import sys

from robocosim.orchestrator.cli.main import console_main

sys.exit(console_main())
