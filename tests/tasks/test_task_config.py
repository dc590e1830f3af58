"""Bad input in the tasks' own YAML sections (``scene``, ``goal``): the error names the key and the file."""
from __future__ import annotations

import shutil

import pytest
import yaml

from maniskill_tooluse.config import ConfigError
from maniskill_tooluse.tasks.spec import load_task

from task_helpers import CONFIGS


@pytest.fixture
def config_copy(tmp_path, monkeypatch):
    """A writable copy of configs/ that the package reads instead of the repository's."""
    dst = tmp_path / "configs"
    shutil.copytree(CONFIGS, dst)
    monkeypatch.setenv("TOOLUSE_CONFIG_DIR", str(dst))
    load_task.cache_clear()
    yield dst
    load_task.cache_clear()


def _edit(path, fn):
    data = yaml.safe_load(path.read_text())
    fn(data)
    path.write_text(yaml.safe_dump(data))
    load_task.cache_clear()  # TaskSpecs are cached by task name


def _build(env_cls):
    return env_cls(sim_backend="physx_cpu", render_backend="none", tool_control="direct")


def test_misspelt_scene_key_names_key_and_file(config_copy):
    from maniskill_tooluse.tasks import TapePullingEnv

    f = config_copy / "tasks" / "tape_pulling.yaml"
    _edit(f, lambda d: d["scene"]["object_start"].update({"jiter_xy": d["scene"]["object_start"].pop("jitter_xy")}))
    with pytest.raises(ConfigError) as e:
        _build(TapePullingEnv)
    assert "scene.object_start.jiter_xy" in str(e.value) and str(f) in str(e.value)
    assert "jitter_xy" in str(e.value).split("known keys:")[1]  # the allowed keys are listed


def test_missing_goal_key_names_key_and_file(config_copy):
    from maniskill_tooluse.tasks import FishScoopingEnv

    f = config_copy / "tasks" / "fish_scooping.yaml"
    _edit(f, lambda d: d["goal"].pop("lift_height"))
    with pytest.raises(ConfigError) as e:
        _build(FishScoopingEnv)
    assert "goal.lift_height" in str(e.value) and "missing" in str(e.value) and str(f) in str(e.value)


def test_bad_value_names_key(config_copy):
    from maniskill_tooluse.tasks import ScissorsHangingEnv

    f = config_copy / "tasks" / "scissors_hanging.yaml"
    _edit(f, lambda d: d["scene"]["wall"].update({"y": [0.5, -0.5]}))
    with pytest.raises(ConfigError) as e:
        _build(ScissorsHangingEnv)
    assert "scene.wall.y" in str(e.value) and str(f) in str(e.value)
    _edit(f, lambda d: d["scene"]["wall"].update({"y": [-0.5, 0.5], "thickness": "3 furlongs"}))
    with pytest.raises(ConfigError) as e:
        _build(ScissorsHangingEnv)
    assert "scene.wall.thickness" in str(e.value) and "furlongs" in str(e.value)


def test_missing_section_names_it(config_copy):
    from maniskill_tooluse.tasks import TapePullingEnv

    f = config_copy / "tasks" / "tape_pulling.yaml"
    _edit(f, lambda d: d.pop("goal"))
    with pytest.raises(ConfigError) as e:
        _build(TapePullingEnv)
    assert "'goal'" in str(e.value) and str(f) in str(e.value)


def test_a_task_read_from_another_config_folder_does_not_outlive_it(tmp_path, monkeypatch):
    """A process that reads a task from a changed copy of configs/ (tooluse-add-tool's tests list a new
    tool there) reads the repository's task again once the folder is back: the cache knows the folder."""
    shipped = load_task("TapePulling").tools
    dst = tmp_path / "configs"
    shutil.copytree(CONFIGS, dst)
    shutil.copy(dst / "tools" / "umbrella.yaml", dst / "tools" / "umbrella_copy.yaml")
    task = dst / "tasks" / "tape_pulling.yaml"
    data = yaml.safe_load(task.read_text())
    data["tools"] = list(data["tools"]) + ["umbrella_copy"]
    task.write_text(yaml.safe_dump(data))
    monkeypatch.setenv("TOOLUSE_CONFIG_DIR", str(dst))
    assert load_task("TapePulling").tools == [*shipped, "umbrella_copy"]
    monkeypatch.delenv("TOOLUSE_CONFIG_DIR")
    assert load_task("TapePulling").tools == shipped
