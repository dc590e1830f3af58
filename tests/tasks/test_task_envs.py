"""Issue acceptance 2 and bad input: every task × tool builds through gym.make after
``import maniskill_tooluse``, passes gymnasium's check_env on the CPU wrapper, and resets
deterministically; unknown names are refused with the allowed ones listed."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

from task_helpers import TASKS, make, raw_task, task_tools


def _flat_state(env) -> dict[str, np.ndarray]:
    sd = env.unwrapped.get_state_dict()
    out = {}
    for group in ("actors", "articulations"):
        for k, v in sd.get(group, {}).items():
            out[f"{group}/{k}"] = np.asarray(v.cpu() if isinstance(v, torch.Tensor) else v)
    return out


@pytest.mark.parametrize("env_id,tool", task_tools())
def test_make_check_env_and_seeded_reset(env_id, tool):
    env = make(env_id, tool, mode="robot")
    try:
        u = env.unwrapped
        assert u.tool_name == tool
        w = CPUGymWrapper(env)
        # rendering: no render device on this machine; close: ManiSkill's TimeLimit wrapper cannot be
        # re-created from its spec. Everything else (spaces, seeding, step determinism, data reuse) runs.
        check_env(w, skip_render_check=True, skip_close_check=True)

        obs_a, _ = w.reset(seed=7)
        state_a = _flat_state(env)
        for _ in range(5):
            w.step(w.action_space.sample())
        w.reset(seed=8)
        state_other = _flat_state(env)
        obs_b, _ = w.reset(seed=7)
        state_b = _flat_state(env)
        assert state_a.keys() == state_b.keys()
        for k in state_a:
            np.testing.assert_array_equal(state_a[k], state_b[k], err_msg=k)
        np.testing.assert_array_equal(obs_a, obs_b)
        # the seed matters: another seed puts the object elsewhere
        key = "actors/object" if "actors/object" in state_a else "articulations/object"
        assert not np.array_equal(state_a[key], state_other[key])
    finally:
        env.close()


@pytest.mark.parametrize("env_id", list(TASKS))
def test_direct_mode_check_env(env_id):
    env = make(env_id, mode="direct")
    try:
        w = CPUGymWrapper(env)
        assert w.action_space.shape == (len(env.unwrapped._lo) + env.unwrapped._direct_extra_dims,)
        assert np.all(w.action_space.low == -1) and np.all(w.action_space.high == 1)
        check_env(w, skip_render_check=True, skip_close_check=True)
    finally:
        env.close()


def test_lazy_registration_does_not_import_maniskill():
    import subprocess
    import sys

    code = "import sys, maniskill_tooluse, gymnasium as gym; assert 'mani_skill' not in sys.modules; " \
           "assert 'TapePulling-v1' in gym.envs.registration.registry; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ok" in out.stdout


def test_registered_with_maniskill_when_it_is_loaded_first():
    import subprocess
    import sys

    code = ("import mani_skill.envs, maniskill_tooluse; from mani_skill.utils.registration import REGISTERED_ENVS; "
            "assert {'TapePulling-v1', 'FishScooping-v1', 'ScissorsHanging-v1'} <= set(REGISTERED_ENVS); "
            "from mani_skill.agents.registration import REGISTERED_AGENTS; assert 'xarm7_suction' in REGISTERED_AGENTS; "
            "print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ok" in out.stdout


def test_reset_option_switches_tool():
    env = make("TapePulling-v1", "umbrella", mode="direct")
    try:
        u = env.unwrapped
        n_umbrella = len(u.tool.root.get_collision_shapes())
        _, info = env.reset(seed=1, options={"tool": "mug_tree"})
        assert u.tool_name == "mug_tree" and bool(info["reconfigure"])
        assert len(u.tool.root.get_collision_shapes()) == len(u.tool_body.links[0].pieces) != n_umbrella
        with pytest.raises(KeyError) as e:
            env.reset(options={"tool": "spoon"})
        for name in raw_task("tape_pulling")["tools"]:
            assert name in str(e.value)
    finally:
        env.close()


def test_unknown_tool_lists_allowed_names():
    with pytest.raises(KeyError) as e:
        make("FishScooping-v1", "spoon")
    for name in raw_task("fish_scooping")["tools"]:
        assert name in str(e.value)


def test_unknown_task_lists_allowed_names():
    from maniskill_tooluse.tasks.spec import load_task

    with pytest.raises(KeyError) as e:
        load_task("BreadSlicing")
    for name in ("TapePulling", "FishScooping", "ScissorsHanging"):
        assert name in str(e.value)
    with pytest.raises(gym.error.Error):
        gym.make("BreadSlicing-v1")


def test_unknown_tool_control_is_refused():
    with pytest.raises(ValueError) as e:
        make("TapePulling-v1", mode="telepathy")
    assert "robot" in str(e.value) and "direct" in str(e.value)
