"""The VLM method's tool selection: one run (:func:`select_tool`) and a study of several runs
(:func:`vlm_selection`) in the shape of the planner studies' tool selection (``tool_selection`` in
evaluation/study.py), with the paper's Table I beside it (:func:`table_rows`).

The VLM only chooses the tool. The plan that follows is NoRob's with the candidates restricted to that
tool (the planner's keyframe search and trajectory optimization with β = 0): the paper says no more
about how the VLM's choice is executed.
"""
from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import numpy as np

from .client import Reply, Request, ask
from .config import VLMConfig, load_vlm_config

PLANNER_METHOD = "norob"
"""The planner method that executes the VLM's choice (restricted to the chosen tool)."""


def build_request(task: str, cfg: VLMConfig, image: bytes | str | Path | None = None) -> Request:
    """The question of ``task``: the drawn scene (or ``image``: PNG bytes or a file, e.g. a photo of the
    rig) and the filled prompt."""
    from .prompt import build_prompt
    from .scene import draw_scene, load_scene

    scene = load_scene(task)
    if image is None:
        png = draw_scene(scene, cfg)
    elif isinstance(image, (str, Path)):
        p = Path(image)
        if not p.is_file():
            raise FileNotFoundError(f"no image at {p}")
        png = p.read_bytes()
    else:
        png = bytes(image)
    if not png.startswith(b"\x89PNG"):
        raise ValueError("the image must be a PNG file")
    prompt = build_prompt(scene, cfg)
    return Request(scene.spec.name, prompt.tools, prompt.text, png, prompt.schema)


def select_tool(task: str, run_index: int = 0, cfg: VLMConfig | None = None, *, request: Request | None = None,
                offline: bool = False) -> tuple[str, dict[str, float], Reply]:
    """Run ``run_index`` of the VLM's tool choice for ``task``: ``(tool, confidences per candidate, reply)``
    (``reply.answer`` has the reasoning and the plan sketch, ``reply.cached`` says whether it came from
    the cache). ``request`` reuses a built question (drawing the scene takes seconds). Raises
    :class:`~.client.VLMError` (one line) when there is no endpoint, it fails, or the answer is invalid."""
    cfg = cfg or load_vlm_config()
    request = request or build_request(task, cfg)
    reply = ask(request, cfg, run_index, offline=offline)
    return reply.answer.tool, dict(reply.answer.confidences), reply


def vlm_selection(task: str, runs: int, seed: int = 0, cfg: VLMConfig | None = None, *, offline: bool = False,
                  request: Request | None = None, on_reply=None) -> dict:
    """Runs ``seed`` … ``seed + runs − 1`` of :func:`select_tool`, summarized as the planner studies'
    tool selection is (``runs``, ``frequency``, ``values``, ``chosen``, ``plan_seed``; a run's ``value``
    is the chosen tool's confidence) plus ``confidence`` (mean and std over runs per tool, std with
    ddof 0), ``highest_mean`` and the model. Stops at the first failing run (re-running asks only the runs
    not yet in the cache). ``on_reply(reply)`` is called after every run."""
    if runs < 1:
        raise ValueError(f"the VLM's tool selection needs at least 1 run, got {runs}")
    cfg = cfg or load_vlm_config()
    request = request or build_request(task, cfg)
    tools = list(request.tools)
    records = []
    for s in range(seed, seed + runs):
        t0 = time.perf_counter()
        tool, conf, reply = select_tool(request.task, s, cfg, request=request, offline=offline)
        records.append({"seed": s, "tool": tool, "value": conf[tool], "per_tool": conf,
                        "feasible": {t: True for t in tools}, "unsettled": {t: None for t in tools},
                        "seconds": time.perf_counter() - t0, "cached": reply.cached, "key": reply.key,
                        "record": None if reply.record is None else str(reply.record),
                        "chosen_is_most_confident": reply.answer.chosen_is_most_confident,
                        "reasoning": reply.answer.reasoning, "plan_sketch": list(reply.answer.plan_sketch)})
        if on_reply is not None:
            on_reply(reply)
    freq = Counter(r["tool"] for r in records)
    counts = {t: int(freq.get(t, 0)) for t in tools}
    counts["none feasible"] = 0
    conf = {t: np.array([r["per_tool"][t] for r in records], float) for t in tools}
    values = {t: {"feasible_runs": len(v), "mean": float(v.mean()), "std": float(v.std()), "max": float(v.max())}
              for t, v in conf.items()}
    chosen = max(tools, key=lambda t: (counts[t], -tools.index(t)))
    return {"method": "vlm", "model": cfg.endpoint.model, "runs": records, "frequency": counts, "values": values,
            "confidence": {t: {"mean": values[t]["mean"], "std": values[t]["std"]} for t in tools},
            "chosen": chosen, "plan_seed": next(r["seed"] for r in records if r["tool"] == chosen),
            "highest_mean": max(tools, key=lambda t: (values[t]["mean"], -tools.index(t))),
            "planner_method": PLANNER_METHOD, "seconds": float(sum(r["seconds"] for r in records))}


def table_rows(task: str, selection: dict, cfg: VLMConfig) -> list[dict]:
    """Table I for ``task``: per candidate (task order) ours (mean, std) and the paper's (or None)."""
    paper = cfg.paper.get(task, {})
    return [{"tool": t, "mean": v["mean"], "std": v["std"], "paper": paper.get(t)}
            for t, v in selection["confidence"].items()]
