"""One writer per output (advisory locks beside the output) and write-new-then-rename replacement."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from maniskill_tooluse.datasets.files import (OutputLock, OutputLocked, atomic_write, atomic_write_text, is_locked,
                                              lock_path, write_failure_note)

ROOT = Path(__file__).resolve().parents[2]
HOLD = """
import sys, time
from maniskill_tooluse.datasets.files import OutputLock
lock = OutputLock(sys.argv[1], "dataset").acquire()
print("held", flush=True)
time.sleep(600)
"""


def _holder(target: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(target)], stdout=subprocess.PIPE, text=True, env=env)
    assert p.stdout.readline().strip() == "held"
    return p


def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path):
    out = tmp_path / "mee.parquet"
    p = _holder(out)
    try:
        assert is_locked(out)
        with pytest.raises(OutputLocked) as e:
            OutputLock(out, "dataset").acquire()
        assert f"pid {p.pid}" in str(e.value) and str(out) in str(e.value) and "dataset" in str(e.value)
        assert e.value.holder["pid"] == p.pid
        assert isinstance(e.value, FileExistsError)   # a user error: exit 2 in every command
    finally:
        p.kill()
        p.wait()


def test_a_killed_holders_lock_does_not_block(tmp_path):
    """SIGKILL leaves the lock file behind, with the dead pid in it; the kernel has dropped the lock."""
    out = tmp_path / "routes.npz"
    p = _holder(out)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert lock_path(out).exists() and json.loads(lock_path(out).read_text())["pid"] == p.pid
    assert not is_locked(out)
    with OutputLock(out, "route library") as lock:
        assert lock.held and json.loads(lock_path(out).read_text())["pid"] == os.getpid()
    assert not lock_path(out).exists()   # released: nothing left beside the output


def test_two_locks_in_one_process_exclude_each_other_and_release_reopens(tmp_path):
    out = tmp_path / "a.rrd"
    first = OutputLock(out, "recording").acquire()
    assert first.acquire() is first          # re-entrant on the same object
    with pytest.raises(OutputLocked, match=f"pid {os.getpid()}"):
        OutputLock(out, "recording").acquire()
    first.release()
    with OutputLock(out, "recording"):
        pass


def test_a_lock_file_removed_under_a_late_opener_is_not_trusted(tmp_path, monkeypatch):
    """The holder removes its lock file as it releases; an opener that opened the old file just before
    must take the lock on the file that exists, not on the removed one (else two writers hold 'the' lock)."""
    out = tmp_path / "x.parquet"
    a = OutputLock(out).acquire()
    real_open = os.open
    calls = []

    def open_then_release(path, flags, mode=0o777):
        fd = real_open(path, flags, mode)
        if not calls and Path(path) == lock_path(out):
            calls.append(1)
            a.release()                      # the holder lets go between our open and our flock
        return fd

    monkeypatch.setattr(os, "open", open_then_release)
    b = OutputLock(out).acquire()
    monkeypatch.setattr(os, "open", real_open)
    assert os.stat(lock_path(out)).st_ino == os.fstat(b._fd).st_ino
    with pytest.raises(OutputLocked):
        OutputLock(out).acquire()
    b.release()


def test_atomic_write_leaves_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "README.md"
    target.write_text("old report\n")
    inode = target.stat().st_ino

    def half(tmp):
        Path(tmp).write_text("half a new rep")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, half)
    assert target.read_text() == "old report\n" and target.stat().st_ino == inode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md"]   # no temporary left
    atomic_write_text(target, "new report\n")
    assert target.read_text() == "new report\n" and target.stat().st_ino != inode


def test_a_failure_note_goes_beside_the_previous_report(tmp_path):
    (tmp_path / "README.md").write_text("good report\n")
    note = write_failure_note(tmp_path, "tooluse-eval FishScooping failed", ["mee: planning failed: no keyframe"])
    assert note.name == "FAILED.md" and "planning failed" in note.read_text()
    assert (tmp_path / "README.md").read_text() == "good report\n"


def test_the_holders_message_survives_a_half_written_lock_file(tmp_path):
    """A holder killed between creating its lock file and writing it: the next writer is not blocked and
    a refusal while such a file is held still reads as one sentence."""
    out = tmp_path / "m.pt"
    lock_path(out).write_text("")
    with OutputLock(out, "model"):
        assert json.loads(lock_path(out).read_text())["pid"] == os.getpid()
    t0 = time.perf_counter()
    assert not is_locked(out) and time.perf_counter() - t0 < 1.0
