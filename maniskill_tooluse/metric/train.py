"""Training one network per object–tool pair and metric (``tooluse-train``).

Loss = BCE(q̂, q) + SmoothL1(Q̂, Q) on the samples whose value is defined (MEE: not completely caged;
PCC: partially caged). Inputs are standardized with training-set statistics and values with their
mean/std; both are stored with the weights. The split (train/validation/test) is a seeded permutation;
the checkpoint keeps the epoch with the best validation loss.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..config import REPO_ROOT, config_dir, load_yaml
from ..datasets.files import OutputLock, atomic_write
from ..datasets.labels import budget_out_of, dataset_path, read_dataset
from .paths import model_path, models_dir  # noqa: F401  (re-exported: the networks' paths)
from ..geometry.registry import load_object, load_tool
from ..robustness.cspace import ObjectCSpace
from ..tasks.spec import load_task
from .features import FeatureMap
from .model import RobustnessMLP, clamp_value


@dataclass
class TrainConfig:
    lr: float = 4e-5
    weight_decay: float = 1e-4
    batch_size: int = 32
    epochs: int = 200
    patience: int = 40
    split: tuple = (0.8, 0.1, 0.1)
    seed: int = 0
    bound_loss: bool = False       # labels at the range's bound (MEE 0) are missed only by answers past it
    link_positions: bool = False   # features: the object's other links' positions (FeatureMap)
    world_positions: bool = False  # features: every link's world position, relative to the fixtures

    @property
    def features(self) -> dict:
        """The FeatureMap options this config trains with."""
        return feature_options(self.__dict__)


#: FeatureMap options a training config (and a checkpoint's ``train_config``) may set.
FEATURE_OPTIONS = ("link_positions", "world_positions")


def feature_options(train_config: dict) -> dict:
    """The FeatureMap options of a training config given as a dict (absent ones off)."""
    return {k: bool(train_config.get(k, False)) for k in FEATURE_OPTIONS}


# Keys a task may override under `tasks.<Task>` in configs/metric.yaml, and their types.
TASK_OVERRIDES = {"lr": float, "weight_decay": float, "epochs": int, "bound_loss": bool, "link_positions": bool,
                  "world_positions": bool}


def load_train_config(path=None, task: str | None = None) -> TrainConfig:
    """The `training` section; with ``task``, that task's overrides (`tasks.<Task>`) applied."""
    c = load_yaml(path or config_dir() / "metric.yaml")
    t = c.node("training")
    split = t.req("split", "vec", length=3, min=0)
    if abs(sum(split) - 1) > 1e-6:
        raise t.error("split", f"fractions must sum to 1, got {sum(split)}")
    cfg = TrainConfig(lr=t.req("lr", float, min=0), weight_decay=t.req("weight_decay", float, min=0),
                      batch_size=t.req("batch_size", int, min=1), epochs=t.req("epochs", int, min=1),
                      patience=t.req("patience", int, min=0), split=tuple(split),
                      seed=t.req("seed", int), bound_loss=t.opt("bound_loss", False, bool),
                      link_positions=t.opt("link_positions", False, bool),
                      world_positions=t.opt("world_positions", False, bool))
    t.done()
    overrides = {}
    tasks = c.node("tasks", optional=True)
    if tasks is not None:
        from ..tasks.spec import task_names

        for name in tasks.keys():
            if name not in task_names():
                raise tasks.error(name, f"unknown task; allowed: {', '.join(task_names())}")
            node = tasks.node(name)
            vals = {k: node.opt(k, None, kind, min=0 if kind in (float, int) else None)
                    for k, kind in TASK_OVERRIDES.items()}
            node.done()
            overrides[name] = {k: v for k, v in vals.items() if v is not None}
        tasks.done()
    c.node("unified")  # validated by query.load_unified
    c.done()
    if task is not None:
        for k, v in overrides.get(load_task(task).name, {}).items():
            setattr(cfg, k, v)
    return cfg


def value_mask(metric: str, caged: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Where the value label is defined: MEE when not completely caged, PCC when partially caged."""
    defined = np.isfinite(value)
    return defined & (~caged if metric == "mee" else caged)




def load_arrays(task: str, tool: str, metric: str, data_root=None, features: dict | None = None):
    """(feature map, X, caged, value, provenance) of a pair's dataset; the FeatureMap options
    (:data:`FEATURE_OPTIONS`) as given, or (None) as the task's training config sets them."""
    spec = load_task(task)
    path = dataset_path(spec.name, spec.check_tool(tool), metric, data_root)
    if not path.exists():
        raise FileNotFoundError(f"no dataset at {path}; make it with `tooluse-label --task {spec.name} "
                                f"--tool {tool} --metric {metric}`")
    table, meta = read_dataset(path)
    obj = load_object(spec.object)
    space = ObjectCSpace(obj, spec.object_space.base, spec.object_space.z, spec.object_space.joint_bounds)
    if features is None:
        features = load_train_config(task=spec.name).features
    fm = FeatureMap(spec, load_tool(tool), space, **features)
    cols = table.to_pydict()
    tv = np.stack([cols[c] for c in fm.tool_cols], 1) if fm.tool_cols else np.zeros((table.num_rows, 0))
    ov = np.stack([cols[c] for c in fm.obj_cols], 1)
    x = fm(tv, ov)
    caged = np.asarray(cols["caged"], bool)
    value = np.asarray(cols["value"], float)
    # rows whose search ran out of budget carry no label (robustness/labels/label.py): neither status nor value
    keep = ~budget_out_of(table)
    x, caged, value = x[keep], caged[keep], value[keep]
    meta = dict(meta, path=str(path.relative_to(REPO_ROOT)) if path.is_relative_to(REPO_ROOT) else str(path))
    meta.pop("configs", None)
    return fm, x, caged, value, meta


def split_indices(n: int, split, seed: int):
    perm = np.random.default_rng(seed).permutation(n)
    a = int(round(split[0] * n))
    b = a + int(round(split[1] * n))
    return perm[:a], perm[a:b], perm[b:]


def predict(net: RobustnessMLP, norm: dict, x: np.ndarray, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """(status probability, value in label units) of raw features ``x``, the value clamped to the
    label's range as the planner reads it (model.clamp_value)."""
    net.eval()
    with torch.no_grad():
        logit, v = net(torch.from_numpy((x - norm["x_mean"]) / norm["x_std"]).float())
    return torch.sigmoid(logit).numpy(), clamp_value(metric, v.numpy() * norm["v_std"] + norm["v_mean"])


def scores(net: RobustnessMLP, norm: dict, x: np.ndarray, caged: np.ndarray, value: np.ndarray, metric: str) -> dict:
    """Status accuracy and value MAE (label units) on a set, with the labels' spread."""
    return scores_of(*predict(net, norm, x, metric), caged, value, metric)


def scores_of(p: np.ndarray, v: np.ndarray, caged: np.ndarray, value: np.ndarray, metric: str) -> dict:
    """:func:`scores` of predictions already made (status probability ``p``, clamped value ``v``)."""
    m = value_mask(metric, caged, value)
    err = np.abs(v[m] - value[m])
    return {
        "n": int(len(caged)), "status_accuracy": float(((p >= 0.5) == caged).mean()) if len(caged) else float("nan"),
        "caged_fraction": float(caged.mean()) if len(caged) else float("nan"),
        "value_n": int(m.sum()), "value_mae": float(err.mean()) if m.any() else float("nan"),
        "value_median_ae": float(np.median(err)) if m.any() else float("nan"),
        "value_std": float(value[m].std()) if m.any() else float("nan"),
        "abs_errors": err.astype(float).tolist(),
    }


def train_arrays(x: np.ndarray, caged: np.ndarray, value: np.ndarray, metric: str, cfg: TrainConfig,
                 progress: bool = True, desc: str = "train"):
    """Train on arrays; returns (net, normalization, {train, val, test} scores, history)."""
    threads = torch.get_num_threads()
    # A 128-128-64 MLP on batches of 32 is fastest on one thread; more threads only contend (with the
    # labelling workers, or each other), ~40x slower measured here on 2 busy cores.
    torch.set_num_threads(1)
    try:
        return _train_arrays(x, caged, value, metric, cfg, progress, desc)
    finally:
        torch.set_num_threads(threads)


def _train_arrays(x, caged, value, metric, cfg, progress, desc):
    from tqdm import tqdm

    torch.manual_seed(cfg.seed)
    tr, va, te = split_indices(len(x), cfg.split, cfg.seed)
    x_mean, x_std = x[tr].mean(0), x[tr].std(0) + 1e-6
    m_tr = value_mask(metric, caged[tr], value[tr])
    vals = value[tr][m_tr]
    v_mean = float(vals.mean()) if len(vals) else 0.0
    v_std = float(vals.std()) + 1e-9 if len(vals) > 1 else 1.0
    norm = {"x_mean": x_mean.astype(np.float32), "x_std": x_std.astype(np.float32), "v_mean": v_mean, "v_std": v_std}

    def tensors(idx):
        xx = torch.from_numpy(((x[idx] - x_mean) / x_std).astype(np.float32))
        cc = torch.from_numpy(caged[idx].astype(np.float32))
        vm = value_mask(metric, caged[idx], value[idx])
        vv = torch.from_numpy(np.where(vm, (np.nan_to_num(value[idx], posinf=0, neginf=0) - v_mean) / v_std, 0).astype(np.float32))
        return xx, cc, vv, torch.from_numpy(vm)

    xt, ct, vt, mt = tensors(tr)
    xv, cv, vv, mv = tensors(va)
    net = RobustnessMLP(x.shape[1])
    with torch.no_grad():
        # Start the status head at the training set's prior log-odds (a rare class, e.g. complete
        # cages, otherwise costs the first epochs just to learn the base rate).
        prior = float(np.clip(caged[tr].mean(), 1e-3, 1 - 1e-3))
        net.status.bias.fill_(float(np.log(prior / (1 - prior))))
        net.status.weight.mul_(0.1)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    bce, sl1 = nn.BCEWithLogitsLoss(), nn.SmoothL1Loss(reduction="sum")

    # The label range's bound in normalized units (Q_mee >= 0, Q_pcc <= 0): the planner reads the
    # network clamped to it (model.clamp_value), so with ``bound_loss`` a label at the bound is missed
    # only by an answer past it (inside the range); other labels are fitted as they are, so a held
    # label answered below the bound still gets its gradient.
    bound = (0.0 - v_mean) / v_std
    beyond = (lambda v: torch.clamp(v, min=bound)) if metric == "mee" else (lambda v: torch.clamp(v, max=bound))

    def loss_of(xx, cc, vv, mm):
        logit, v = net(xx)
        loss = bce(logit, cc)
        if mm.any():
            v, vv = v[mm], vv[mm]
            if cfg.bound_loss:
                at_bound = torch.abs(vv - bound) < 1e-6
                v = torch.where(at_bound, beyond(v), v)
            loss = loss + sl1(v, vv) / len(xx)
        return loss

    best, best_state, since, history = np.inf, None, 0, []
    bar = tqdm(range(cfg.epochs), desc=desc, disable=not progress, leave=False)
    g = torch.Generator().manual_seed(cfg.seed)
    for epoch in bar:
        net.train()
        perm = torch.randperm(len(xt), generator=g)
        total = 0.0
        for i in range(0, len(perm), cfg.batch_size):
            b = perm[i:i + cfg.batch_size]
            if len(b) < 2:
                continue  # BatchNorm needs two samples
            opt.zero_grad()
            loss = loss_of(xt[b], ct[b], vt[b], mt[b])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
        net.eval()
        with torch.no_grad():
            val = float(loss_of(xv, cv, vv, mv)) if len(xv) else total / len(xt)
        history.append((total / len(xt), val))
        bar.set_postfix(train=f"{total / len(xt):.4f}", val=f"{val:.4f}")
        if val < best - 1e-6:
            best, since = val, 0
            best_state = {k: t.clone() for k, t in net.state_dict().items()}
        else:
            since += 1
            if cfg.patience and since >= cfg.patience:
                break
    if best_state is not None:
        net.load_state_dict(best_state)
    net.eval()
    out = {name: scores(net, norm, x[idx], caged[idx], value[idx], metric) for name, idx in (("train", tr), ("val", va), ("test", te))}
    return net, norm, out, history


def train_pair(task: str, tool: str, metric: str, cfg: TrainConfig | None = None, *, data_root=None,
               model_root=None, progress: bool = True) -> Path:
    spec = load_task(task)
    cfg = cfg or load_train_config(task=spec.name)
    path = model_path(spec.name, spec.check_tool(tool), metric, model_root)
    with OutputLock(path, "model"):   # one trainer per model file
        fm, x, caged, value, meta = load_arrays(spec.name, tool, metric, data_root, cfg.features)
        t0 = time.perf_counter()
        net, norm, sc, history = train_arrays(x, caged, value, metric, cfg, progress, f"{spec.name}/{tool}/{metric}")
        save_checkpoint(path, net, norm, {
            "task": spec.name, "tool": tool, "metric": metric, "features": fm.names, "tool_cols": fm.tool_cols,
            "obj_cols": fm.obj_cols, "dataset": meta, "scores": sc, "history": history,
            "train_config": cfg.__dict__, "train_seconds": time.perf_counter() - t0,
        })
    return path


def read_checkpoint(path: str | os.PathLike) -> dict:
    """The dict ``save_checkpoint`` wrote; a missing file is a FileNotFoundError, a damaged one (cut
    short, not a checkpoint) a ValueError, both naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}; train it with `tooluse-train` (see README)")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:   # noqa: BLE001 — torch raises RuntimeError, EOFError, UnpicklingError, ...
        raise ValueError(f"{path}: not a readable model checkpoint ({type(e).__name__}: "
                         f"{' '.join(str(e).split())[:300]}); retrain it with `tooluse-train`") from None
    if not isinstance(ck, dict) or not {"state_dict", "n_in", "norm", "info"} <= set(ck):
        raise ValueError(f"{path}: not a model checkpoint written by tooluse-train (keys missing)")
    return ck


def load_checkpoint(path: Path) -> tuple[RobustnessMLP, dict, dict]:
    """(network in eval mode, normalization as arrays, info) of a checkpoint ``save_checkpoint`` wrote."""
    ck = read_checkpoint(path)
    return network_of(ck) + (ck["info"],)


def network_of(ck: dict) -> tuple[RobustnessMLP, dict]:
    """(network in eval mode, normalization as arrays) of a loaded checkpoint."""
    net = RobustnessMLP(ck["n_in"])
    net.load_state_dict(ck["state_dict"])
    net.eval()
    n = ck["norm"]
    norm = {"x_mean": np.asarray(n["x_mean"], np.float32), "x_std": np.asarray(n["x_std"], np.float32),
            "v_mean": float(n["v_mean"]), "v_std": float(n["v_std"])}
    return net, norm


def save_checkpoint(path: Path, net: RobustnessMLP, norm: dict, info: dict) -> None:
    ck = {"state_dict": net.state_dict(), "n_in": net.body[0].in_features,
          "norm": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in norm.items()}, "info": info}
    atomic_write(path, lambda tmp: torch.save(ck, tmp))
