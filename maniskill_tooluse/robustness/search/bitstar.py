"""The paper's escape-energy search: OMPL's BIT* with a minimax objective.

Path cost = the highest cost (energy) of any state on the path; an edge's cost is the highest cost at
points spaced ``resolution`` apart along it (so an energy peak or an obstacle between its ends is not
missed); the goal is the escaped *region* (a sampleable goal whose samples are pre-drawn valid escaped
states). Kept as the reference method beside :mod:`.bottleneck`, which is much faster; both take the
same parts (C-space, cost field, escaped predicate, sampling box).
"""
from __future__ import annotations

import time

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from .bottleneck import CostField, SearchResult
from ..cspace import Box, ObjectCSpace


_OMPL_SEEDED = False


class _Adapter:
    """Converts between OMPL states and our state vectors for one C-space."""

    def __init__(self, space: ObjectCSpace, box: Box):
        self.space = space
        base = space.base
        if base == "r3":
            root = ob.RealVectorStateSpace(3)
        elif base == "se2":
            root = ob.SE2StateSpace()
        else:
            root = ob.SE3StateSpace()
        k = 2 if base == "se2" else 3
        b = ob.RealVectorBounds(k)
        for i in range(k):
            b.setLow(i, float(box.low[i]))
            b.setHigh(i, float(box.high[i]))
        root.setBounds(b)
        self.compound = ob.CompoundStateSpace()
        self.compound.addSubspace(root, 1.0)
        jspace = ob.RealVectorStateSpace(max(space.dof, 1))
        jb = ob.RealVectorBounds(max(space.dof, 1))
        for i in range(max(space.dof, 1)):
            lo, hi = (space.joint_bounds[i] if space.dof else (0.0, 1e-9))
            jb.setLow(i, float(lo))
            jb.setHigh(i, float(hi))
        jspace.setBounds(jb)
        self.compound.addSubspace(jspace, 0.5)

    def to_vec(self, s) -> np.ndarray:
        r, base, out = s[0], self.space.base, []
        if base == "r3":
            out = [r[0], r[1], r[2]]
        elif base == "se2":
            out = [r.getX(), r.getY(), r.getYaw()]
        else:
            q = r.rotation()
            out = [r.getX(), r.getY(), r.getZ(), q.w, q.x, q.y, q.z]
        out += [s[1][i] for i in range(self.space.dof)]
        return np.array(out, float)

    def from_vec(self, v: np.ndarray, s) -> None:
        r, base = s[0], self.space.base
        if base == "r3":
            for i in range(3):
                r[i] = float(v[i])
        elif base == "se2":
            r.setX(float(v[0]))
            r.setY(float(v[1]))
            r.setYaw(float(v[2]))
        else:
            r.setXYZ(float(v[0]), float(v[1]), float(v[2]))
            q = r.rotation()
            q.w, q.x, q.y, q.z = (float(x) for x in v[3:7])
        for i in range(self.space.dof):
            s[1][i] = float(v[self.space.n_root + i])
        if self.space.dof == 0:
            s[1][0] = 0.0


class _MinimaxObjective(ob.OptimizationObjective):
    def __init__(self, si, adapter: _Adapter, field: CostField, resolution: float, floor: float):
        super().__init__(si)
        self.a, self.field, self.res, self.floor = adapter, field, resolution, floor
        self._memo: dict[bytes, float] = {}

    def _cost(self, v):
        # BIT* asks the heuristics of the same states again and again as its queue is re-sorted
        key = v.tobytes()
        c = self._memo.get(key)
        if c is None:
            if len(self._memo) > 200000:
                self._memo.clear()
            c = self._memo[key] = float(self.field.cost(v[None])[0])
        return c

    def stateCost(self, s):
        return ob.Cost(self._cost(self.a.to_vec(s)))

    def motionCost(self, s1, s2):
        a, b = self.a.to_vec(s1), self.a.to_vec(s2)
        d = float(self.a.space.distance(a[None], b[None])[0])
        n = max(int(np.ceil(d / self.res)), 1)
        t = np.linspace(0.0, 1.0, n + 1)
        pts = self.a.space.interpolate(np.repeat(a[None], len(t), 0), np.repeat(b[None], len(t), 0), t)
        return ob.Cost(float(np.max(self.field.cost(pts))))

    def combineCosts(self, c1, c2):
        return ob.Cost(max(c1.value(), c2.value()))

    def identityCost(self):
        return ob.Cost(self.floor)

    def costToGo(self, s, goal):
        # A minimax path from s includes s: its cost is an admissible cost-to-go (the start's cost is
        # the floor). With it BIT*'s informed sampling rejects samples above the incumbent's level and
        # its queue orders edges by the energy they must reach.
        c = self._cost(self.a.to_vec(s))
        return ob.Cost(max(c, self.floor) if np.isfinite(c) else self.floor)

    def motionCostHeuristic(self, s1, s2):
        return ob.Cost(max(self._cost(self.a.to_vec(s1)), self._cost(self.a.to_vec(s2))))


class _EscapeGoal(ob.GoalSampleableRegion):
    def __init__(self, si, adapter: _Adapter, escaped, samples: np.ndarray):
        super().__init__(si)
        self.a, self.escaped, self.samples, self.i = adapter, escaped, samples, 0
        self.setThreshold(0.0)

    def isSatisfied(self, s, *args):
        return bool(self.escaped(self.a.to_vec(s)[None])[0])

    def distanceGoal(self, s):
        return 0.0 if self.isSatisfied(s) else 1.0

    def sampleGoal(self, s):
        self.a.from_vec(self.samples[self.i % len(self.samples)], s)
        self.i += 1

    def maxSampleCount(self):
        return len(self.samples)

    def couldSample(self):
        return True


def bitstar_search(space: ObjectCSpace, field: CostField, escaped, box: Box, start: np.ndarray, *,
                   time_budget: float = 3.0, resolution: float = 0.003, goal_samples: int = 20,
                   seed: int = 0) -> SearchResult:
    """Minimum-bottleneck escape with BIT*; same result type as :class:`.bottleneck.BottleneckSearch`."""
    t0 = time.perf_counter()
    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    global _OMPL_SEEDED
    if not _OMPL_SEEDED:
        # OMPL takes a seed only before its first random number in a process (later calls print an
        # error and change nothing): the first search of a process is reproducible, later ones
        # continue OMPL's stream.
        ou.RNG.setSeed(int(seed) + 1)
        _OMPL_SEEDED = True
    rng = np.random.default_rng(seed)
    start = np.asarray(start, float)
    c0 = float(field.cost(start[None])[0])
    if not np.isfinite(c0):
        raise ValueError("the start configuration is invalid (in collision)")
    a = _Adapter(space, box)
    # Goal samples: valid escaped states drawn uniformly in the box (rejection).
    goals, tries = [], 0
    while sum(len(g) for g in goals) < goal_samples and tries < 200:
        cand = space.sample_uniform(2000, box, rng)
        cand = cand[np.asarray(escaped(cand), bool)]
        if len(cand):
            cand = cand[np.isfinite(field.cost(cand))]
        goals.append(cand)
        tries += 1
    goals = np.concatenate(goals)[:goal_samples]
    if len(goals) == 0:
        raise ValueError("no valid escaped state found in the sampling box")
    si = ob.SpaceInformation(a.compound)
    obj = _MinimaxObjective(si, a, field, resolution, c0)
    si.setStateValidityChecker(lambda s: bool(np.isfinite(obj._cost(a.to_vec(s)))))
    si.setStateValidityCheckingResolution(0.01)
    si.setup()
    pdef = ob.ProblemDefinition(si)
    s = a.compound.allocState()
    a.from_vec(start, s)
    pdef.addStartState(s)
    goal = _EscapeGoal(si, a, escaped, goals)
    pdef.setGoal(goal)
    # OMPL stops at the first path whose cost beats the objective's threshold, 0 by default: with
    # energies below 0 (the tape's pulling field) BIT* returned its first solution. Only an escape
    # that never rises above the start settles the answer.
    obj.setCostThreshold(ob.Cost(c0 + 1e-9))
    pdef.setOptimizationObjective(obj)
    planner = og.BITstar(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    remaining = max(time_budget - (time.perf_counter() - t0), 0.05)
    planner.solve(remaining)
    path = None
    if pdef.hasExactSolution():
        p = pdef.getSolutionPath()
        path = np.stack([a.to_vec(p.getState(i)) for i in range(p.getStateCount())])
    if path is not None:
        d = np.linalg.norm(np.diff(space.embed(path), axis=0), axis=1)
        pts = [path[:1]]
        for i, di in enumerate(d):
            n = max(int(np.ceil(di / resolution)), 1)
            t = np.linspace(0, 1, n + 1)[1:]
            pts.append(space.interpolate(np.repeat(path[i:i + 1], n, 0), np.repeat(path[i + 1:i + 2], n, 0), t))
        bottleneck = float(np.max(field.cost(np.concatenate(pts))))
    else:
        bottleneck = np.inf
    return SearchResult(
        escaped=path is not None, bottleneck=bottleneck, start_cost=c0,
        path=path if path is not None else start[None], seconds=time.perf_counter() - t0, rounds=1,
        nodes=0, edges_checked=0, cost_evals=0, history=[(time.perf_counter() - t0, bottleneck, 0)],
    )
