"""Issue acceptance 3 and 4: the simulated objects behave as a person expects, and external forces give
the right impulse. Checks compare against geometry and mechanics computed here (joint frames from the
Body, config masses, F·t), not against earlier outputs of the simulator."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.config import parse_quantity
from maniskill_tooluse.geometry.transforms import make_pose
from maniskill_tooluse.tasks import sim_build

from task_helpers import CONFIGS, make, raw_task

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

G = 9.81


def _joint_gaps(body, link_poses) -> np.ndarray:
    """Distance (m) between where each joint sits on its parent link and on its child link."""
    out = []
    for i, link in enumerate(body.links[1:], start=1):
        on_parent = link_poses[link.parent] @ link.joint.origin
        out.append(np.linalg.norm(on_parent[:3, 3] - link_poses[i][:3, 3]))
    return np.array(out)


def _config_mass(kind: str, name: str) -> float:
    import yaml

    return parse_quantity(yaml.safe_load((CONFIGS / kind / f"{name}.yaml").read_text())["mass"])


@pytest.fixture(scope="module")
def fish_env():
    env = make("FishScooping-v1", "shovel")
    env.reset(seed=0)
    yield env
    env.close()


def test_fish_rests_in_one_piece_and_settles(fish_env):
    u = fish_env.unwrapped
    body = u.object_body
    u.set_object_state(*u._sample_object_start(np.random.RandomState(0)))
    speeds = []
    for _ in range(8):  # 2 s in 0.25 s slices
        u.step_physics(125)
        assert _joint_gaps(body, u.object_link_poses()).max() < 2e-3
        lin, ang = u.obj.velocities()
        speeds.append((np.linalg.norm(lin, axis=1).max(), np.linalg.norm(ang, axis=1).max()))
    lin_end, ang_end = speeds[-1]
    assert lin_end < 2e-3 and ang_end < 2e-2, speeds
    # lying on the table: every link's frame between the table top and the fish's thickness
    z = u.object_link_poses()[:, 2, 3]
    assert (z > 0).all() and (z < 0.03).all()


def test_fish_droops_when_held_by_its_head(fish_env):
    u = fish_env.unwrapped
    body = u.object_body
    head = make_pose((0.0, 0.45, 0.6))
    held = sim_build.build_articulation(u.scene, body, "fish_held_by_head", head, fix_root=True)
    held.set_state(head)
    for _ in range(1000):  # 2 s
        u.scene.px.step()
    q = held.joint_positions()
    poses = held.link_poses()
    assert np.abs(q).max() > 0.2  # visibly bent
    bent = q[np.abs(q) > 1e-3]
    assert (np.sign(bent) == np.sign(bent[0])).all(), q  # all joints bend the same way
    assert poses[-1][2, 3] < poses[0][2, 3] - 0.05  # the tail hangs well below the head
    assert _joint_gaps(body, poses).max() < 2e-3
    lo, hi = body.joint_limits[:, 0], body.joint_limits[:, 1]
    assert (q >= lo - 1e-3).all() and (q <= hi + 1e-3).all()


def test_articulation_link_poses_follow_the_body_kinematics(fish_env):
    u = fish_env.unwrapped
    body = u.object_body
    q = np.random.default_rng(1).uniform(-0.3, 0.3, body.dof)
    root = make_pose((0.1, 0.2, 0.5), (np.cos(0.3), 0.0, 0.0, np.sin(0.3)))
    u.set_object_state(root, q)
    np.testing.assert_allclose(u.object_state()[1], q, atol=1e-6)
    np.testing.assert_allclose(u.object_link_poses(), body.fk(root, q[None])[0], atol=1e-5)


@pytest.mark.parametrize("tool", raw_task("scissors_hanging")["tools"])
def test_scissors_hang_on_each_hook_and_fall_beside_it(tool):
    env = make("ScissorsHanging-v1", tool)
    try:
        u = env.unwrapped
        env.reset(seed=0)
        work = u.tool_pose() @ u.work_frame
        nominal = u.task_spec.object_space.nominal  # blade down, ring across the hook
        r_in = u.object_body.info["ring_inner_radius"]
        # resting pose: the ring's inner top edge on the wire's top (the work point); released 1 cm higher
        hang = make_pose((0.0, 0.0, 0.01 - r_in)) @ work @ nominal
        u.set_object_state(hang, [0.0])
        u.step_physics(1500)  # 3 s
        info = {k: float(v[0]) for k, v in u.evaluate().items()}
        ring = u.object_state()[0][:3, 3]
        assert np.linalg.norm(ring - work[:3, 3]) < 0.03, ring
        assert u.object_com()[2] > work[2, 3] - 0.15
        assert info["success"] == 1.0, info

        beside = make_pose((0.0, 0.10, 0.01 - r_in)) @ work @ nominal
        u.set_object_state(beside, [0.0])
        u.step_physics(500)  # 1 s
        assert u.object_com()[2] < work[2, 3] - 0.15  # fell past the hook
        assert float(u.evaluate()["success"][0]) == 0.0
    finally:
        env.close()


def test_tape_roll_around_the_mug_tree_post_cannot_leave_it():
    env = make("TapePulling-v1", "mug_tree")
    try:
        u = env.unwrapped
        env.reset(seed=0)
        axis = u.tool_pose()  # the post is the tool frame's z axis (the tree is held upside down)
        assert abs(axis[2, 2]) > 0.999
        info = u.object_body.info
        post_r = u.tool_body.info["post_radius"]
        u.set_object_state(make_pose((axis[0, 3], axis[1, 3], u.task_spec.object_space.z)))
        rng = np.random.default_rng(0)
        f = 4.0 * u.object_mass() * G  # four times the roll's weight, in the table plane
        worst = 0.0
        for _ in range(60):  # 3 s, a new direction every 0.05 s
            a = rng.uniform(0, 2 * np.pi)
            u.apply_object_force(f * np.array([np.cos(a), np.sin(a), 0.0]), u.object_com(), 0.05)
            for _ in range(5):
                u.step_physics(5)
                c = u.object_state()[0][:3, 3]
                worst = max(worst, float(np.linalg.norm(c[:2] - axis[:2, 3])))
        assert worst > 0.5 * (info["inner_radius"] - post_r)  # the forces did push it around
        assert worst <= info["inner_radius"] - post_r + 2e-3
    finally:
        env.close()


@pytest.mark.parametrize("env_id,obj", [("TapePulling-v1", "tape_roll"), ("FishScooping-v1", "fish"),
                                        ("ScissorsHanging-v1", "scissors")])
def test_object_mass_matches_config(env_id, obj):
    env = make(env_id)
    try:
        assert env.unwrapped.object_mass() == pytest.approx(_config_mass("objects", obj), rel=0.01)
    finally:
        env.close()


@pytest.mark.parametrize("env_id,path", [("TapePulling-v1", "physics"), ("TapePulling-v1", "env.step"),
                                         ("FishScooping-v1", "physics")])
def test_weight_force_for_a_tenth_of_a_second_gives_its_impulse(env_id, path):
    env = make(env_id)
    try:
        u = env.unwrapped
        env.reset(seed=0)
        # free flight, far from everything: gravity acts on z only, so the x impulse is the force's alone
        u.set_object_state(make_pose((0.0, 0.3, 0.8)))
        m = u.object_mass()
        p0 = u.obj.momentum()
        u.apply_object_force([m * G, 0.0, 0.0], u.object_com(), 0.1)
        if path == "physics":
            u.step_physics(int(round(0.1 * u.sim_freq)))
        else:
            for _ in range(int(round(0.1 * u.control_freq))):
                env.step(u.hold_action())
        dp = u.obj.momentum() - p0
        assert dp[0] == pytest.approx(m * G * 0.1, rel=0.05)
        assert dp[2] == pytest.approx(-m * G * 0.1, rel=0.05)  # gravity's own impulse, as a cross-check
        assert abs(dp[1]) < 1e-3 * m
        # the force has ended: no further push
        p1 = u.obj.momentum()
        u.step_physics(25)
        assert u.obj.momentum()[0] == pytest.approx(p1[0], abs=1e-4)
    finally:
        env.close()


def test_forces_add_up():
    env = make("TapePulling-v1")
    try:
        u = env.unwrapped
        env.reset(seed=0)
        u.set_object_state(make_pose((0.0, 0.3, 0.8)))
        m = u.object_mass()
        p0 = u.obj.momentum()
        c = u.object_com()
        u.apply_object_force([1.0, 0.0, 0.0], c, 0.1)
        u.apply_object_force([0.0, 2.0, 0.0], c, 0.05)
        u.step_physics(100)
        dp = u.obj.momentum() - p0
        assert dp[0] == pytest.approx(0.1, rel=0.05) and dp[1] == pytest.approx(0.1, rel=0.05)
        assert dp[2] == pytest.approx(-m * G * 0.2, rel=0.05)
    finally:
        env.close()
