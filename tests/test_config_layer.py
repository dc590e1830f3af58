"""The config layer (docs/configs.md): every key in configs/ is read by the code, a quantity of the wrong
dimension is refused naming the file, the key and the expected units, and a key nobody reads is refused.

Every config is loaded through the package's own readers with :class:`ConfigNode`'s accessors
instrumented to record each (file, dotted key) they are asked for."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from maniskill_tooluse import config as config_mod
from maniskill_tooluse.config import (DIMENSIONS, REPO_ROOT, UNIT_DIMENSION, UNITS, ConfigError, ConfigNode,
                                      available, expected_units, parse_quantity)

CONFIGS = REPO_ROOT / "configs"


def _clear_caches():
    from maniskill_tooluse.geometry import registry
    from maniskill_tooluse.metric import query
    from maniskill_tooluse.robots.description import load_robot
    from maniskill_tooluse.tasks.spec import load_task

    load_task.cache_clear()
    registry._load.cache_clear()
    load_robot.cache_clear()
    query._cached.cache_clear()


def load_task_file(name: str):
    """Everything that reads a task's YAML: the spec (with its scene and goal), the planner, the
    disturbance (or hanging-threshold) protocol."""
    from maniskill_tooluse.evaluation.disturbance import DisturbanceProtocol
    from maniskill_tooluse.evaluation.threshold import load_threshold_config
    from maniskill_tooluse.geometry.registry import load_object
    from maniskill_tooluse.planning.planner import load_planner_config
    from maniskill_tooluse.tasks.spec import load_task

    spec = load_task(name)
    load_planner_config(spec)
    if spec.section("disturbance").data.get("kind") == "hanging":
        load_threshold_config(spec)
    else:
        DisturbanceProtocol.for_task(spec, load_object(spec.object))


def load_labels():
    from maniskill_tooluse.robustness.labels.dataset import load_label_config
    from maniskill_tooluse.tasks.spec import task_names

    for t in task_names():
        load_label_config(t)


def load_metric():
    from maniskill_tooluse.metric.query import load_unified
    from maniskill_tooluse.metric.train import load_train_config
    from maniskill_tooluse.tasks.spec import task_names

    load_train_config()
    for t in task_names():
        load_train_config(task=t)
        for m in ("mee", "pcc"):
            load_unified(t, m)


def load_bodies():
    from maniskill_tooluse.geometry.registry import load_object, load_tool

    for n in available("tools"):
        load_tool(n)
    for n in available("objects"):
        load_object(n)


def load_robots():
    from maniskill_tooluse.robots.description import load_robot

    for n in available("robots"):
        load_robot(n)


def load_perception():
    from maniskill_tooluse.perception.config import load_board, load_synthetic_camera

    load_board()
    load_synthetic_camera()


def load_vlm():
    from maniskill_tooluse.planning.vlm.config import load_vlm_config

    load_vlm_config()


def load_all():
    from maniskill_tooluse.tasks.spec import task_names

    for t in task_names():
        load_task_file(t)
    load_labels()
    load_metric()
    load_bodies()
    load_robots()
    load_perception()
    load_vlm()


@pytest.fixture
def config_copy(tmp_path, monkeypatch):
    """A writable copy of configs/ that the package reads instead of the repository's."""
    dst = tmp_path / "configs"
    shutil.copytree(CONFIGS, dst)
    monkeypatch.setenv("TOOLUSE_CONFIG_DIR", str(dst))
    _clear_caches()
    yield dst
    _clear_caches()


# --- (a) no dead keys ---------------------------------------------------------------------------
def _leaves(data, path=""):
    """Dotted paths of a YAML document's leaves, in ConfigNode's spelling (``a.b``, ``a[0].b``): scalars,
    lists of scalars, empty mappings; mappings and lists of mappings are walked."""
    if isinstance(data, dict) and data:
        for k, v in data.items():
            yield from _leaves(v, f"{path}.{k}" if path else str(k))
    elif isinstance(data, list) and data and all(isinstance(x, dict) for x in data):
        for i, x in enumerate(data):
            yield from _leaves(x, f"{path}[{i}]")
    else:
        yield path


@pytest.fixture
def recorded(monkeypatch, config_copy):
    """(file, key) -> 'value' (taken whole: by req/opt, or marked read by a reader that parses it itself)
    or 'node' (a mapping walked by node/nodes, whose keys must be read one by one), for every read."""
    reads: dict[tuple[str, str], str] = {}

    class Recording(set):
        def __init__(self, node):
            super().__init__()
            self.node = node

        def add(self, k):
            kind = "node" if isinstance(self.node.data.get(k), dict) else "value"
            reads.setdefault((str(Path(self.node.file).resolve()), self.node.key(k)), kind)
            super().add(k)

    init = ConfigNode.__init__

    def recording_init(self, *a, **kw):
        init(self, *a, **kw)
        self._read = Recording(self)
    monkeypatch.setattr(ConfigNode, "__init__", recording_init)
    for name in ("node", "nodes"):
        def walk(self, k, *a, _orig=getattr(ConfigNode, name), **kw):
            reads.setdefault((str(Path(self.file).resolve()), self.key(k)), "node")
            return _orig(self, k, *a, **kw)
        monkeypatch.setattr(ConfigNode, name, walk)
    _clear_caches()
    return reads


def test_every_key_in_configs_is_read_by_the_code(recorded, config_copy):
    load_all()
    values = {k for k, kind in recorded.items() if kind == "value"}
    nodes = {k for k, kind in recorded.items() if kind == "node"}
    files = sorted(config_copy.rglob("*.yaml"))
    assert len(files) >= 20
    dead = []
    for f in files:
        data = yaml.safe_load(f.read_text()) or {}
        file = str(f.resolve())
        for leaf in _leaves(data):
            parts = [leaf[:i] for i in range(len(leaf) + 1) if i == len(leaf) or leaf[i] in ".["]
            if any((file, p) in values for p in parts):
                continue
            if (file, leaf) in nodes:   # an empty mapping, walked
                continue
            dead.append(f"{f.relative_to(config_copy)}: {leaf}")
    assert not dead, "keys in configs/ that no code reads:\n" + "\n".join(dead)


# --- (b) dimensions -----------------------------------------------------------------------------
def test_every_unit_has_a_dimension_and_the_si_factor_is_unchanged():
    assert set(UNITS) == set(UNIT_DIMENSION)
    assert {u for units in DIMENSIONS.values() for u in units} == set(UNITS)
    assert parse_quantity("5.5 cm", "length") == 5.5 * 1e-2
    assert parse_quantity("30 deg", "angle") == 30 * (3.141592653589793 / 180.0)
    assert parse_quantity(0.055, "length") == 0.055          # a bare number is SI
    assert parse_quantity("150 g", config_mod.ANY_DIM) == 150 * 1e-3
    with pytest.raises(ValueError, match=r"'3 s' is a time; expected a length \(m, cm, mm\)"):
        parse_quantity("3 s", "length")


def _set(data, path, value):
    """Set the value at a ConfigNode-style dotted path (``a.b[0].c``)."""
    import re

    keys = [int(p[1:-1]) if p.startswith("[") else p for p in re.findall(r"\[\d+\]|[^.\[\]]+", path)]
    node = data
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value


def loader_of(rel: str):
    """The readers of a file of configs/ (its path relative to it)."""
    kind, _, name = rel.partition("/")
    if kind == "tasks":
        return lambda: load_task_file("".join(w.capitalize() for w in Path(name).stem.split("_")))
    return {"objects": load_bodies, "tools": load_bodies, "robots": load_robots, "perception": load_perception,
            "labels.yaml": load_labels, "metric.yaml": load_metric, "vlm.yaml": load_vlm}[kind]


# file: [(dotted key, a value of the wrong dimension, the dimension expected)]; one real field of every
# dimension the configs use, a list element, a range, and a plain-number field given a unit.
WRONG_DIMENSION = {
    "objects/fish.yaml": [("params.length", "3 s", "length"), ("mass", "5 deg", "mass"),
                          ("params.joints.limit", "3 s", "angle"), ("params.joints.stiffness", "1 N", "angular_stiffness"),
                          ("params.joints.damping", "1 N*m/rad", "angular_damping")],
    "tools/treble_hook.yaml": [("params.prongs[1].yaw", "60 mm", "angle")],
    "tasks/tape_pulling.yaml": [("energy.pull.force", "0.74 kg", "force"), ("energy.gravity", "9.81 N", "acceleration"),
                                ("sim.sim_freq", "2 ms", "frequency"), ("scene.table.thickness", "5 g", "length"),
                                ("goal.flat_tolerance", "1 deg", "length")],
    "tasks/scissors_hanging.yaml": [("object_space.bounds.roll", ["-30 cm", "30 deg"], "angle"),
                                    ("planner.trajectory.speed", "0.08 rad/s", "speed"),
                                    ("planner.trajectory.angular_speed", "0.6 m/s", "angular_speed"),
                                    ("disturbance.ramp.max_force", "50 J", "force")],
    "tasks/fish_scooping.yaml": [("planner.trajectory.v_max", [0.30, "0.2 rad/s", 1.0], "speed")],
    "labels.yaml": [("search.time_budget", "120 mm", "time"), ("tasks.FishScooping.settle.drop", "1 s", "length"),
                    ("search.tol_rel", "0.005 m", None)],
    "metric.yaml": [("unified.TapePulling.Q_max", "0.2 N", "energy")],
    "robots/xarm7_suction.yaml": [("tolerances.reach.orientation", "0.05 m", "angle")],
    "vlm.yaml": [("endpoint.timeout", "300 m", "time")],
}
WRONG = [(rel, *case) for rel, cases in WRONG_DIMENSION.items() for case in cases]


@pytest.mark.parametrize("rel, key, bad, dim", WRONG, ids=[f"{r}:{k}" for r, k, *_ in WRONG])
def test_a_wrong_dimension_is_refused_naming_file_key_and_unit(config_copy, rel, key, bad, dim):
    f, msg = _refusal(config_copy / rel, key, bad, loader_of(rel))
    assert str(f) in msg and f"key '{key}'" in msg and f"expected {expected_units(dim)}" in msg, msg
    assert dim is None or f"({', '.join(DIMENSIONS[dim])})" in msg   # the units, spelt out


def _refusal(f: Path, key: str, value, loader) -> tuple[Path, str]:
    """The ConfigError's message of ``loader`` once ``key`` of the copy's file ``f`` is set to ``value``."""
    data = yaml.safe_load(f.read_text())
    _set(data, key, value)
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    _clear_caches()
    with pytest.raises(ConfigError) as e:
        loader()
    return f, str(e.value)


def test_every_dimension_of_the_configs_is_covered_by_a_case():
    used = set()
    for f in CONFIGS.rglob("*.yaml"):
        for leaf_value in _values(yaml.safe_load(f.read_text())):
            if isinstance(leaf_value, str):
                unit = leaf_value.split()[-1] if len(leaf_value.split()) == 2 else None
                if unit in UNIT_DIMENSION:
                    used.add(UNIT_DIMENSION[unit])
    covered = {dim for *_, dim in WRONG}
    assert used <= covered, f"dimensions used in configs/ without a wrong-dimension case: {used - covered}"


def _values(data):
    if isinstance(data, dict):
        for v in data.values():
            yield from _values(v)
    elif isinstance(data, list):
        for v in data:
            yield from _values(v)
    else:
        yield data


# --- (c) dead keys refused ----------------------------------------------------------------------
# (file, an added key, its value): dropped sections, old names, a key in every kind of file
DEAD_KEYS = [
    ("tasks/tape_pulling.yaml", "labels", {}), ("tasks/fish_scooping.yaml", "evaluation", {"n": 1}),
    ("tasks/fish_scooping.yaml", "keyframe", {}), ("tasks/fish_scooping.yaml", "scene.table.colour", "oak"),
    ("tasks/scissors_hanging.yaml", "planner.keyframe.temperature", 1.0), ("tasks/tape_pulling.yaml", "goal.y_min", "0 m"),
    ("tasks/tape_pulling.yaml", "planner.trajectory.goal.target", [0.4, 0.0]),   # one place: goal.target
    ("labels.yaml", "search.time_cap", "120 s"), ("labels.yaml", "walk.walkers", 8),
    ("metric.yaml", "training.early_stopping_patience", 0), ("tools/umbrella.yaml", "params.canopy.colour", "black"),
    ("robots/panda.yaml", "tcp.offset_z", "1 cm"), ("perception/charuco.yaml", "sheet.margin", "1 cm"),
    ("vlm.yaml", "image.quality", 90), ("vlm.yaml", "image.size_px", [1300, 1500]), ("vlm.yaml", "storage.logs", "x"),
]


@pytest.mark.parametrize("rel, key, value", DEAD_KEYS, ids=[f"{r}:{k}" for r, k, _ in DEAD_KEYS])
def test_a_key_nobody_reads_is_refused_naming_it(config_copy, rel, key, value):
    f, msg = _refusal(config_copy / rel, key, value, loader_of(rel))
    assert str(f) in msg and f"key '{key}'" in msg and "is not a known key" in msg, msg
