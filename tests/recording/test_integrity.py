"""A recording is checked before any verdict: its last message must be rerun's end-of-stream message and
its length must end exactly at the footer after it (issue 23, item 7: a file with its last bytes cut
off was reported "closed cleanly, SUCCESS"). And one run id is one writer."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from maniskill_tooluse.datasets.files import OutputLocked
from maniskill_tooluse.recording import Recorder, analyse, format_report, read_recording
from maniskill_tooluse.recording.cli import main as replay_main

ROOT = Path(__file__).resolve().parents[2]


def _successful_run(folder: Path, run_id: str = "ok") -> Path:
    with Recorder(run_id, logs_dir=folder) as r:
        r.event("run_started", task="TapePulling", stage="plan")
        r.event("execution_started")
        for s in range(20):
            r.scalar("object/tool_distance", 0.05, s)
        r.event("success", "True", value=True)
    return folder / f"{run_id}.rrd"


def test_a_whole_recording_is_closed_cleanly(tmp_path):
    a = analyse(read_recording(_successful_run(tmp_path)))
    assert a["closed_cleanly"] is True and a["integrity"] == {"ok": True, "problem": None}
    assert a["verdict"] == "success" and a["first_failure"] is None


@pytest.mark.parametrize("cut", [1, 4, 12, 20, 31, 32, 33, 60])
def test_a_recording_with_its_last_bytes_cut_off_is_never_a_clean_success(tmp_path, cut):
    whole = _successful_run(tmp_path).read_bytes()
    damaged = tmp_path / "cut.rrd"
    damaged.write_bytes(whole[:-cut])
    rec = read_recording(damaged)
    a = analyse(rec)
    assert rec.closed_cleanly is False
    assert a["verdict"] != "success" and not a["integrity"]["ok"]
    assert a["problems"][0] == a["integrity"]["problem"]
    text = format_report(a)
    assert ", closed cleanly)" not in text and "verdict: SUCCESS" not in text
    # What the file still holds is reported: here every event survived a cut into the footer.
    if cut <= 32:
        assert a["verdict"] == "truncated" and "footer" in a["integrity"]["problem"]
        assert a["success"]["value"] is True


def test_bytes_after_the_footer_are_damage_too(tmp_path):
    path = _successful_run(tmp_path)
    with open(path, "ab") as f:
        f.write(b"\x00" * 100)
    a = analyse(read_recording(path))
    assert a["verdict"] == "truncated" and "follow the footer" in a["integrity"]["problem"]


def test_replay_of_a_cut_file_prints_its_damage_and_exits_0(tmp_path, capsys):
    whole = _successful_run(tmp_path).read_bytes()
    (tmp_path / "cut.rrd").write_bytes(whole[:-10])
    assert replay_main([str(tmp_path / "cut.rrd")]) == 0
    out = capsys.readouterr().out
    assert "verdict: TRUNCATED" in out and "NOT closed cleanly" in out and "footer" in out


def test_two_recorders_of_one_run_id_the_second_is_refused(tmp_path):
    first = Recorder("same", logs_dir=tmp_path)
    first.event("run_started", task="ScissorsHanging", stage="plan")
    with pytest.raises(OutputLocked, match=f"pid {os.getpid()}"):
        Recorder("same", logs_dir=tmp_path)
    first.event("success", value=True)
    first.close()
    a = analyse(read_recording(tmp_path / "same.rrd"))
    assert a["verdict"] == "success" and a["integrity"]["ok"]
    # A finished recording of that id: replaced by default (the evaluation's fixed names), refused on request.
    with pytest.raises(FileExistsError, match="already has a recording"):
        Recorder("same", logs_dir=tmp_path, replace=False)
    assert analyse(read_recording(tmp_path / "same.rrd"))["verdict"] == "success"
    with Recorder("same", logs_dir=tmp_path) as r:
        r.event("run_started", task="TapePulling", stage="plan")
    assert read_recording(tmp_path / "same.rrd").events_of("run_started")[0].data["task"] == "TapePulling"


def test_a_run_id_is_checked_before_any_work(tmp_path):
    from maniskill_tooluse.recording import check_run_id

    assert check_run_id("fresh", tmp_path) == tmp_path / "fresh.rrd" and not (tmp_path / "fresh.rrd").exists()
    _successful_run(tmp_path, "taken")
    with pytest.raises(FileExistsError, match="already has a recording"):
        check_run_id("taken", tmp_path)
    with pytest.raises(ValueError, match="letters, digits"):
        check_run_id("two words", tmp_path)
    live = Recorder("live", logs_dir=tmp_path)
    with pytest.raises(OutputLocked, match=f"pid {os.getpid()}"):
        check_run_id("live", tmp_path)
    live.close()
    assert not list(tmp_path.glob("*.lock"))


WRITER = """
import sys
from maniskill_tooluse.recording import Recorder
r = Recorder("same", logs_dir=sys.argv[1])
r.event("run_started", task="ScissorsHanging", stage="plan")
r.flush()
print("recording", flush=True)
sys.stdin.read()
for s in range(5):
    r.scalar("object/tool_distance", 0.01, s)
r.event("success", value=True)
r.close()
"""


def test_a_second_process_with_the_same_run_id_is_refused_and_the_first_recording_stays_readable(tmp_path):
    """Issue 23, item 1: two `tooluse-run --run-id same` interleaved their messages into one file that
    neither could read back. The recorder of the second is refused, naming the first's pid."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         text=True, env=env)
    try:
        assert p.stdout.readline().strip() == "recording"
        with pytest.raises(OutputLocked) as e:
            Recorder("same", logs_dir=tmp_path)
        assert f"pid {p.pid}" in str(e.value) and "recording" in str(e.value)
    finally:
        p.stdin.close()
        assert p.wait(timeout=60) == 0
    a = analyse(read_recording(tmp_path / "same.rrd"))
    assert a["integrity"]["ok"] and a["verdict"] == "success" and a["task"] == "ScissorsHanging"
    assert not (tmp_path / "same.rrd.lock").exists()


@pytest.mark.slow
def test_two_tooluse_runs_with_one_run_id(tmp_path):
    """The same through the command: the second run is refused while the first records; the first's
    recording reads back whole. (Minutes: the first run plans and executes.)"""
    import time

    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    argv = [sys.executable, "-m", "maniskill_tooluse.run", "--task", "ScissorsHanging", "--method", "norob",
            "--budget-scale", "0.3", "--workers", "1", "--no-progress", "--run-id", "same", "--logs-dir", str(tmp_path)]
    first = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    lock = tmp_path / "same.rrd.lock"
    t0 = time.time()
    while not lock.exists():
        assert first.poll() is None, first.communicate()
        assert time.time() - t0 < 300
        time.sleep(0.1)
    second = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
    out, err = first.communicate(timeout=900)
    assert second.returncode == 2 and f"pid {first.pid}" in second.stderr and "Traceback" not in second.stderr
    assert first.returncode in (0, 1), err
    a = analyse(read_recording(tmp_path / "same.rrd"))
    assert a["integrity"]["ok"] and a["verdict"] in ("success", "failed")


def test_a_finished_run_id_is_refused_by_tooluse_run_before_planning(tmp_path):
    _successful_run(tmp_path, "taken")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", "maniskill_tooluse.run", "--task", "ScissorsHanging", "--run-id", "taken",
                        "--logs-dir", str(tmp_path), "--no-progress"], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2 and "already has a recording" in p.stderr
