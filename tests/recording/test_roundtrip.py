"""Write recordings with known content and read them back: events, scalars, poses, meshes, forces."""
from __future__ import annotations

import time

import numpy as np
import pytest
from recording_helpers import chain_body, random_poses

from maniskill_tooluse.geometry.pieces import Body, Link, box
from maniskill_tooluse.recording import FORCE_SCALE_M_PER_N, Recorder, read_recording


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_events_round_trip_with_data(tmp_path):
    with Recorder("ev", logs_dir=tmp_path) as r:
        r.event("run_started", task="TapePulling", stage="evaluation", seed=np.int64(3))
        r.event("tool_selected", "umbrella wins", tool="umbrella",
                values={"umbrella": np.float32(0.25), "mug_tree": 0.5}, feasible={"umbrella": True, "mug_tree": False})
        r.event("suction_on", step=12)
        r.event("object_escaped", "roll slipped: off the hook", step=40, level="warning", step_detail=[1, 2])
        r.event("error", "IK failed", step=41, exception="RuntimeError")
    rec = read_recording(tmp_path / "ev.rrd")
    kinds = [e.kind for e in rec.events]
    assert kinds == ["run_started", "tool_selected", "suction_on", "object_escaped", "error", "run_finished"]
    ev = {e.kind: e for e in rec.events}
    assert ev["run_started"].data == {"task": "TapePulling", "stage": "evaluation", "seed": 3}
    assert ev["run_started"].step is None
    assert ev["tool_selected"].message == "umbrella wins"
    assert ev["tool_selected"].data["values"] == {"umbrella": 0.25, "mug_tree": 0.5}
    assert ev["tool_selected"].data["feasible"] == {"umbrella": True, "mug_tree": False}
    assert ev["suction_on"].step == 12 and ev["suction_on"].data == {}
    esc = ev["object_escaped"]
    assert (esc.step, esc.level, esc.message, esc.data) == (40, "WARN", "roll slipped: off the hook", {"step_detail": [1, 2]})
    assert ev["error"].level == "ERROR" and ev["error"].data["exception"] == "RuntimeError"
    # close() adds run_finished, marking the run as failed because an error was logged
    assert ev["run_finished"].data["status"] == "error"
    assert rec.run_id == "ev" and rec.closed_cleanly is True


def test_scalars_round_trip_exactly_on_their_steps(tmp_path, rng):
    steps = np.sort(rng.choice(5000, 300, replace=False))
    vals = rng.normal(size=300)
    with Recorder("sc", logs_dir=tmp_path) as r:
        for s, v in zip(steps, vals):
            r.scalar("robustness/unified", v, int(s))
        for it in range(20):
            r.scalar("optimizer/keyframe/best", 1.0 / (it + 1), it, timeline="iteration")
        r.scalar("object/escaped", 0.0, 7)
        r.scalar("object/escaped", 1.0)          # no step: the last step given on "step" (7)
        r.scalar("object/escaped", 0.5, 9)
    rec = read_recording(tmp_path / "sc.rrd")
    s, v = rec.scalars["robustness/unified"]
    np.testing.assert_array_equal(s, steps)
    np.testing.assert_array_equal(v, vals)           # float64 end to end: exact
    s, v = rec.scalars["optimizer/keyframe/best"]
    np.testing.assert_array_equal(s, np.arange(20))
    np.testing.assert_array_equal(v, 1.0 / (np.arange(20) + 1))
    assert rec.scalar_timelines["optimizer/keyframe/best"] == "iteration"
    assert rec.scalar_timelines["robustness/unified"] == "step"
    s, v = rec.scalars["object/escaped"]
    # two values at step 7: the later one wins, as the viewer shows it
    np.testing.assert_array_equal(s, [7, 9])
    np.testing.assert_array_equal(v, [1.0, 0.5])


def test_poses_round_trip(tmp_path, rng):
    body = chain_body(10)
    P = random_poses(rng, (120, 10))
    Q = random_poses(rng, (30, 10))
    with Recorder("po", logs_dir=tmp_path) as r:
        r.body("fish", body, link_poses=P[0])
        for s in range(120):
            r.poses("fish", body, P[s], s, sim_time=0.01 * s)
        r.poses_series("other", body, Q, np.arange(30) * 2, sim_times=None)
    rec = read_recording(tmp_path / "po.rrd")
    for li in range(10):
        steps, T = rec.poses[f"world/fish/l{li}"]
        np.testing.assert_array_equal(steps, np.arange(120))
        assert np.abs(T - P[:, li]).max() < 1e-6
        steps, T = rec.poses[f"world/other/l{li}"]
        np.testing.assert_array_equal(steps, np.arange(30) * 2)
        assert np.abs(T - Q[:, li]).max() < 1e-6
    s, t = rec.sim_times
    np.testing.assert_array_equal(s, np.arange(120))
    np.testing.assert_allclose(t, 0.01 * np.arange(120), atol=1e-9)
    assert rec.sim_time_of(50) == pytest.approx(0.5)


def test_body_meshes_are_in_the_link_frame(tmp_path):
    # A box piece offset in its link: the mesh holds its 8 corners at that offset, whatever the link pose.
    link = Link("blade", (box((0.1, 0.02, 0.005), p=(0.3, 0.0, 0.01)),), 0.2)
    body = Body("hook", (link,))
    pose = np.eye(4)
    pose[:3, 3] = (0.5, -0.2, 0.3)
    with Recorder("me", logs_dir=tmp_path) as r:
        r.body("tool", body, link_poses=pose[None], color=(10, 200, 30))
        r.static_mesh("table", [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                      color=(0.5, 0.5, 0.5))
    rec = read_recording(tmp_path / "me.rrd")
    meshes = {m.path: m for m in rec.meshes}
    m = meshes["world/tool/blade"]
    corners = np.array([[x, y, z] for x in (0.2, 0.4) for y in (-0.02, 0.02) for z in (0.005, 0.015)])
    got = np.unique(np.round(m.vertices, 6), axis=0)
    np.testing.assert_allclose(got, np.unique(np.round(corners, 6), axis=0), atol=1e-6)
    assert len(m.triangles) == 12 and m.color == (10, 200, 30, 255)
    steps, T = rec.poses["world/tool/blade"]
    assert list(steps) == [0] and np.abs(T[0] - pose).max() < 1e-6
    assert meshes["world/table"].triangles.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert meshes["world/table"].color == (128, 128, 128, 255)


def test_forces_and_trajectories_round_trip(tmp_path, rng):
    F = rng.normal(scale=20, size=(50, 3))
    pts = rng.uniform(-1, 1, (25, 3))
    with Recorder("fo", logs_dir=tmp_path) as r:
        for s in range(50):
            r.force("push", [0.1, 0.0, 0.2], F[s], s + 100)
        r.trajectory("plan/tcp", pts)
        r.trajectory("executed/tcp", pts[:10], step=5)
    rec = read_recording(tmp_path / "fo.rrd")
    steps, points, forces = rec.forces["push"]
    np.testing.assert_array_equal(steps, np.arange(100, 150))
    np.testing.assert_allclose(forces, F, rtol=0, atol=1e-12)   # stored exactly (float64) beside the arrow
    np.testing.assert_allclose(points, np.tile([0.1, 0.0, 0.2], (50, 1)), atol=1e-7)
    assert rec.properties["recorder"]["force_scale_m_per_N"] == FORCE_SCALE_M_PER_N
    (s0, p0), = rec.trajectories["plan/tcp"]
    assert s0 is None and np.abs(p0 - pts).max() < 1e-6
    (s1, p1), = rec.trajectories["executed/tcp"]
    assert s1 == 5 and np.abs(p1 - pts[:10]).max() < 1e-6


def test_writing_1000_steps_of_a_10_link_body_is_fast(tmp_path, rng):
    body = chain_body(10)
    P = random_poses(rng, (1000, 10))
    r = Recorder("speed", logs_dir=tmp_path)
    r.body("fish", body, P[0])
    t0 = time.perf_counter()
    for s in range(1000):
        r.poses("fish", body, P[s], s, sim_time=s * 0.01)
    r.close()
    dt = time.perf_counter() - t0
    size = (tmp_path / "speed.rrd").stat().st_size
    print(f"\n1000 steps x 10 links: {dt:.3f} s, file {size / 1e6:.2f} MB")
    assert dt < 2.0
    steps, T = read_recording(tmp_path / "speed.rrd").poses["world/fish/l9"]
    assert len(steps) == 1000 and np.abs(T - P[:, 9]).max() < 1e-6


def test_bad_arguments_are_named(tmp_path):
    body = chain_body(3)
    with Recorder("bad", logs_dir=tmp_path) as r:
        with pytest.raises(ValueError, match=r"\(3, 4, 4\)"):
            r.poses("fish", body, np.eye(4), 0)
        with pytest.raises(ValueError, match="allowed: CRITICAL"):
            r.event("plan_ready", level="LOUD")
        with pytest.raises(ValueError, match="reserved"):
            r.scalar("world/x", 1.0, 0)
        with pytest.raises(TypeError, match="integer"):
            r.scalar("object/escaped", 1.0, 2.5)
    with pytest.raises(ValueError, match="run_id"):
        Recorder("a/b", logs_dir=tmp_path)
    with pytest.raises(RuntimeError, match="closed"):
        r.scalar("object/escaped", 1.0, 1)


def test_exception_in_with_block_is_recorded(tmp_path):
    with pytest.raises(ZeroDivisionError):
        with Recorder("boom", logs_dir=tmp_path) as r:
            with r.stage("plan"):
                1 / 0
    rec = read_recording(tmp_path / "boom.rrd")
    err, = rec.events_of("error")
    assert err.data["exception"] == "ZeroDivisionError" and "1 / 0" in err.data["traceback"]
    fin, = rec.events_of("run_finished")
    assert fin.data["status"] == "error" and "plan" in fin.data["seconds"]
