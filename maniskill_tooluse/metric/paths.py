"""Where the trained networks live, without importing torch (``tooluse-add-tool`` checks a mesh and
its outputs' names before anything heavy is loaded)."""
from __future__ import annotations

import os
from pathlib import Path

from ..config import REPO_ROOT


def models_dir() -> Path:
    """``$TOOLUSE_MODELS_DIR`` if set, else the repository's ``models/``."""
    return Path(os.environ.get("TOOLUSE_MODELS_DIR", REPO_ROOT / "models"))


def model_path(task: str, tool: str, metric: str, root=None) -> Path:
    root = Path(root) if root is not None else models_dir()
    return root / task / tool / f"{metric}.pt"
