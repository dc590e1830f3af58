"""Settled keyframes (``planner.keyframe.settle`` in a task's config).

Keyframe optimization moves the object's configuration freely within the labels' sampling box. In a
15-dimensional C-space (the fish) almost all of that box is states no object would rest in, and the
network, trained where objects do rest, extrapolates there: the FishScooping keyframes it rated 34-52 mJ
with the fish a few millimetres above the blade were labelled 0 mJ. So the best ``candidates`` feasible
keyframes of every tool (at least ``spacing`` apart in the tool's configuration) are dropped onto their
tool in the simulator exactly as the labels' settled starts are (:mod:`..robustness.labels.settling`: raised by
``drop``, simulated for ``duration`` with the scene's fixtures, lifted clear of the tool), scored again
where they came to rest, and each tool's best settled keyframe replaces its unsettled one. Tool choice
then compares settled keyframes. A resting object touches its tool, so the tool margin of the search
is not asked of it; the other constraints (fixtures, reach, anchor) are. A tool none of whose candidates
comes to rest as a feasible keyframe is infeasible.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..robustness.labels.settling import Settle, Settler
from .keyframe import KeyframeOptimizer, KeyframeResult


@dataclass(frozen=True)
class KeyframeSettle:
    candidates: int      # keyframes tried per tool, best score first
    spacing: float       # fraction of each tool variable's bounds between two of them
    settle: Settle       # the drop (m) and how long it is simulated (s); every candidate is dropped


@lru_cache(maxsize=None)
def _settler(task: str, tool: str, settle: Settle) -> Settler:
    """One settler per process and (task, tool, settle): its scene takes seconds to build and is
    rebuilt before every drop anyway, so sharing it keeps drops independent of each other."""
    from ..geometry.registry import load_object, load_tool
    from ..robustness.problem import EscapeProblem
    from ..tasks.spec import load_task

    spec = load_task(task)
    return Settler(EscapeProblem(spec, load_object(spec.object), load_tool(tool)), settle)


def settle_keyframes(opt: KeyframeOptimizer, objective, cfg: KeyframeSettle) -> KeyframeResult:
    """``opt``'s result with every tool's keyframe replaced by its best settled candidate (in place on
    ``opt.per_tool``; ``unsettled_value`` and ``settled`` record what settling did)."""
    task = opt.space.spec.name
    for i, tool in enumerate(opt.space.tools):
        best = opt.per_tool[tool]
        best.unsettled_value = best.value if best.feasible else None
        settler = _settler(task, tool, cfg.settle)
        rested = []
        tried = opt.candidates(tool, cfg.candidates, cfg.spacing)
        for _, tv, state in tried:
            rest, ok = settler.drop(tv, state)
            if ok:
                rested.append((tv, rest))
        best.settled = 0
        rejected = {"settling": len(tried) - len(rested)}
        if rested:
            tv = np.stack([r[0] for r in rested])
            states = np.stack([r[1] for r in rested])
            score, viol = objective(np.full(len(rested), i), tv, states, margin=0.0)
            ok = np.flatnonzero(np.asarray(viol) <= 0)
            best.settled = int(len(ok))
            if len(ok):
                j = ok[np.argmax(np.asarray(score)[ok])]
                best.value, best.tool_values, best.obj_state = float(score[j]), tv[j].copy(), states[j].copy()
                best.feasible = True
                continue
            # came to rest, but where a constraint rejects them
            for c, v in (getattr(objective, "last_parts", None) or {}).items():
                rejected[c] = int((np.asarray(v) > 0).sum())
        if best.feasible:   # no candidate came to rest as a feasible keyframe
            best.feasible, best.value = False, -np.inf
            best.rejected, best.rejected_of = rejected, len(tried)
    return opt.result()
