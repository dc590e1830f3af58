"""The network's optional link-position inputs and the per-task training overrides, against hand
geometry and hand-written configs."""
import numpy as np
import pytest

from maniskill_tooluse.config import ConfigError
from maniskill_tooluse.geometry.registry import load_object, load_tool
from maniskill_tooluse.metric.features import FeatureMap
from maniskill_tooluse.metric.train import load_train_config
from maniskill_tooluse.robustness.cspace import ObjectCSpace
from maniskill_tooluse.tasks.spec import load_task

LINK = 0.028   # the fish's links: 28 cm over 10 links (configs/objects/fish.yaml)


def _fish_features():
    spec = load_task("FishScooping")
    sp = spec.object_space
    space = ObjectCSpace(load_object(spec.object), sp.base, sp.z, sp.joint_bounds)
    return FeatureMap(spec, load_tool("shovel"), space, link_positions=True)


def _fish(joint0=0.0, at=(0.35, 0.0, 0.15)):
    o = np.zeros((1, 16))
    o[0, :3], o[0, 3], o[0, 7] = at, 1.0, joint0
    return o


def test_link_positions_follow_the_chain_by_the_law_of_cosines():
    """Straight, consecutive link frames are one link apart (the head's frame half a link from the first
    joint); bending the first joint by θ puts the second link's frame at
    sqrt(h² + a² + 2ha cos θ) from the head's, h = a/2."""
    fm = _fish_features()
    tool = np.array([[0.3, 0.1, 0.0]])
    for theta in (0.0, np.radians(30)):
        f = fm(tool, _fish(theta))[0]
        p = np.concatenate([f[3:6][None], f[-27:].reshape(9, 3)])
        gaps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert gaps == pytest.approx([LINK / 2] + [LINK] * 8, abs=1e-5)
        h = LINK / 2
        assert np.linalg.norm(p[2] - p[0]) == pytest.approx(np.sqrt(h * h + LINK ** 2 + 2 * h * LINK * np.cos(theta)), abs=1e-5)


def test_link_positions_are_in_the_tools_frame():
    """Moving the tool and the fish together by the same horizontal offset changes no feature but the
    tool's own x."""
    fm = _fish_features()
    a = fm(np.array([[0.3, 0.1, -0.1]]), _fish(0.2))[0]
    b = fm(np.array([[0.4, 0.1, -0.1]]), _fish(0.2, at=(0.45, 0.0, 0.15)))[0]
    assert fm.names[0] == "tool_x"
    assert b[0] - a[0] == pytest.approx(0.1)
    assert np.allclose(a[1:], b[1:], atol=1e-5)


def test_link_positions_need_an_articulated_object():
    spec = load_task("TapePulling")
    sp = spec.object_space
    space = ObjectCSpace(load_object(spec.object), sp.base, sp.z)
    with pytest.raises(ValueError, match="articulated"):
        FeatureMap(spec, load_tool("umbrella"), space, link_positions=True)


def test_world_positions_are_the_links_positions_in_the_fixtures_frame():
    """With ``world_positions`` the last 30 inputs are the ten links' world positions: the head's is the
    state's root position, consecutive link frames of a straight fish are one link apart (the head's
    half a link from the first joint), and moving the tool alone changes none of them."""
    spec = load_task("FishScooping")
    sp = spec.object_space
    space = ObjectCSpace(load_object(spec.object), sp.base, sp.z, sp.joint_bounds)
    fm = FeatureMap(spec, load_tool("shovel"), space, link_positions=True, world_positions=True)
    assert fm.names[-30:] == [f"world{k}_{a}" for k in range(10) for a in "xyz"]
    at = (0.35, 0.02, 0.15)
    f = fm(np.array([[0.3, 0.1, 0.0]]), _fish(0.0, at))[0]
    w = f[-30:].reshape(10, 3)
    assert w[0] == pytest.approx(at, abs=1e-6)
    gaps = np.linalg.norm(np.diff(w, axis=0), axis=1)
    assert gaps == pytest.approx([LINK / 2] + [LINK] * 8, abs=1e-5)
    moved = fm(np.array([[0.2, 0.05, 0.1]]), _fish(0.0, at))[0]
    assert moved[-30:] == pytest.approx(f[-30:], abs=1e-6)
    # the link-position block before it is unchanged by the extra inputs
    plain = _fish_features()(np.array([[0.3, 0.1, 0.0]]), _fish(0.0, at))[0]
    assert f[:len(plain)] == pytest.approx(plain, abs=1e-6)


def test_world_positions_need_fixtures():
    spec = load_task("TapePulling")
    sp = spec.object_space
    space = ObjectCSpace(load_object(spec.object), sp.base, sp.z)
    with pytest.raises(ValueError, match="fixtures"):
        FeatureMap(spec, load_tool("umbrella"), space, world_positions=True)


def _config(tmp_path, tasks: str):
    path = tmp_path / "metric.yaml"
    path.write_text(
        "training: {lr: 4.0e-5, weight_decay: 1.0e-4, batch_size: 32, epochs: 200, patience: 0,\n"
        "           split: [0.8, 0.1, 0.1], seed: 0}\n"
        "unified: {}\n" + tasks)
    return path


def test_a_tasks_overrides_apply_to_that_task_only(tmp_path):
    path = _config(tmp_path, "tasks:\n  FishScooping: {lr: 2.0e-4, bound_loss: true, link_positions: true}\n")
    fish, tape = load_train_config(path, "FishScooping"), load_train_config(path, "TapePulling")
    assert (fish.lr, fish.bound_loss, fish.link_positions, fish.epochs) == (2e-4, True, True, 200)
    assert (tape.lr, tape.bound_loss, tape.link_positions) == (4e-5, False, False)


@pytest.mark.parametrize("tasks, named", [
    ("tasks:\n  Fishscooping: {lr: 1.0e-3}\n", "Fishscooping"),
    ("tasks:\n  FishScooping: {learning_rate: 1.0e-3}\n", "learning_rate"),
    ("tasks:\n  FishScooping: {bound_loss: 1}\n", "bound_loss"),
])
def test_bad_task_overrides_name_the_field(tmp_path, tasks, named):
    with pytest.raises(ConfigError, match=named):
        load_train_config(_config(tmp_path, tasks))
