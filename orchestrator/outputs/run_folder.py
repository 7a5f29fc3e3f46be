"""An output folder is owned by one command at a time and holds one kind of result.

The lock is an ``fcntl.flock`` on ``DIR/.robocosim.lock``, held while a run, sweep or
robustness study writes the folder (the kernel releases it even after kill -9). The lock
file says who holds it (pid and command), so a refusal names them; its holder removes it
when it lets go (never anyone else: a lock taken on a file that has been removed in the
meantime is dropped and taken again on the new one), so a finished folder keeps no lock
file. ``robocosim report`` of a locked folder is refused as busy.

A folder holds one kind of result (:func:`folder_holds`): a run's, a sweep's, a robustness
study's or a reproduction's. A command into a folder holding another kind is refused,
naming what it holds; a run into a folder holding an earlier run is refused unless the
user says ``--overwrite`` (that run's files are then removed first, so no stale plot or
reference is left beside the new results); a sweep or study resumes its own kind.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from ..common.errors import RobocosimError

LOCK_NAME = ".robocosim.lock"
#: (.results.npz.rows.csv: run_files.NPZ_ROWS, the rows of an npz run killed outright)
RUN_MARKERS = ("results.csv", "metrics.json", "results.npz", ".results.npz.rows.csv")
#: the files a run writes (plots.py's names), removed by --overwrite
RUN_FILES = (*RUN_MARKERS, "run.json", "reference.csv", "task_space_path.png",
             "task_error.png", "joint_error.png", "voltages.png", "currents.png",
             "torques.png", "report.html", "crash_traceback.txt")
#: the files that say which kind of result a folder holds (runs.csv: by its header)
KIND_MARKERS = (("run", RUN_MARKERS), ("sweep", ("max_stable_step.json",)),
                ("robustness study", ("study.json",)),
                ("reproduction", ("reproduction.json",)))


def output_folder(text, option: str = "--output-dir") -> Path:
    """--output-dir as given, or refused: empty, the current folder or one above it, the
    filesystem's root, the home folder, the temporary folder (a command's files would land
    loose among others, --overwrite would remove files of those names there, and a report
    would read all of it)."""
    import tempfile

    given = str(text)
    path = Path(given)
    try:
        where = path.expanduser().resolve()
    except (OSError, RuntimeError):
        where = None
    cwd = Path.cwd().resolve()
    special = {cwd: "the current one", Path(where.anchor if where else "/"):
               "the filesystem's root", Path.home().resolve(): "the home folder",
               Path(tempfile.gettempdir()).resolve(): "the temporary folder"}
    if where is not None and where not in special and where in cwd.parents:
        special[where] = "a folder above the current one"
    if not given.strip() or where in special:
        what = special.get(where, "an empty name")
        raise RobocosimError(f"{option} {given!r}: give a folder of its own for the files "
                             f"(not {what})")
    if path.exists() and not path.is_dir():
        raise RobocosimError(f"{option} {given!r}: is a file, not a folder")
    return path


class FolderBusy(RobocosimError):
    """Another robocosim command is writing into the folder."""


def _holder(fd: int) -> str:
    """'robocosim run (pid 123)' from the lock file's text 'pid command'."""
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 128).decode(errors="replace").split()
    pid = text[0] if text else "?"
    kind = " ".join(text[1:]) or "run"
    return f"another robocosim {kind} (pid {pid})"


class FolderLock:
    """An exclusive lock on an output folder, for the command `kind` ("run", "sweep",
    "robustness study"); ``release()`` (or the process's end) frees it."""

    def __init__(self, folder: Path, kind: str = "run"):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.kind = kind
        self._fd = None

    def acquire(self) -> FolderLock:
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _holder(fd)
                os.close(fd)
                raise FolderBusy(f"{self.folder}: busy: {holder} is writing into this "
                                 "folder; wait for it or choose another --output-dir"
                                 ) from None
            try:  # the file locked is still the folder's (its holder removes it on release)
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # locked a file its holder removed meanwhile: take the new one
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {self.kind}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            try:  # removed while still held: nobody else can have it (see acquire)
                self.path.unlink(missing_ok=True)
            except OSError:
                pass
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire() if self._fd is None else self

    def __exit__(self, *exc):
        self.release()
        return False


def busy(folder: Path) -> str | None:
    """Who holds `folder`'s lock ('another robocosim sweep (pid 123)'), or None. Looks
    with a shared lock, taken and dropped at once; never creates or removes the file."""
    try:
        fd = os.open(Path(folder) / LOCK_NAME, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _holder(fd)
    finally:
        os.close(fd)  # closing drops the shared lock
    return None


def _runs_csv_kind(path: Path) -> str | None:
    """The study whose header runs.csv has: 'sweep', 'robustness study' or None."""
    try:
        with path.open(encoding="utf-8", errors="replace") as f:
            header = tuple(f.readline().strip().split(","))
    except OSError:
        return None
    from .run_table import COLUMNS as SWEEP_COLUMNS
    from .study_table import COLUMNS as STUDY_COLUMNS

    return {SWEEP_COLUMNS: "sweep", STUDY_COLUMNS: "robustness study"}.get(header)


def folder_holds(folder: Path) -> tuple[str, str] | None:
    """(kind, the file that shows it) of the results `folder` holds, or None."""
    folder = Path(folder)
    for kind, markers in KIND_MARKERS:
        for m in markers:
            if (folder / m).exists():
                return kind, m
    if (folder / "runs.csv").is_file():
        kind = _runs_csv_kind(folder / "runs.csv")
        if kind is not None:
            return kind, "runs.csv"
    return None


def _refuse_other_kind(folder: Path, kind: str) -> None:
    held = folder_holds(folder)
    if held is not None and held[0] != kind:
        raise RobocosimError(f"{folder}: holds a {held[0]} ({held[1]}), not a {kind}'s "
                             "results; choose another --output-dir")


def check_study_folder(folder: Path, kind: str) -> None:
    """Refuse `folder` for a sweep or robustness study, without locking it: a file, busy
    (another command holds its lock), or holding another kind of result."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise RobocosimError(f"--output-dir {folder}: is a file, not a folder")
    who = busy(folder)
    if who is not None:
        raise FolderBusy(f"{folder}: busy: {who} is writing into this folder; wait for it "
                         "or choose another --output-dir")
    _refuse_other_kind(folder, kind)


def claim_study_folder(folder: Path, kind: str) -> FolderLock:
    """Lock `folder` for a sweep or robustness study (made if missing), refused when busy
    or when it holds another kind of result; its own kind is resumed."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise RobocosimError(f"--output-dir {folder}: is a file, not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    lock = FolderLock(folder, kind).acquire()
    try:
        _refuse_other_kind(folder, kind)
    except RobocosimError:
        lock.release()
        raise
    return lock


def earlier_run(folder: Path) -> str | None:
    """The file that shows `folder` holds an earlier run, or None."""
    return next((m for m in RUN_MARKERS if (Path(folder) / m).exists()), None)


def remove_earlier_run(folder: Path) -> None:
    """The files of the earlier run in `folder` (--overwrite), removed when the new run
    starts its first step: a mistake refused before that leaves the earlier run whole."""
    for name in RUN_FILES:
        (Path(folder) / name).unlink(missing_ok=True)


def claim_folder(folder: Path, overwrite: bool = False) -> FolderLock:
    """Make `folder`, lock it and refuse it if it holds an earlier run (unless `overwrite`:
    then :func:`remove_earlier_run` is the caller's, once the new run is set up)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = FolderLock(folder).acquire()
    held = folder_holds(folder)
    if held is not None and held[0] != "run":  # never --overwrite another kind's files
        lock.release()
        raise RobocosimError(f"{folder}: holds a {held[0]} ({held[1]}), not a run; choose "
                             "another --output-dir")
    marker = earlier_run(folder)
    if marker is not None:
        if not overwrite:
            lock.release()
            raise RobocosimError(f"{folder}: holds an earlier run ({marker}); pass --overwrite "
                                 "to replace it, or choose another --output-dir")
    return lock


def claim_default_folder(base: Path) -> tuple[Path, FolderLock]:
    """base, or base-2, base-3, ...: the first that holds no run and is not locked."""
    n = 1
    while True:
        folder = base if n == 1 else base.with_name(f"{base.name}-{n}")
        if folder_holds(folder) is None:
            try:
                return folder, claim_folder(folder)
            except FolderBusy:
                pass
            except RobocosimError:  # a run appeared between the look and the lock
                pass
        n += 1
