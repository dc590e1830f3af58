"""One writer per output, and replacements that never leave a half-written or missing file.

Every output a command writes (a dataset, a route library, a recording, a report, a model, a tool
config) is written under an :class:`OutputLock` and replaced by writing a new file beside it and
renaming it over the old one (:func:`atomic_write`), so a reader sees the old file or the new one,
never a mix, and a process killed mid-write leaves the old file in place.

The lock is ``fcntl.flock`` on ``<output>.lock`` beside the output. The kernel releases it when its
holder exits, however it exits (SIGKILL included), so a lock file left by a dead process never blocks
anyone: the next writer takes the lock and rewrites the file's contents. While a lock is held the file
names its holder (pid, command, start time), and a second writer is refused with a message naming that
pid. Locks are advisory: they keep our own commands apart, not other programs.
"""
from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

LOCK_SUFFIX = ".lock"


class OutputLocked(FileExistsError):
    """Another live process holds the output's lock. ``holder``: what its lock file says (pid, command,
    started), empty when it could not be read."""

    def __init__(self, message: str, path: Path, holder: dict):
        super().__init__(message)
        self.path, self.holder = path, holder


def lock_path(output: str | os.PathLike) -> Path:
    """The lock file of an output: ``<output>.lock`` in the same folder."""
    p = Path(output)
    return p.with_name(p.name + LOCK_SUFFIX)


def read_holder(output: str | os.PathLike) -> dict:
    """What the output's lock file says about its (last) holder; {} if there is none or it is unreadable.
    Whether that holder still holds the lock is :func:`is_locked`'s question."""
    try:
        return json.loads(lock_path(output).read_text() or "{}")
    except (OSError, ValueError):
        return {}


def is_locked(output: str | os.PathLike) -> bool:
    """Whether a live process holds the output's lock now."""
    try:
        fd = os.open(lock_path(output), os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    except BlockingIOError:
        return True
    finally:
        os.close(fd)


class OutputLock:
    """An exclusive advisory lock on one output (``with OutputLock(path, "dataset"):``).

    ``what`` names the output in the refusal (``dataset``, ``route library``, ``recording``, ``report``).
    Acquiring never waits: a held lock raises :class:`OutputLocked` at once, naming the holder's pid.
    Re-entrant within one object (``acquire`` twice is one lock); two objects, even in one process,
    exclude each other. The lock file is removed on release."""

    def __init__(self, output: str | os.PathLike, what: str = "output"):
        self.output = Path(output)
        self.path = lock_path(self.output)
        self.what = what
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> "OutputLock":
        if self._fd is not None:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise self._refusal() from None
            # The holder before us may have removed the file between our open and our flock: then we
            # hold a lock on a file nobody else can find. Take the lock on the current file instead.
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        info = {"pid": os.getpid(), "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])[:300],
                "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(info).encode())
        self._fd = fd
        return self

    def _refusal(self) -> OutputLocked:
        holder = read_holder(self.output)
        who = f"pid {holder['pid']}" if holder.get("pid") else "another process"
        if holder.get("command"):
            who += f" ({holder['command']}"
            who += f", since {holder['started']})" if holder.get("started") else ")"
        return OutputLocked(f"{self.output} is being written by {who}; wait for it to finish or write "
                            f"elsewhere (the {self.what} has one writer at a time)", self.output, holder)

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.unlink(self.path)   # while still holding it: a waiting opener then re-checks the inode
        except FileNotFoundError:
            pass
        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def __del__(self):
        if self._fd is not None:
            try:
                self.release()
            except OSError:
                pass


def temporary_sibling(path: str | os.PathLike) -> Path:
    """A fresh name beside ``path`` for writing its replacement (same folder, so the rename is atomic;
    the pid and a counter keep concurrent writers' temporaries apart). Keeps the final suffix, since
    some writers (numpy, matplotlib) choose the format from it."""
    p = Path(path)
    temporary_sibling.counter += 1
    return p.with_name(f".{p.stem}.{os.getpid()}.{temporary_sibling.counter}.tmp{p.suffix}")


temporary_sibling.counter = 0


def atomic_write(path: str | os.PathLike, write: Callable[[Path], object], *, fsync: bool = True) -> Path:
    """Replace ``path`` by what ``write(tmp)`` writes to a temporary sibling, renamed over ``path`` only
    once ``write`` returned: a crash or an exception leaves the old file untouched (and no temporary)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_sibling(path)
    try:
        write(tmp)
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise
    return path


def json_default(x):
    """``json.dumps``'s ``default`` for every output (reports, recordings' events): numpy scalars and
    arrays as Python numbers and lists, sets as lists, anything else as its ``str``."""
    np = sys.modules.get("numpy")   # not imported: nothing here is a numpy object
    if np is not None:
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
    if isinstance(x, (set, frozenset)):
        return list(x)
    return str(x)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """:func:`atomic_write` of a text file (UTF-8)."""
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


@contextmanager
def locked(output: str | os.PathLike, what: str = "output"):
    """``with locked(path, "report"):`` — :class:`OutputLock` as a plain context manager."""
    lock = OutputLock(output, what).acquire()
    try:
        yield lock
    finally:
        lock.release()


def write_failure_note(folder: str | os.PathLike, title: str, lines: list[str], name: str = "FAILED.md") -> Path:
    """``<folder>/FAILED.md`` (atomically): what failed, written beside a previous good output instead of
    over it. A later success should remove it (:func:`clear_failure_note`)."""
    body = [f"# {title}", "", f"Written {time.strftime('%Y-%m-%d %H:%M:%S')} by pid {os.getpid()}; "
            "the files beside this note are from the last run that succeeded (if any).", ""]
    body += [f"- {ln}" for ln in lines]
    return atomic_write_text(Path(folder) / name, "\n".join(body) + "\n")


def clear_failure_note(folder: str | os.PathLike, name: str = "FAILED.md") -> None:
    try:
        (Path(folder) / name).unlink()
    except FileNotFoundError:
        pass
    except OSError as e:   # pragma: no cover - a read-only folder: the note stays, which is safe
        if e.errno not in (errno.EROFS, errno.EACCES):
            raise
