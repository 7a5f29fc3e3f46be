"""The grid-and-Dask runner every study shares: a Dask client (on a scheduler or an
embedded LocalCluster), progress on stderr, and `execute`, which submits one task per
run not yet in the study's table and adds the rows as they arrive (resumable)."""

from __future__ import annotations

import os
import sys

from ..common.errors import ScenarioError
from ..outputs.run_table import AXES


class Progress:
    """The runs of a study on one tqdm line: finished of total, failed, wall time, ETA,
    rate."""

    def __init__(self, total: int, stream=None, what: str = "runs"):
        from tqdm import tqdm

        from ..core.observers import BAR_FORMAT

        self.total, self.done, self.failed = total, 0, 0
        self.stream = stream or sys.stderr
        self.bar = tqdm(total=total, file=self.stream, unit=f" {what}", desc=f"{what}: ",
                        bar_format=BAR_FORMAT, ncols=110, ascii=" #", mininterval=0.2)

    def update(self, row: dict):
        self.done += 1
        self.failed += row["status"] != "ok"
        if self.failed:
            self.bar.set_postfix_str(f"{self.failed} failed", refresh=False)
        self.bar.update(1)

    def close(self):
        self.bar.close()
        if self.failed:  # a failed run is a row, not an error: said once, at the end
            self.stream.write(f"robocosim: {self.failed} of {self.done} runs failed; their "
                              "rows in runs.csv say why (status, error)\n")
        self.stream.flush()


#: the first message a Dask scheduler sends (its comm handshake) is a few hundred bytes;
#: a length prefix beyond this is not a Dask scheduler talking
MAX_HANDSHAKE_BYTES = 1 << 20


def probe_scheduler(address: str, timeout: float) -> None:
    """Before Dask connects: a tcp:// scheduler must accept and send its handshake within
    `timeout` seconds, its length prefix (distributed.comm.tcp: 8 bytes, little-endian
    total length) a sane one. Dask's own connect waits on a port that accepts but never
    answers, and allocates whatever length a port that answers garbage announces."""
    import socket
    import struct
    import time

    if not address.startswith("tcp://"):
        return
    host, _, port = address[len("tcp://"):].rstrip("/").rpartition(":")
    host = host.strip("[]")
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as sock:
            head = b""
            while len(head) < 8:
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                data = sock.recv(8 - len(head))
                if not data:
                    raise ScenarioError(f"--scheduler {address}: the port closed the "
                                        "connection without a Dask handshake")
                head += data
    except TimeoutError:
        raise ScenarioError(f"--scheduler {address}: no Dask handshake within {timeout:g} s "
                            "(--scheduler-timeout): the port accepts but does not answer "
                            "as a Dask scheduler") from None
    except OSError as err:
        raise ScenarioError(f"--scheduler {address}: no Dask scheduler answered within "
                            f"{timeout:g} s (--scheduler-timeout): {err.strerror or err}"
                            ) from None
    size = struct.unpack("<Q", head)[0]
    if not 0 < size <= MAX_HANDSHAKE_BYTES:
        raise ScenarioError(f"--scheduler {address}: the port answers, but not as a Dask "
                            f"scheduler (a first message of {size} bytes announced)")


def _unguarded_script_hint() -> str:
    """Why workers fail to start from a script: Dask starts each as a new Python process
    (multiprocessing's spawn), which imports the script that started the study again."""
    import sys

    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path or "robocosim" in str(path):  # the command line, not a user's script
        return ""
    return (f"; {path} calls robocosim.sweep or robocosim.robustness: do it under `if "
            "__name__ == \"__main__\":` (Dask starts its workers as new Python processes, "
            "which import the script again)")


def make_client(scheduler: str | None = None, workers: int | None = None,
                timeout: float = 5.0):
    """A Dask client: on `scheduler` (reached, with a worker, within `timeout` seconds, or
    refused), or on an embedded LocalCluster sized to the cores."""
    import logging

    from dask.distributed import Client, LocalCluster

    from .checks import check_scheduler, check_workers

    check_scheduler(scheduler, timeout)
    check_workers(workers)

    if not logging.getLogger("robocosim").isEnabledFor(logging.DEBUG):
        for name in ("distributed", "dask"):  # the engine's INFO chatter is not the user's
            logging.getLogger(name).setLevel(logging.WARNING)
    if scheduler:
        probe_scheduler(scheduler, timeout)
        try:
            client = Client(scheduler, timeout=f"{timeout}s")
        except OSError as err:
            raise ScenarioError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                                f"{timeout:g} s (--scheduler-timeout): {err}") from None
        try:
            client.wait_for_workers(1, timeout=timeout)
        except (TimeoutError, OSError):
            client.close()
            raise ScenarioError(f"--scheduler {scheduler}: the scheduler has no worker after "
                                f"{timeout:g} s (--scheduler-timeout); start one with "
                                f"`dask worker {scheduler}`") from None
        return client, None
    import dask

    # runs are CPU-bound and short: the workers' sampling profiler and memory monitor
    # only take CPU from them (on a 2-core machine, measurably)
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        # no dashboard; the scheduler's HTTP routes on a free port: the default 8787 taken
        # by another cluster (a second sweep) is a "Port 8787 is already in use" warning
        try:
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=None, memory_limit=0,
                                   scheduler_kwargs={"dashboard_address": ":0"})
        except Exception as err:  # a worker process that could not start
            raise ScenarioError(f"the Dask workers did not start ({type(err).__name__}: "
                                f"{err}){_unguarded_script_hint()}") from None
    client = Client(cluster)
    if not logging.getLogger("robocosim").isEnabledFor(logging.DEBUG):
        from .quiet_workers import QuietWorkerLogs

        client.register_plugin(QuietWorkerLogs())  # our own workers print on our stderr
    return client, cluster


#: seconds without progress after which a study's run is stopped (--step-timeout of sweep
#: and robustness sets it; None: supervisor.STEP_TIMEOUT; 0: never)
step_timeout: float | None = None


def supervised(task, spec: dict, timeout: float | None):
    """`task(spec)` in a child process of the worker (supervisor.py): an FMU that crashes,
    exits or hangs (no progress for `timeout` s) costs the row, not the worker (Dask would
    retry the task on others, each dying in turn). ``task.prepare(spec)``, when the task
    has it, runs first in the worker, so its caches (worker_cache) serve every child."""
    from ..run import supervisor

    if not supervisor.available():
        return task(spec)
    prepare = getattr(task, "prepare", None)
    if prepare is not None:
        try:
            prepare(spec)
        except Exception:  # said by the run itself, in its row
            pass
    out = supervisor.supervise(lambda: task(spec), step_timeout=(
        supervisor.STEP_TIMEOUT if timeout is None else timeout))
    worker = f"{os.uname().nodename}:{os.getpid()}"  # the worker's, not its child's
    if out.said is not None:
        how, value = out.said
        if how == "raise":
            raise value
        if isinstance(value, dict) and "worker" in value:
            value["worker"] = worker
        return value
    row = {k: spec.get(k) for k in AXES}
    row.update(run_key=spec["run_key"], inputs=spec["inputs"], status="failed",
               error=out.reason, worker=worker)
    return row


def execute(client, task, specs, table, progress: Progress | None = None, judge=None):
    """Submit `task(spec)` for every spec whose run_key is not yet in `table`, each in a
    supervised child of its worker (:func:`supervised`); add each row as it arrives (with
    a judge, a Thresholds: the verdict's ``stable`` and ``stability_reason``). A task the
    engine gave up on is a row with the engine's error."""
    from dask.distributed import as_completed

    if judge is not None and hasattr(table, "rejudge"):  # resumed: today's thresholds
        table.rejudge(judge)
    todo = list({s["run_key"]: s for s in specs if s["run_key"] not in table.rows}.values())
    futures = {client.submit(supervised, task, s, step_timeout, key=f"run-{s['run_key']}",
                             pure=False): s
               for s in todo}
    for future in as_completed(futures):
        spec = futures[future]
        try:
            row = future.result()
        except Exception as err:  # the engine gave up on it (workers kept dying)
            row = {k: spec.get(k) for k in AXES}
            row.update(run_key=spec["run_key"], inputs=spec["inputs"], status="error",
                       error=f"engine: {type(err).__name__}: {err}")
        if judge is not None:  # the one verdict (orchestrator/outputs/verdict.py), and why
            verdict = judge.judge(row)
            row["stable"], row["stability_reason"] = verdict.stable, verdict.reason
        table.add(row)
        if progress:
            progress.update(row)
    return todo
