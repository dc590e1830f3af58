"""Robots as configuration: the description in configs/robots/ is what the simulator's agent, the reach
checks and the xArm backend all use; nothing else in the package states a robot fact."""
from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from maniskill_tooluse.execution.rig import load_rig
from maniskill_tooluse.execution.xarm import XArmExecutor
from maniskill_tooluse.execution.xarm_fake import FakeXArmAPI
from maniskill_tooluse.robots.description import load_robot
from maniskill_tooluse.robots.kinematics import arm_kinematics
from maniskill_tooluse.tasks.reach import ReachChecker
from maniskill_tooluse.tasks.sim_build import pose_matrix

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
ROOT = Path(__file__).resolve().parents[2]


def _env(task: str):
    from maniskill_tooluse.tasks import envs  # noqa: F401

    spec_id = {"ScissorsHanging": "ScissorsHanging-v1", "TapePulling": "TapePulling-v1"}[task]
    env = gym.make(spec_id, tool_control="robot", control_mode="pd_joint_pos", sim_backend="physx_cpu",
                   render_backend="none")
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("task,uid", [("ScissorsHanging", "xarm7_suction"), ("TapePulling", "panda")])
def test_the_simulator_agent_is_the_description(task, uid):
    desc = load_robot(uid)
    env = _env(task)
    try:
        agent = env.unwrapped.agent
        robot = agent.robot._objs[0]
        names = [j.name for j in robot.get_active_joints()]
        arm = [next(i for i, n in enumerate(names) if n == a or n.endswith("_" + a)) for a in desc.arm_joints]
        assert len(arm) == desc.n == 7
        np.testing.assert_allclose(np.asarray(robot.get_qlimit())[arm], desc.joint_limits(), atol=1e-6)
        np.testing.assert_allclose(np.asarray(agent.keyframes["rest"].qpos, float), desc.home_qpos(), atol=1e-12)
        assert agent.ee_link_name == desc.tcp_link == desc.ik_link
        # The simulated TCP link sits where the description's kinematics put it, over random joints.
        kin = arm_kinematics(uid)
        root = pose_matrix(robot.get_root_pose())
        link = next(lk for lk in robot.get_links() if lk.name.endswith(desc.tcp_link))
        rng = np.random.default_rng(0)
        for _ in range(5):
            q = rng.uniform(kin.lower, kin.upper)
            qpos = np.asarray(robot.get_qpos(), float).reshape(-1).copy()
            qpos[arm] = q
            robot.set_qpos(qpos.astype(np.float32))
            np.testing.assert_allclose(pose_matrix(link.entity_pose), root @ kin.fk(q), atol=2e-5)
    finally:
        env.close()


def test_the_rig_backend_uses_the_same_robot():
    """The xArm backend's kinematics, the TCP offset it sends the controller and its joint ranges come
    from the same description as the simulator's (compared against it, not against the backend)."""
    desc = load_robot("xarm7_suction")
    rig = load_rig("sim_rig")
    fake = FakeXArmAPI("fake", is_radian=True)
    ex = XArmExecutor(rig, api=fake)
    ex.connect()
    # the TCP offset sent: the description's flange -> TCP (the cup's length), in mm
    np.testing.assert_allclose(fake.settings["tcp_offset"], [0, 0, desc.suction.cup_length * 1e3, 0, 0, 0], atol=1e-9)
    # the joint ranges sent are inside the URDF limits the simulator loads
    lim = desc.joint_limits()
    sent = np.asarray(fake._reduced["joint_ranges"]).reshape(-1, 2)
    assert np.all(sent[:, 0] >= lim[:, 0] - 1e-6) and np.all(sent[:, 1] <= lim[:, 1] + 1e-6)
    # forward kinematics: the backend's TCP = the simulator model's suction_tcp, at the rig's base
    kin = arm_kinematics("xarm7_suction")
    for q in np.random.default_rng(1).uniform(rig.joint_ranges[:, 0], rig.joint_ranges[:, 1], (5, 7)):
        np.testing.assert_allclose(ex.arm.world_pose(q), rig.base_in_world @ kin.fk(q), atol=1e-9)
    assert ex.reach.tolerance == desc.reach_tolerance
    # the reach checker the planner uses has the same chain and limits
    rc = ReachChecker("ScissorsHanging")
    np.testing.assert_array_equal(rc.kin.lower, kin.lower)
    np.testing.assert_array_equal(rc.kin.chain_steps, kin.chain_steps)
    ex.close()


def test_no_robot_fact_lives_outside_the_descriptions():
    """Link and joint names, robot-name branches and drive gains appear in robots/ and configs/robots/
    only (docstrings may name them in prose; code may not)."""
    facts = re.compile(r"""["'](panda_hand_tcp|suction_tcp|link_eef|joint[1-7]|panda_joint[1-7])["']"""
                       r"""|robot\s*==\s*["']|\.robot\s*!=\s*["']|arm_stiffness\s*=\s*[0-9]""")
    bad = []
    for f in (ROOT / "maniskill_tooluse").rglob("*.py"):
        if "robots" in f.relative_to(ROOT).parts:
            continue
        for i, line in enumerate(f.read_text().splitlines(), 1):
            code = line.split("#")[0]
            if facts.search(code) and not code.strip().startswith(('"""', "``")):
                bad.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, bad


def test_descriptions_are_validated():
    from maniskill_tooluse.config import ConfigError

    desc = load_robot("xarm7_suction")
    assert desc.has_suction and desc.tcp_offset[2, 3] == pytest.approx(desc.suction.cup_length)
    assert load_robot("panda").gripper_open == 1.0
    with pytest.raises(KeyError, match="unknown robot 'ur5'; allowed: panda, xarm7_suction"):
        load_robot("ur5")
    assert isinstance(ConfigError("f", "k", "m"), ValueError)
