"""Writing output files so that nothing a user already has is lost.

Every output is written under a unique hidden temporary name in its own folder
(``.<name>.<pid>-pid.<random>.partial<suffix>``; the temporary files of a process that is gone are removed
when the next one writes there, :func:`remove_stale_partials`) and renamed over the final name only when it is complete.
Two runs writing the same path never share a temporary file, a run that fails or is interrupted
never replaces an earlier file, and a set of files (a study's CSV, PNG and RRD) is replaced
together, after all of them are complete.

Renamed files get the mode an ordinary ``open()`` would give them (``0o666`` less the umask),
not the ``0o600`` of a temporary file.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from .signals import check_interrupted, signals_held


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable_folder(path: str | Path, what: str) -> Path:
    """``path`` if files can be created in it (or, for a folder still to be made, in its nearest
    existing parent), else an ``OSError`` naming ``what``. Nothing is created; the temporary files of
    processes that are gone are removed (:func:`remove_stale_partials`). Called before long work, so
    that it does not fail only at the end."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(f"{what} {folder} is not a folder")
    existing = next(p for p in (folder.absolute(), *folder.absolute().parents) if p.exists())
    if existing == folder.absolute():
        remove_stale_partials(existing)  # at the start of a command: what killed runs left behind
    if not existing.is_dir():  # a file where a folder should be: one clear message
        raise NotADirectoryError(f"{what} {folder}: {existing} is a file, not a folder")
    try:
        with signals_held():  # (a Ctrl-C between the two would leave the probe)
            fd, probe = tempfile.mkstemp(prefix=".trackviz-probe.", dir=existing)
            os.close(fd)
            os.unlink(probe)
    except OSError as err:
        raise OSError(f"{what} {folder}: cannot write there ({err.strerror or err})") from None
    return folder


PID_MARK = "-pid."  #: a temporary name is ``.<stem>.<pid>-pid.<random>.partial<suffix>``


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def partial_owner(path: Path) -> int | None:
    """The process id in a temporary name of :class:`Pending` (None for any other name)."""
    name = path.name
    if not (name.startswith(".") and ".partial" in name and PID_MARK in name):
        return None
    head = name[: name.index(PID_MARK)]
    pid = head.rsplit(".", 1)[-1]
    return int(pid) if pid.isdigit() else None


def remove_stale_partials(folder: str | Path) -> list[Path]:
    """Remove the temporary files in ``folder`` whose writing process is gone (killed by SIGKILL, a
    power cut, a second Ctrl-C at a bad moment); a live process's files are left alone. Returns them."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        pid = partial_owner(Path(e.path))
        if pid is not None and pid != os.getpid() and not _alive(pid):
            try:
                os.unlink(e.path)
                removed.append(Path(e.path))
            except OSError:
                pass
    return removed


@dataclass
class Pending:
    """A file being written: ``tmp`` now, ``path`` once :meth:`commit` succeeds."""

    path: Path
    tmp: Path
    existed: bool = False  #: ``path`` existed when it was replaced (set by :meth:`commit`)
    done: bool = False

    @classmethod
    def create(cls, path: str | Path, into: list[Pending] | None = None) -> Pending:
        """A new temporary file for ``path``, appended to ``into`` (the caller's files, discarded on an error)
        with the stop signals held: a Ctrl-C between the file's creation and its record would leave it behind."""
        path = Path(path)
        check_writable_folder(path.parent, "output folder")
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_partials(path.parent)
        with signals_held():
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.{os.getpid()}{PID_MARK}",
                                       suffix=f".partial{path.suffix}", dir=path.parent)
            os.close(fd)
            pending = cls(path, Path(tmp))
            if into is not None:
                into.append(pending)
        return pending

    def prepare(self) -> None:
        """Give the complete temporary file its final mode and push its data to the disk (before
        the name: a crash right after the rename finds a whole file)."""
        os.chmod(self.tmp, 0o666 & ~_umask())
        with open(self.tmp, "rb+") as fh:
            os.fsync(fh.fileno())

    def commit(self, path: Path | None = None, prepared: bool = False) -> Path:
        """Rename the complete temporary file to ``path`` (default: its final name)."""
        target = self.path if path is None else path
        if not prepared:
            self.prepare()
        self.existed = target.exists()
        os.replace(self.tmp, target)
        self.path, self.done = target, True
        return target

    def discard(self) -> None:
        if not self.done:
            self.tmp.unlink(missing_ok=True)
            self.done = True


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Pending]:
    """``with atomic_path(p) as f: write(f.tmp)`` replaces ``p`` only if the block completes;
    ``f.existed`` then says whether an earlier file was replaced."""
    files: list[Pending] = []
    try:
        pending = Pending.create(path, into=files)
        yield pending
    except BaseException:
        discard_all(files)
        raise
    pending.commit()


def write_atomic(path: str | Path, write: Callable[[Path], object]) -> Path:
    """``write(tmp)`` under a temporary name, then put in place as ``path`` (:func:`atomic_path`)."""
    with atomic_path(path) as f:
        write(f.tmp)
    return f.path




def commit_all(files: Sequence[Pending]) -> None:
    """Rename every (complete) temporary file into place: all data on the disk first, then the
    renames one after the other with the stop signals held, so a signal leaves the earlier set or
    the new one, never a mix (only SIGKILL or a power cut between two renames can)."""
    for f in files:
        f.prepare()
    with signals_held():
        check_interrupted()  # a signal whose KeyboardInterrupt was swallowed: keep the earlier set
        for f in files:
            f.commit(prepared=True)


def discard_all(files: Sequence[Pending]) -> None:
    for f in files:
        f.discard()


class OutputSet:
    """Files replaced together: ``with OutputSet() as s: write(s.add(path).tmp); ...`` puts every
    file in place at the end of the block (:func:`commit_all`), and none if the block fails or is
    interrupted (the earlier set stays as it was). :meth:`adopt` takes a file created elsewhere
    (a deferred recording's :class:`Pending`)."""

    def __init__(self) -> None:
        self.files: list[Pending] = []

    def add(self, path: str | Path) -> Pending:
        return Pending.create(path, into=self.files)

    def adopt(self, pending: Pending) -> Pending:
        self.files.append(pending)
        return pending

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is not None:
            discard_all(self.files)
            return
        try:
            commit_all(self.files)
        except BaseException:
            discard_all(self.files)
            raise


def free_name(path: Path, tag: str) -> Path:
    """``<stem>.<tag><suffix>`` next to ``path``, numbered if that exists too: where a run that did
    not finish is kept when ``path`` already holds an earlier file."""
    candidate = path.with_name(f"{path.stem}.{tag}{path.suffix}")
    k = 1
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.stem}.{tag}-{k}{path.suffix}")
    return candidate
