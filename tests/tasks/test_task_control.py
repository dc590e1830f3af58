"""Tool control: the held tool stays in the Panda's hand, direct actions reach their configurations,
the xArm7's suction grabs and releases, and the scripted demo episodes succeed."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from maniskill_tooluse.geometry.transforms import invert, make_pose
from maniskill_tooluse.geometry.sapien_shapes import to_sapien_pose
from maniskill_tooluse.tasks.sim_build import pose_matrix

from task_helpers import TASKS, make, rot_angle

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_panda_holds_the_tool_at_the_grasp_frame():
    env = make("TapePulling-v1", "umbrella", mode="robot")
    try:
        u = env.unwrapped
        env.reset(seed=0)
        # the umbrella's nominal pose is within reach: the tool starts exactly there
        assert u.tool_reachable
        np.testing.assert_allclose(u.tool_pose(), u.task_spec.tool_space.nominal, atol=2e-3)
        hand = u.agent.robot.find_link_by_name("panda_hand_tcp")._objs[0]
        rng = np.random.default_rng(0)
        for _ in range(20):
            a = np.zeros(env.action_space.shape[-1], dtype=np.float32)
            a[:7] = rng.uniform(-0.3, 0.3, 7)
            env.step(a)
            # the tool follows the hand one physics substep behind: within a few mm
            expect = pose_matrix(hand.entity_pose) @ invert(u._grasp)
            got = u.tool_pose()
            assert np.linalg.norm(got[:3, 3] - expect[:3, 3]) < 5e-3
            assert rot_angle(got[:3, :3], expect[:3, :3]) < 0.02
        # and set_tool_config moves the arm by IK so that the tool lands on the requested pose
        assert u.set_tool_config([0.6, 0.05, 0.2])
        np.testing.assert_allclose(u.tool_config(), [0.6, 0.05, 0.2], atol=3e-3)
    finally:
        env.close()


def test_out_of_reach_tools_are_reported():
    env = make("TapePulling-v1", "mug_tree", mode="robot")
    try:
        _, info = env.reset(seed=0)
        assert not bool(info["tool_reachable"][0])  # the paper: only the umbrella reaches
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ["TapePulling-v1", "FishScooping-v1"])
def test_direct_action_reaches_its_configuration(env_id):
    env = make(env_id, mode="direct")
    try:
        u = env.unwrapped
        env.reset(seed=0)
        lo, hi = u._lo, u._hi
        target = lo + 0.25 * (hi - lo)
        a = u.values_to_action(target)
        np.testing.assert_allclose(u.action_to_values(a), target, atol=1e-6)
        path = []
        for _ in range(3):
            env.step(a)
            path.append(u.tool_config())
        np.testing.assert_allclose(path[0], target, atol=1e-4)  # reached within one control step
        np.testing.assert_allclose(u.tool_config(), target, atol=1e-4)
        # the robot is parked out of the scene: no collision shape of it may touch anything
        for link in u.agent.robot.links:
            for s in link._objs[0].get_collision_shapes():
                assert s.get_collision_groups()[:2] == [0, 0]
    finally:
        env.close()


def test_direct_motion_is_interpolated_over_the_substeps():
    env = make("TapePulling-v1", mode="direct")
    try:
        u = env.unwrapped
        env.reset(seed=0)
        start = u.tool_config()
        target = start + np.array([0.05, 0.0, 0.0])
        u.set_driven_target(target)
        xs = []
        for _ in range(u._sim_steps_per_control):
            u.step_physics(1)
            xs.append(u.tool_config()[0])
        np.testing.assert_allclose(np.diff(np.r_[start[0], xs]), 0.05 / len(xs), atol=1e-5)
    finally:
        env.close()


def test_xarm_suction_urdf_is_derived_with_absolute_meshes():
    from maniskill_tooluse.tasks.agents.xarm7_suction import derived_urdf

    text = Path(derived_urdf()).read_text()
    meshes = re.findall(r'filename="([^"]+)"', text)
    assert meshes and all(Path(m).is_absolute() and Path(m).exists() for m in meshes)
    assert 'link name="suction_cup"' in text and 'link name="suction_tcp"' in text


def test_xarm_suction_picks_and_releases_scissors():
    env = make("ScissorsHanging-v1", "treble_hook", mode="robot", control_mode="pd_joint_pos")
    try:
        u = env.unwrapped
        env.reset(seed=0)
        ag = u.agent
        robot = ag.robot._objs[0]
        pin = robot.create_pinocchio_model()
        tcp_index = [lk.name for lk in robot.get_links()].index(ag.tcp._objs[0].name)
        base_inv = invert(pose_matrix(robot.get_root_pose()))
        root = u.object_state()[0]
        # press the cup on blade A's shank (its top face at z = 2.7 mm in the scissors frame)
        grip = make_pose((0.045, -0.012, 0.0027), (0.0, 1.0, 0.0, 0.0))
        q = robot.get_qpos()

        def go(lift, suction, n):
            nonlocal q
            target = make_pose((0, 0, lift)) @ root @ grip
            q, _, _ = pin.compute_inverse_kinematics(tcp_index, to_sapien_pose(base_inv @ target), initial_qpos=q,
                                                     max_iterations=500)
            for _ in range(n):
                env.step(np.append(q, suction).astype(np.float32))

        go(0.05, -1.0, 40)
        go(0.05, 1.0, 10)  # suction on in the air: nothing within reach
        assert not bool(ag.is_grasping()[0])
        go(-0.0005, 1.0, 40)
        assert bool(ag.is_grasping(u.obj.wrapper)[0])
        go(0.15, 1.0, 40)
        z_held = u.object_state()[0][2, 3]
        assert z_held > 0.12
        go(0.15, -1.0, 30)  # release: it drops back to the table
        assert not bool(ag.is_grasping()[0])
        assert u.object_state()[0][2, 3] < 0.03
    finally:
        env.close()


@pytest.mark.parametrize("env_id", list(TASKS))
def test_demo_episodes_succeed(env_id):
    from maniskill_tooluse.tasks.demo import run_episode

    r = run_episode(env_id, seed=0)
    assert r["success"], r
    assert r["displacement"] > 0.1
