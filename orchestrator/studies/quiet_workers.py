"""The embedded cluster's workers keep their own warnings off robocosim's stderr.

A LocalCluster's worker processes write their log on the terminal robocosim writes on. A
run's errors are its row in runs.csv; what a worker warns about on its way down (a task
cancelled when SIGTERM or Ctrl-C closes the cluster: "Async instruction ... ended with
CancelledError") is not the user's: robocosim's own line says what happened and how to
resume. Registered by studies.runner.make_client for its LocalCluster only (workers
behind --scheduler are the user's), and not with -v.
"""

from __future__ import annotations

import logging

from distributed.diagnostics.plugin import WorkerPlugin


class QuietWorkerLogs(WorkerPlugin):
    """In each worker (present and future): the `distributed` loggers at ERROR."""

    name = "robocosim-quiet-worker-logs"

    def setup(self, worker):
        logging.getLogger("distributed").setLevel(logging.ERROR)
