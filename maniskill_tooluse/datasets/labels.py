"""The label datasets as files: where they are, their columns, their provenance, and how a label is read.

A dataset is ``data/labels/<task>/<tool>/<metric>.parquet``: one row per labelled start (``index``, the
tool-variable columns ``tool_<name>``, the object-state columns ``obj_<coordinate>``, then the columns of
the labeller's ``Label``), and its provenance (task, tool, metric, seed, budget, code version, the
configs' text) as JSON under the Parquet metadata key ``tooluse``. The labeller (``robustness/labels/dataset.py``)
writes them; the metric, the summaries and the commands read them through this module, without
importing the labeller.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..config import REPO_ROOT
from .files import atomic_write

METADATA_KEY = b"tooluse"
#: An MEE label above this (J) says the object is held: its cheapest escape rises above the start.
HELD_ENERGY = 1e-4
#: The provenance a dataset is continued under (``tooluse-label --resume``) only while it is unchanged.
RESUME_KEYS = ("task", "tool", "metric", "seed", "budget")


def dataset_path(task: str, tool: str, metric: str, root: str | os.PathLike | None = None) -> Path:
    """The dataset of (task, tool, metric) under ``root`` (default the shipped ``data/labels``)."""
    root = Path(root) if root is not None else REPO_ROOT / "data" / "labels"
    return root / task / tool / f"{metric}.parquet"


def column_names(spec, space) -> tuple[list[str], list[str]]:
    """Names of the tool-variable and object-state columns of a task's datasets (``spec``: its
    TaskSpec, ``space``: its object's ObjectCSpace)."""
    tool_cols = [f"tool_{v.name}" for v in spec.tool_space.variables]
    base = {"r3": ["x", "y", "z"], "se2": ["x", "y", "yaw"], "se3": ["x", "y", "z", "qw", "qx", "qy", "qz"]}
    obj_cols = [f"obj_{n}" for n in base[space.base]] + [f"obj_j{i}" for i in range(space.dof)]
    return tool_cols, obj_cols


def provenance(task: str, tool: str, metric: str, seed: int, budget: dict, code_version: str,
               configs: dict[str, str]) -> dict:
    """A dataset's provenance as it is recorded: the pair and metric, the seed of its rows' generators,
    the search method, the budget its labels depend on, the code version and the text of the configs
    it read (name -> YAML). The writer adds ``rows`` and ``saved`` (local time) on every save."""
    return {"task": task, "tool": tool, "metric": metric, "seed": seed, "method": "roadmap", "budget": budget,
            "code_version": code_version, "configs": configs}


def write_dataset(path: Path, rows: dict[int, dict], meta: dict) -> None:
    """Write ``rows`` (index -> row) in index order with the provenance ``meta``, atomically."""
    ordered = [rows[i] for i in sorted(rows)]
    # every column any row has (``budget_out`` appears only on rows that ran out of budget; pyarrow
    # would take the first row's columns alone)
    names = list(dict.fromkeys(k for r in ordered for k in r))
    table = pa.Table.from_pydict({k: [r.get(k) for r in ordered] for k in names}) if ordered else pa.table({})
    table = table.replace_schema_metadata({METADATA_KEY: json.dumps(meta).encode()})
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def read_metadata(path: str | os.PathLike) -> dict:
    """A saved dataset's provenance dict, without reading its rows. A file that is not a dataset is a
    ValueError naming it."""
    try:
        raw = (pq.read_schema(path).metadata or {}).get(METADATA_KEY, b"{}")
        return json.loads(raw)
    except (pa.ArrowException, OSError, ValueError) as e:
        if isinstance(e, FileNotFoundError):
            raise
        raise ValueError(f"{path}: not a readable label dataset ({' '.join(str(e).split())})") from None


def read_dataset(path: str | os.PathLike):
    """(pyarrow Table, provenance dict) of a saved dataset; a damaged file is a ValueError naming it."""
    meta = read_metadata(path)
    try:
        t = pq.read_table(path)
    except (pa.ArrowException, OSError) as e:
        if isinstance(e, FileNotFoundError):
            raise
        raise ValueError(f"{path}: not a readable label dataset ({' '.join(str(e).split())})") from None
    return t, meta


def budget_out_of(table) -> np.ndarray:
    """(rows,) bool: the dataset rows whose search stopped for lack of budget (column ``budget_out``;
    datasets without the column have none)."""
    if "budget_out" not in table.column_names:
        return np.zeros(table.num_rows, bool)
    return np.array([bool(x) for x in table.column("budget_out").to_pylist()], bool)


def is_held(metric: str, value: np.ndarray) -> np.ndarray:
    """Labels that say the object is held: an escape above the start (MEE, finite values only), a
    partial cage (PCC, whose value is defined only then)."""
    value = np.asarray(value, float)
    return np.isfinite(value) if metric == "pcc" else np.isfinite(value) & (value > HELD_ENERGY)
