"""Batched robustness queries for the planner: one call answers a whole CMA-ES population × time steps
for one tool, on the CPU, without autograd (folded numpy network).

    model = RobustnessModel.for_pair("ScissorsHanging", "treble_hook", "mee")
    pred = model(tool_values, obj_states)        # pred.status, pred.value, pred.unified, all (B,)
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from ..config import config_dir, load_yaml
from ..geometry.registry import load_object, load_tool
from ..robustness.cspace import ObjectCSpace
from ..tasks.spec import load_task
from .fast import FastFeatures
from .features import FeatureMap
from .model import FoldedMLP, clamp_value
from .train import feature_options, model_path, network_of, read_checkpoint


@dataclass(frozen=True)
class Unified:
    """Eq. (5)/(6) constants: status threshold and the high value (J for MEE, m offset for PCC)."""

    q_thres: float
    q_max: float


def load_unified(task: str, metric: str, path=None) -> Unified:
    c = load_yaml(path or config_dir() / "metric.yaml")
    c.node("training")
    u = c.node("unified")
    spec = load_task(task)
    node = u.node(spec.name)
    dims = {"q_thres": None, "Q_max": "energy", "q_thres_pcc": None, "Q_max_pcc": "length"}
    vals = {k: node.req(k, float, min=0, dim=d) for k, d in dims.items()}
    node.done()
    for k in vals:
        if k.startswith("q_thres") and vals[k] > 1:
            raise node.error(k, f"must lie in [0, 1], got {vals[k]}")
    if metric == "mee":
        return Unified(vals["q_thres"], vals["Q_max"])
    return Unified(vals["q_thres_pcc"], vals["Q_max_pcc"])


@dataclass
class Prediction:
    status: np.ndarray    # q̂: probability of complete cage (MEE) / partial cage (PCC)
    value: np.ndarray     # Q̂ (J for MEE, m for PCC)
    unified: np.ndarray   # Q̊ of Eq. (5) / (6)


class RobustnessModel:
    """A trained network for one task–tool pair and metric, with its feature map and normalization."""

    def __init__(self, checkpoint: dict, path: str = ""):
        info = checkpoint["info"]
        self.info, self.path = info, path
        self.task, self.tool, self.metric = info["task"], info["tool"], info["metric"]
        spec = load_task(self.task)
        space = ObjectCSpace(load_object(spec.object), spec.object_space.base, spec.object_space.z,
                             spec.object_space.joint_bounds)
        self.features = FeatureMap(spec, load_tool(self.tool), space, **feature_options(info.get("train_config", {})))
        if self.features.names != info["features"]:
            raise ValueError(f"{path}: the checkpoint's features {info['features']} differ from the task's "
                             f"{self.features.names}; retrain with `tooluse-train`")
        self.net, n = network_of(checkpoint)
        self.x_mean, self.x_std = n["x_mean"], n["x_std"]
        self.v_mean, self.v_std = n["v_mean"], n["v_std"]
        self.folded = FoldedMLP(self.net)
        # the same features in one compiled pass (bit for bit; tests/metric/test_fast.py)
        self.fast_features = FastFeatures(self.features)
        self.unified_cfg = load_unified(self.task, self.metric)

    @classmethod
    def load(cls, path: str | Path) -> "RobustnessModel":
        return cls(read_checkpoint(path), str(path))

    @classmethod
    def for_pair(cls, task: str, tool: str, metric: str, root=None) -> "RobustnessModel":
        spec = load_task(task)
        if metric not in ("mee", "pcc"):
            raise ValueError(f"unknown metric {metric!r}; allowed: mee, pcc")
        return _cached(spec.name, spec.check_tool(tool), metric, str(model_path(spec.name, tool, metric, root)))

    def predict_features(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xn = (np.asarray(x, np.float32) - self.x_mean) / self.x_std
        logit, v = self.folded(xn)
        v = clamp_value(self.metric, v * self.v_std + self.v_mean)
        return 0.5 * (1.0 + np.tanh(0.5 * logit)), v   # the sigmoid, without overflow for large |logit|

    def unified(self, status: np.ndarray, value: np.ndarray) -> np.ndarray:
        u = self.unified_cfg
        if self.metric == "mee":
            return np.where(status >= u.q_thres, u.q_max, value)
        return np.where(status >= u.q_thres, u.q_max + value, 0.0)

    def __call__(self, tool_values: np.ndarray, obj_states: np.ndarray) -> Prediction:
        p, v = self.predict_features(self.fast_features(tool_values, obj_states))
        return Prediction(p, v, self.unified(p, v))


@lru_cache(maxsize=64)
def _cached(task: str, tool: str, metric: str, path: str) -> RobustnessModel:
    return RobustnessModel.load(path)
