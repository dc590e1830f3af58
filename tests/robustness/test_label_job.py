"""The labelling job: reproducible rows, nothing lost or duplicated by Ctrl-C or a killed worker."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from maniskill_tooluse.robustness.cli import main as label_main
from maniskill_tooluse.datasets.labels import read_dataset
from maniskill_tooluse.robustness.labels.dataset import LabelJob

TINY = (Path(__file__).resolve().parents[1] / "data" / "tiny_labels.yaml").read_text()
# N: enough rows that the interrupts land mid-run: with 200 (~3 s of labelling after the first save),
# a test process starved by other jobs on the 2 cores once sent its SIGINT after every row was done.
TASK, TOOL, N = "TapePulling", "umbrella", 400


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "labels.yaml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def reference(tiny_config, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    job = LabelJob(TASK, TOOL, "mee", N, seed=3, workers=2, out=out, label_config=tiny_config, progress=False)
    table, meta = read_dataset(job.run())
    return table, meta


def rows_without_timing(table):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in table.to_pylist()]


def test_dataset_rows_and_provenance(reference):
    table, meta = reference
    assert table.num_rows == N
    assert table.column("index").to_pylist() == list(range(N))
    for col in ("tool_x", "tool_y", "tool_yaw", "obj_x", "obj_y", "obj_yaw", "caged", "value", "seconds", "evals"):
        assert col in table.column_names
    assert meta["seed"] == 3 and meta["metric"] == "mee" and meta["budget"]["max_evals"] == 40000
    assert {"task", "tool", "object", "labels"} <= set(meta["configs"])
    assert meta["code_version"]


def _default_sigint():
    # As started from a terminal: a test run launched in the background of a non-interactive shell
    # (`make test &`) has SIGINT ignored, the labeller inherits that, and Ctrl-C never reaches it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(args, **kw):
    return subprocess.Popen([sys.executable, "-m", "maniskill_tooluse.robustness.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint, **kw)


def _wait_rows(path: Path, at_least: int, proc, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists():
            try:
                if pq.read_metadata(path).num_rows >= at_least:
                    return
            except Exception:  # a rename may be in progress
                pass
        if proc.poll() is not None:
            raise AssertionError(f"labeller ended early: {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError("no rows saved in time")


def _args(out, cfg, *extra):
    return ["--task", TASK, "--tool", TOOL, "--metric", "mee", "--n", str(N), "--workers", "2", "--seed", "3",
            "--out", str(out), "--label-config", str(cfg), "--no-progress", "--save-every", "0.1", *extra]


def test_sigint_then_resume_reproduces_the_rows(reference, tiny_config, tmp_path):
    path = tmp_path / TASK / TOOL / "mee.parquet"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = _cli(_args(tmp_path, tiny_config), env=env)
    _wait_rows(path, 1, proc)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    saved = pq.read_table(path).num_rows
    assert 1 <= saved < N
    assert label_main(_args(tmp_path, tiny_config, "--resume")) == 0
    table, _ = read_dataset(path)
    assert rows_without_timing(table) == rows_without_timing(reference[0])


def _labeller_with_workers(path: Path, cfg, out):
    """A labeller started in the background once it has saved a row, and its pool's worker pids."""
    proc = _cli(_args(out, cfg, "--overwrite"))
    _wait_rows(path, 1, proc)
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    workers = [int(c) for c in children
               if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text(errors="ignore").replace("\0", " ")]
    assert workers, "no worker processes found"
    return proc, workers


def test_killed_worker_loses_and_duplicates_nothing(reference, tiny_config, tmp_path):
    path = tmp_path / TASK / TOOL / "mee.parquet"
    proc, workers = _labeller_with_workers(path, tiny_config, tmp_path)
    assert pq.read_metadata(path).num_rows < N  # the kill lands mid-run
    os.kill(workers[0], signal.SIGKILL)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "a worker died" in err
    table, _ = read_dataset(path)
    assert table.num_rows == N
    assert len(set(table.column("index").to_pylist())) == N
    assert rows_without_timing(table) == rows_without_timing(reference[0])


def test_workers_end_when_the_labeller_is_killed(tiny_config, tmp_path):
    """SIGKILL of the labeller itself (no chance to shut its pool down): its workers must not go on
    labelling for nobody."""
    path = tmp_path / TASK / TOOL / "mee.parquet"
    proc, workers = _labeller_with_workers(path, tiny_config, tmp_path)
    proc.kill()
    proc.communicate(timeout=30)
    t0 = time.time()
    while time.time() - t0 < 10 and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.1)
    alive = [w for w in workers if Path(f"/proc/{w}").exists()]
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive, f"workers {alive} outlived the killed labeller"


def test_bad_arguments_are_clear_errors(tiny_config, tmp_path, capsys):
    assert label_main(["--task", "Juggling", "--tool", "x", "--metric", "mee", "--out", str(tmp_path)]) == 2
    assert "unknown task 'Juggling'; allowed: FishScooping, ScissorsHanging, TapePulling" in capsys.readouterr().err
    assert label_main(["--task", TASK, "--tool", "spoon", "--metric", "mee", "--out", str(tmp_path)]) == 2
    assert "allowed: cloth_hanger, umbrella, mug_tree" in capsys.readouterr().err
    assert label_main(["--task", TASK, "--tool", TOOL, "--metric", "mee", "--n", "0", "--out", str(tmp_path)]) == 2
    assert "--n must be at least 1" in capsys.readouterr().err
    # A start in collision: the roll's centre on the umbrella's shaft.
    code = label_main(["--task", TASK, "--tool", TOOL, "--metric", "mee", "--at", "0.30,0.0,0.0",
                       "--tool-at", "0.55,0.0,0.0", "--label-config", str(tiny_config)])
    assert code == 2
    assert "in collision" in capsys.readouterr().err


def test_task_overrides_reach_search_and_walks_and_bad_keys_are_named(tmp_path):
    from maniskill_tooluse.config import ConfigError
    from maniskill_tooluse.robustness.labels.dataset import load_label_config

    p = tmp_path / "labels.yaml"
    p.write_text(TINY.replace("tasks: {}", "tasks: {FishScooping: {resolution: 4 mm, walk: {batches: 3}, "
                                           "descent: {fails: 3, split: true}, restarts: 2}}"))
    fish, tape = load_label_config("FishScooping", p), load_label_config("TapePulling", p)
    assert (fish.search.restarts, tape.search.restarts) == (2, 1)
    assert fish.raw["restarts"] == 2 and "restarts" not in tape.raw
    assert (fish.search.resolution, fish.search.walk.batches, fish.search.walk.walks) == (0.004, 3, 4)
    assert (fish.search.descent.fails, fish.search.descent.sweeps, fish.search.descent.split) == (3, 1, True)
    assert (tape.search.resolution, tape.search.walk.batches) == (0.005, 1)
    assert (tape.search.descent.fails, tape.search.descent.split) == (1, False)
    # An absent optional key is absent from the budget a dataset records (older datasets resume).
    assert "batches" not in tape.raw["walk"] and fish.raw["walk"]["batches"] == 3
    assert "descent" not in tape.raw and fish.raw["descent"] == {"fails": 3, "split": True}
    for bad, word in (("walk: {stride: 2}", "stride"), ("depth: 2", "depth"), ("descent: {tries: 2}", "tries"),
                      ("descent: {fails: 0}", "fails"), ("restarts: 0", "restarts")):
        p.write_text(TINY.replace("tasks: {}", "tasks: {FishScooping: {" + bad + "}}"))
        with pytest.raises(ConfigError, match=word):
            load_label_config("FishScooping", p)


def test_focus_draws_its_share_of_starts_in_its_box_and_bad_boxes_are_named(tmp_path):
    """``focus``: a fraction of the starts drawn in a sub-box of the task's bounds, the rest as before;
    checked against the box itself and a binomial bound on the share, and the rows say which they are."""
    from maniskill_tooluse.config import ConfigError
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.robustness.labels.dataset import label_row, load_label_config, sample_start
    from maniskill_tooluse.robustness.problem import EscapeProblem
    from maniskill_tooluse.tasks.spec import load_task

    p = tmp_path / "labels.yaml"
    p.write_text(TINY.replace("tasks: {}", "tasks: {TapePulling: {focus: {fraction: 0.3, tool: {x: [0.40, 0.50], "
                                           "yaw: [0 deg, 10 deg]}, object: {y: [-1 cm, 1 cm]}}}}"))
    cfg, plain = load_label_config("TapePulling", p), load_label_config("TapePulling")
    assert plain.focus is None and "focus" not in plain.raw
    assert cfg.raw["focus"]["tool"]["x"] == [0.40, 0.50] and cfg.focus[0].fraction == 0.3
    spec = load_task("TapePulling")
    pr = EscapeProblem(spec, load_object(spec.object), load_tool("umbrella"))
    n, inside, flags = 400, [], []
    for i in range(n):
        tool, state, focused = sample_start(pr, np.random.default_rng([5, i]), cfg.max_draws, cfg.focus)
        in_box = 0.40 <= tool[0] <= 0.50 and 0 <= tool[2] <= np.radians(10)
        if focused:
            # the object's offset from the tool's work frame (planar): y within ±1 cm
            w = pr.work_pose
            yaw = np.arctan2(w[1, 0], w[0, 0])
            dy = -np.sin(yaw) * (state[0] - w[0, 3]) + np.cos(yaw) * (state[1] - w[1, 3])
            assert in_box and abs(dy) <= 0.01 + 1e-9
        inside.append(in_box)
        flags.append(focused)
    share = np.mean(flags)
    assert abs(share - 0.3) < 3 * np.sqrt(0.3 * 0.7 / n)
    # Uniform draws land in the box only by chance: (0.1 / 0.7) * (10 / 120) of them.
    assert np.mean(np.array(inside)[~np.array(flags)]) < 0.05
    row = label_row(pr, cfg, "pcc", 5, 0)
    assert row["focused"] == flags[0]
    assert "focused" not in label_row(pr, plain, "pcc", 5, 0)
    for bad, word in (("{fraction: 0}", "fraction"), ("{fraction: 0.5, tool: {z: [0, 1]}}", "z"),
                      ("{fraction: 0.5, tool: {x: [0.1, 0.5]}}", "inside the task's bounds"),
                      ("{fraction: 0.5, object: {yaw: [1 deg, 0 deg]}}", "low > high"),
                      ("{fraction: 0.5, robot: {}}", "robot")):
        p.write_text(TINY.replace("tasks: {}", "tasks: {TapePulling: {focus: " + bad + "}}"))
        with pytest.raises(ConfigError, match=word):
            load_label_config("TapePulling", p)


def test_settled_starts_rest_on_the_tool_below_their_draw_whatever_came_before(tmp_path):
    """``settle``: starts dropped onto the shovel (tilted back 8-12°) in the simulator and labelled where
    they rest. Each rest state is clear of the tool but touching it (FCL, not the checker the settler
    used) and lower in energy than the drawn state (the fall loses energy); a row is the same whichever
    rows its settler dropped before (PhysX keeps contact caches between simulations). Planar objects
    have nothing to fall from, and bad settings are named."""
    from maniskill_tooluse.config import ConfigError
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.robustness.labels.dataset import label_row, load_label_config, sample_start
    from maniskill_tooluse.robustness.collision.fcl_checker import FclCollisionChecker
    from maniskill_tooluse.robustness.problem import EscapeProblem
    from maniskill_tooluse.robustness.labels.settling import Settler
    from maniskill_tooluse.tasks.spec import load_task

    p = tmp_path / "labels.yaml"
    p.write_text(TINY.replace("tasks: {}", "tasks: {FishScooping: {focus: {fraction: 1, tool: {pitch: [-12 deg, -8 deg]}}, "
                                           "settle: {fraction: 1, drop: 1 cm, duration: 1.5 s}}}"))
    cfg = load_label_config("FishScooping", p)
    assert cfg.raw["settle"] == {"fraction": 1.0, "drop": 0.01, "duration": 1.5}
    assert load_label_config("TapePulling", p).settle is None
    spec = load_task("FishScooping")
    pr = EscapeProblem(spec, load_object(spec.object), load_tool("shovel"))
    fcl = FclCollisionChecker(pr.obj, pr.tool)
    settler = Settler(pr, cfg.settle)

    def links(s):
        return pr.obj.fk(pr.space.root_poses(s), pr.space.joints(s))

    for i in range(3):
        tool, drawn, _ = sample_start(pr, np.random.default_rng([3, i]), cfg.max_draws, cfg.focus)
        start, settled = settler.drop(tool, drawn)
        assert settled
        both = np.stack([drawn, start])
        lp = links(both)
        e = pr.energy_field(lp, pr.space.joints(both))
        assert e[1] < e[0]
        assert not fcl.collides(lp[1:], pr.tool_pose)[0]
        assert fcl.collides(lp[1:], pr.tool_pose, margin=3e-3)[0]       # resting on it, not in the air
        assert not pr.escaped(start[None])[0]
    rows = [label_row(pr, cfg, "pcc", 3, i, settler) for i in (0, 1)]
    fresh = Settler(pr, cfg.settle)
    again = [label_row(pr, cfg, "pcc", 3, i, fresh) for i in (1, 0)][::-1]
    for a, b in zip(rows, again):
        assert a["settled"] and {k for k in a if k != "seconds" and repr(a[k]) != repr(b[k])} == set()   # NaN too
    for task, bad, word in (("TapePulling", "{fraction: 0.5, drop: 1 cm, duration: 1 s}", "planar"),
                            ("FishScooping", "{fraction: 0, drop: 1 cm, duration: 1 s}", "fraction"),
                            ("FishScooping", "{fraction: 0.5, drop: 1 cm}", "duration"),
                            ("FishScooping", "{fraction: 0.5, drop: 1 cm, duration: 1 s, height: 2}", "height")):
        p.write_text(TINY.replace("tasks: {}", "tasks: {" + task + ": {settle: " + bad + "}}"))
        with pytest.raises(ConfigError, match=word):
            load_label_config(task, p)


def test_label_summary_gives_the_held_share_of_each_kind_of_draw(tmp_path):
    """``tooluse-label --summary`` on a hand-made shovel dataset of 8 rows: one held row among the 2
    uniform ones as drawn, none among the 2 uniform settled, 2 of 2 focused settled, 0 of 2 focused as
    drawn, so the line must read 50 % / 0 % / 0 % / 100 % of 2 rows each."""
    from maniskill_tooluse.datasets.labels import dataset_path, write_dataset
    from maniskill_tooluse.robustness.labels.summary import write_summary

    kinds = [(False, False, 0.03), (False, False, 0.0), (False, True, 0.0), (False, True, 0.0),
             (True, False, 0.0), (True, False, 0.0), (True, True, 0.02), (True, True, 0.05)]
    rows = {i: {"index": i, "focused": f, "settled": s, "caged": False, "value": v, "seconds": 0.1}
            for i, (f, s, v) in enumerate(kinds)}
    write_dataset(dataset_path("FishScooping", "shovel", "mee", tmp_path), rows,
          {"code_version": "test", "budget": {"focus": {"fraction": 0.5, "tool": {"pitch": [-0.2, -0.1]}, "object": {}}}})
    text = write_summary(tmp_path).read_text()
    line = next(x for x in text.splitlines() if x.startswith("- FishScooping / shovel / MEE"))
    assert "50% of the rows drawn in the focus box (tool pitch in [-0.2, -0.1]" in line and "50% settled" in line
    for share, kind in (("50.00%", "uniform, as drawn"), ("0.00%", "uniform, settled"),
                        ("0.00%", "focused, as drawn"), ("100.00%", "focused, settled")):
        assert f"{share} of the 2 {kind}" in line


def _children(pid: int) -> list[int]:
    return [int(c) for c in subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()]


def _wait(cond, proc, what, timeout=120):
    t0 = time.time()
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"labeller ended before {what}: {proc.communicate()}")
        if time.time() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def _holder_pid(path: Path):
    try:
        import json

        return json.loads(Path(str(path) + ".lock").read_text()).get("pid")
    except (OSError, ValueError):
        return None


def test_a_second_labeller_of_one_dataset_is_refused_and_the_first_loses_nothing(reference, tiny_config, tmp_path):
    """Issue 23, item 3: two jobs with different seeds on one output used to both exit 0, the file ending
    with one job's rows. Now the second is refused (naming the first's pid) and the first's rows are
    exactly an uninterrupted run's."""
    n = 60
    path = tmp_path / TASK / TOOL / "mee.parquet"
    first = _cli(["--task", TASK, "--tool", TOOL, "--metric", "mee", "--n", str(n), "--workers", "2", "--seed", "3",
                  "--out", str(tmp_path), "--label-config", str(tiny_config), "--no-progress", "--save-every", "0.1"])
    _wait_rows(path, 1, first)
    os.kill(first.pid, signal.SIGSTOP)      # hold the first job mid-run, its lock held, while the second tries
    try:
        before = path.stat()
        for extra in (["--seed", "4", "--overwrite"], ["--seed", "3", "--resume"]):
            second = subprocess.run([sys.executable, "-m", "maniskill_tooluse.robustness.cli", "--task", TASK, "--tool",
                                     TOOL, "--metric", "mee", "--n", str(n), "--out", str(tmp_path), "--label-config",
                                     str(tiny_config), "--no-progress", *extra],
                                    capture_output=True, text=True, timeout=120)
            assert second.returncode == 2, second.stderr
            assert f"pid {first.pid}" in second.stderr and "Traceback" not in second.stderr
            assert (path.stat().st_ino, path.stat().st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    finally:
        os.kill(first.pid, signal.SIGCONT)
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    table, meta = read_dataset(path)
    assert meta["seed"] == 3
    assert rows_without_timing(table) == rows_without_timing(reference[0])[:n]
    assert not Path(str(path) + ".lock").exists()


def test_a_kill_during_overwrite_keeps_the_old_rows_until_new_ones_replace_them(reference, tiny_config, tmp_path):
    """Issue 23, item 2: killed a few seconds into `--overwrite`, the folder used to be empty. Killed
    before its first save, the old dataset is there, row for row; killed after, the file holds the new
    job's rows, whole."""
    import shutil

    path = tmp_path / TASK / TOOL / "mee.parquet"
    path.parent.mkdir(parents=True)
    src = tmp_path / "reference.parquet"
    from maniskill_tooluse.datasets.labels import write_dataset

    write_dataset(src, {r["index"]: r for r in reference[0].to_pylist()}, reference[1])
    shutil.copy(src, path)
    old = rows_without_timing(read_dataset(path)[0])

    def start(save_every):
        return _cli(["--task", TASK, "--tool", TOOL, "--metric", "mee", "--n", str(N), "--workers", "2", "--seed", "5",
                     "--out", str(tmp_path), "--label-config", str(tiny_config), "--no-progress", "--overwrite",
                     "--save-every", save_every])

    # Before any new row is saved: the workers are labelling, the old file must be whole.
    job = start("60")
    _wait(lambda: _holder_pid(path) == job.pid and len(_children(job.pid)) >= 2, job, "the workers")
    time.sleep(1.0)
    job.kill()
    job.communicate(timeout=30)
    table, meta = read_dataset(path)
    assert meta["seed"] == 3 and rows_without_timing(table) == old

    # After the first new rows are saved: the file is the new job's, readable, never a mix.
    job = start("0.1")

    def new_rows_saved():
        try:
            return pq.read_metadata(path).num_rows > 0 and read_dataset(path)[1]["seed"] == 5
        except Exception:   # noqa: BLE001 — a rename in progress
            return False

    _wait(new_rows_saved, job, "the first new rows")
    job.kill()
    job.communicate(timeout=30)
    table, meta = read_dataset(path)
    assert meta["seed"] == 5 and 1 <= table.num_rows < N
    assert set(table.column("index").to_pylist()) <= set(range(N))


def test_a_tool_with_no_room_for_the_object_is_drawn_again(monkeypatch):
    """Around some tool configurations no object fits (a fish slice's blade drawn against the block, the
    object's offsets reaching into it): the start draws another tool in the same box instead of failing
    the whole job, and gives up, naming how many tools it tried, only when none has room. (Rows whose
    first tool has room draw as before: bench/shipped_rows.py relabels shipped rows identically.)"""
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.robustness.labels.dataset import TOOL_ATTEMPTS, load_label_config, sample_start
    from maniskill_tooluse.robustness.problem import EscapeProblem
    from maniskill_tooluse.tasks.spec import load_task

    spec = load_task("TapePulling")
    pr = EscapeProblem(spec, load_object(spec.object), load_tool("umbrella"))
    cfg = load_label_config("TapePulling")
    tool0, _, _ = sample_start(pr, np.random.default_rng([7, 0]), cfg.max_draws)
    collides, set_tool, now, blocked = pr.collides, pr.set_tool, [None], []

    def no_room_around_the_first_tool(states):
        if np.array_equal(now[0], tool0):
            blocked.append(1)
            return np.ones(len(states), bool)
        return collides(states)

    monkeypatch.setattr(pr, "set_tool", lambda t: (now.__setitem__(0, np.array(t)), set_tool(t))[1])
    monkeypatch.setattr(pr, "collides", no_room_around_the_first_tool)
    tool1, start1, _ = sample_start(pr, np.random.default_rng([7, 0]), cfg.max_draws)
    assert blocked and not np.array_equal(tool1, tool0) and not collides(start1[None])[0]
    monkeypatch.setattr(pr, "collides", lambda states: np.ones(len(states), bool))
    with pytest.raises(RuntimeError, match=f"and {TOOL_ATTEMPTS - 1} other tool configurations"):
        sample_start(pr, np.random.default_rng([7, 0]), 256)
