"""The index of a calibration capture (``capture.yaml``: each view's image, timestamp, joints and flange
pose), read by the capture, the calibration and the folder camera alike."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..geometry.transforms import make_pose

CAPTURE_FILE = "capture.yaml"


def load_capture_index(folder: str | Path) -> dict:
    """``capture.yaml`` of ``folder`` parsed (views with ``image``, ``timestamp`` s, ``joints`` rad,
    ``flange_in_base`` 4x4); ValueError naming the file and the view when something is missing."""
    from ..config import ConfigError, load_yaml
    from ..execution.rig import _quantities, _quantity

    path = Path(folder) / CAPTURE_FILE
    c = load_yaml(path)
    views = []
    for node in c.nodes("views"):
        image = node.req("image", str)
        t = _quantity(node, "timestamp", "time", minimum=-1e12)
        joints = node.opt("joints", None, "strs")
        q = np.array(_quantities(node, "joints", "angle", len(joints))) if joints else None
        pose = node.node("flange_in_base", optional=True)
        if pose is None:
            raise ConfigError(path, node.key("flange_in_base"), f"view {image} has no robot pose")
        p = _quantities(pose, "p", "length", 3)
        qq = pose.req("q_wxyz", "vec", length=4)
        pose.done()
        if abs(np.linalg.norm(qq) - 1) > 1e-4:
            raise ConfigError(path, pose.key("q_wxyz"), f"{qq} is not a unit quaternion")
        node.opt("corners", 0, int)
        node.done()
        views.append({"image": image, "timestamp": t, "joints": q, "flange_in_base": make_pose(p, qq)})
    for k in ("rig", "camera", "frame", "skipped", "provenance"):
        c.opt(k, None, Any)
    c.done()
    return {"file": str(path), "views": views}
