"""The planner of the paper, end to end for one scene: keyframe optimization over all candidate tools
(Eq. 3), then trajectory optimization through the keyframe with the chosen tool (Eq. 4).

The scene is the task's environment reset with ``seed`` (the object's start pose comes from it). The
method decides the robustness term: ``mee`` (ours), ``pcc`` (partial caging clearance) or ``norob``
(β = 0 and no robustness in keyframe selection: any feasible keyframe). Budgets come from the task's
``planner`` section and may be scaled down for tests.

Rollout-based plans end with an execution check (``check_candidates`` in the task's trajectory section;
not in the paper): the lowest-cost VP-STO candidates (the best of each iteration) are executed, in cost
order, the way the plan's consumer executes it (the ``check`` it passes), and the first that succeeds is
the plan. Rollouts are robot-less and reuse their scenes, so an outcome decided by millimetres (a fish barely
on the blade) can differ from the execution's.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigNode
from ..geometry.registry import load_object, load_tool
from ..robustness.cspace import ObjectCSpace
from ..robustness.labels.settling import Settle
from ..tasks.spec import POSE_DIMENSIONS, load_task
from .keyframe import KeyframeOptimizer, KeyframeResult, KeyframeSpace
from .objective import METHODS, Anchor, KeyframeObjective
from .settled_keyframe import KeyframeSettle, settle_keyframes
from .trajectory import TrajectoryOptimizer, TrajectoryPlan, TrajectorySetup


@dataclass
class KeyframeConfig:
    object: str
    iterations: int
    popsize: int
    sigma0: float
    polish: int
    margin: float
    anchor_axes: tuple = ()
    anchor_tolerance: np.ndarray | float = 0.0   # per anchored axis (m)
    fixture_margin: float = -5e-4    # clearance (m) kept from table/block/wall; negative = contact allowed
    settle: KeyframeSettle | None = None   # settled keyframes (see :mod:`.settled_keyframe`)


@dataclass
class InsertionConfig:
    """ScissorsHanging-style plans: release at the keyframe after a reversed clearance-maximizing escape
    path, reached from the pick by a VP-STO transfer (see :mod:`.insertion`)."""
    grasp: np.ndarray
    insertion_evals: int
    shortcut_margin: float
    speed: float
    angular_speed: float
    approach: float
    lift: float
    pick_duration: float
    settle: float
    n_via: int
    popsize: int
    iterations: int
    sigma0: float
    v_max: np.ndarray
    a_max: np.ndarray
    clearance: float


@dataclass
class TrajectoryConfig:
    start: str
    keyframe_phase: float
    free_end: bool
    goal_kind: str
    goal_target: np.ndarray
    n_via: int
    popsize: int
    iterations: int
    steps: int
    sigma0: float
    v_max: np.ndarray
    a_max: np.ndarray
    beta: float
    weights: dict
    rollout_sim_freq: float
    start_offset: dict = field(default_factory=dict)   # behind_object: gap (m), z (m), pitch (rad)
    check_candidates: int = 0        # executed before one is chosen (see Planner); 0: the best cost, unchecked


GOAL_KINDS = ("root_xy", "com")
#: The field of the task's parsed goal (tasks/goals.py) that holds s_obj^G of each goal kind: the planner's
#: target is the one the environment measures its distance to (one place for the setting).
GOAL_TARGETS = {"root_xy": "target", "com": "target_com"}
START_KINDS = ("keyframe", "behind_object")


def _load_insertion(node: ConfigNode, t: ConfigNode) -> InsertionConfig:
    from ..tasks.spec import pose_from_node

    grasp = pose_from_node(node.node("grasp"))
    pick = t.node("pick")
    cfg = InsertionConfig(
        grasp=grasp, insertion_evals=t.req("insertion_evals", int, min=1000),
        shortcut_margin=t.req("shortcut_margin", float, min=0, dim="length"),
        speed=t.req("speed", float, min=1e-3, dim="speed"),
        angular_speed=t.req("angular_speed", float, min=1e-3, dim="angular_speed"),
        approach=pick.req("approach", float, min=0, dim="length"),
        lift=pick.req("lift", float, min=0, dim="length"), pick_duration=pick.req("duration", float, min=0.1, dim="time"),
        settle=t.req("settle", float, min=0, dim="time"), n_via=t.req("n_via", int, min=1),
        popsize=t.req("popsize", int, min=4),
        iterations=t.req("iterations", int, min=1), sigma0=t.req("sigma0", float, min=1e-6),
        v_max=np.array(t.req("v_max", "vec", length=6, min=1e-6, dim=["speed"] * 3 + ["angular_speed"] * 3)),
        a_max=np.array(t.req("a_max", "vec", length=6, min=1e-6, dim=["acceleration"] * 3 + ["angular_acceleration"] * 3)),
        clearance=t.req("clearance", float, min=0, dim="length"))
    pick.done()
    return cfg


def load_planner_config(spec) -> tuple[KeyframeConfig, "TrajectoryConfig | InsertionConfig"]:
    node = spec.section("planner")
    k = node.node("keyframe")
    anchor = k.node("anchor", optional=True)
    axes, tol = (), 0.0
    if anchor is not None:
        names = anchor.req("axes", "strs", choices=("x", "y", "z"))
        axes = tuple("xyz".index(a) for a in names)
        raw = anchor.data.get("tolerance")
        tol = np.array(anchor.req("tolerance", "vec", length=len(axes), min=0, dim="length") if isinstance(raw, list)
                       else [anchor.req("tolerance", float, min=0, dim="length")] * len(axes))
        anchor.done()
    obj = k.req("object", str, choices=("fixed", "free"))
    settle = None
    st = k.node("settle", optional=True)
    if st is not None:
        if obj != "free":
            raise st.error("candidates", "settled keyframes need `object: free` (a fixed object is not dropped)")
        settle = KeyframeSettle(candidates=st.req("candidates", int, min=1), spacing=st.opt("spacing", 0.02, float, min=0),
                                settle=Settle(1.0, st.req("drop", float, min=0, dim="length"),
                                              st.req("duration", float, min=1e-3, dim="time")))
        st.done()
    kc = KeyframeConfig(object=obj, iterations=k.req("iterations", int, min=1),
                        popsize=k.req("popsize", int, min=4), sigma0=k.req("sigma0", float, min=1e-6),
                        polish=k.opt("polish", 0, int, min=0), margin=k.opt("margin", 1e-3, float, min=0, dim="length"),
                        anchor_axes=axes, anchor_tolerance=tol,
                        fixture_margin=k.opt("fixture_margin", -5e-4, float, dim="length"), settle=settle)
    k.done()
    t = node.node("trajectory")
    if t.opt("kind", "rollout", str, choices=("rollout", "insertion")) == "insertion":
        ic = _load_insertion(node, t)
        t.done()
        node.done()
        return kc, ic
    goal = t.node("goal")
    kind = goal.req("kind", str, choices=GOAL_KINDS)
    goal.done()
    target = getattr(spec.goal, GOAL_TARGETS[kind], None)
    if target is None:
        raise t.error("goal", f"kind {kind!r} needs the task's goal.{GOAL_TARGETS[kind]}")
    target = np.array(target)
    n_var = len(spec.tool_space.variables)
    turns = [POSE_DIMENSIONS[v.name] == "angle" for v in spec.tool_space.variables]
    v_dim = ["angular_speed" if a else "speed" for a in turns]
    a_dim = ["angular_acceleration" if a else "acceleration" for a in turns]
    start = t.req("start", str, choices=START_KINDS)
    offset = {}
    if start == "behind_object":
        off = t.node("start_offset")
        offset = {"gap": off.req("gap", float, min=0, dim="length"), "z": off.opt("z", 0.0, float, dim="length"),
                  "pitch": off.opt("pitch", 0.0, float, dim="angle")}
        off.done()
    w = t.node("weights")
    weights = {n: w.opt(n, 1.0, float, min=0) for n in ("goal", "key_tool", "key_obj")}
    w.done()
    tc = TrajectoryConfig(
        start=start, keyframe_phase=t.req("keyframe_phase", float, min=0, max=1), free_end=t.req("free_end", bool),
        goal_kind=kind, goal_target=target, n_via=t.req("n_via", int, min=1), popsize=t.req("popsize", int, min=4),
        iterations=t.req("iterations", int, min=1), steps=t.req("steps", int, min=2), sigma0=t.req("sigma0", float, min=1e-6),
        v_max=np.array(t.req("v_max", "vec", length=n_var, min=1e-6, dim=v_dim)),
        a_max=np.array(t.req("a_max", "vec", length=n_var, min=1e-6, dim=a_dim)),
        beta=t.req("beta", float, min=0), weights=weights,
        rollout_sim_freq=t.req("rollout_sim_freq", float, min=10, dim="frequency"),
        start_offset=offset, check_candidates=t.opt("check_candidates", 0, int, min=0))
    t.done()
    node.done()
    return kc, tc


@dataclass
class Plan:
    """A plan for one scene: the chosen tool, its keyframe, and the time-parameterized trajectory an
    executor runs (``timed``: tool-frame poses for the Panda tasks, suction-TCP poses with suction
    events for ScissorsHanging). ``trajectory`` holds the VP-STO details of rollout-based plans."""
    task: str
    method: str
    seed: int
    tool: str
    keyframe: KeyframeResult
    timed: "TimedTrajectory"
    trajectory: TrajectoryPlan | None
    start_state: dict | None
    info: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)   # seconds per stage

    @property
    def tool_values(self) -> dict:
        """Best keyframe value found for every tool (the tool-selection report)."""
        return {t: b.value for t, b in self.keyframe.per_tool.items()}


def goal_distance(kind: str, target: np.ndarray, obj_body):
    if kind == "root_xy":
        return lambda roots, joints: np.linalg.norm(roots[:, :2, 3] - target, axis=1)

    def com_distance(roots, joints):
        lp = obj_body.fk(roots, joints if obj_body.dof else None)
        return np.linalg.norm(obj_body.com(lp) - target, axis=1)
    return com_distance


class Planner:
    @property
    def optimizer_seed(self) -> int:
        return self.seed if self.opt_seed is None else self.opt_seed

    def __init__(self, task: str, method: str = "mee", *, tools: list[str] | None = None, seed: int = 0,
                 workers: int = 1, progress: bool = False, budget_scale: float = 1.0, keyframe_scale: float = 1.0,
                 models: dict | None = None,
                 reach: dict | None = None, use_reach: bool = True, check=None, place_object=None):
        self.spec = load_task(task)
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; allowed: {', '.join(METHODS)}")
        # ``check(tool, start_state, timed) -> (success, reason)``: executes a rollout-based plan's
        # candidates before one is chosen (see ``plan``; ``execution.sim.PlanCheck``); None: unchecked.
        self.check = check
        # ``place_object(env)``: puts the object where it really is (a pose source: a rig's measurement)
        # in the planning scene, instead of the reset seed's placement; None: the seed's.
        self.place_object = place_object
        self.method, self.seed, self.workers, self.progress = method, seed, workers, progress
        # ``seed`` fixes the scene (the object's start pose); ``opt_seed`` the optimizers' randomness. They
        # are the same unless a caller re-plans the same scene with another optimizer seed.
        self.opt_seed: int | None = None
        self.tools = [self.spec.check_tool(t) for t in (tools or self.spec.tools)]
        self.kc, self.tc = load_planner_config(self.spec)
        # The budget scale shrinks the trajectory optimization (its rollouts are what costs); the keyframe
        # search (≈2000 metric queries, ~1.5 s) keeps its configured budget unless keyframe_scale is given.
        for c, scale in ((self.kc, keyframe_scale), (self.tc, budget_scale)):
            if scale != 1.0:
                for n in ("iterations", "popsize"):
                    setattr(c, n, max(4 if n == "popsize" else 1, int(round(getattr(c, n) * scale))))
        self.obj_body = load_object(self.spec.object)
        os_ = self.spec.object_space
        self.space = ObjectCSpace(self.obj_body, os_.base, os_.z, os_.joint_bounds)
        self.tool_bodies = {t: load_tool(t) for t in self.tools}
        self._models = models
        self._reach = reach
        self.use_reach = use_reach

    # --- pieces -------------------------------------------------------------------------------
    def models(self) -> dict | None:
        if self.method == "norob":
            return None
        if self._models is None:
            from ..metric.query import RobustnessModel

            self._models = {t: RobustnessModel.for_pair(self.spec.name, t, self.method) for t in self.tools}
        return self._models

    def reach(self) -> dict:
        if not self.use_reach:
            return {}
        if self._reach is None and isinstance(self.tc, InsertionConfig):
            from .insertion import InsertionPlanner

            self._reach = InsertionPlanner(self, self.tc).reach()
        if self._reach is None:
            from ..robots.description import load_robot
            from ..tasks.reach import ReachChecker

            # The description's plan_reach tolerance is stricter than the executor's reach tolerance, so
            # that a planned path keeps a margin.
            tol = load_robot(self.spec.robot).plan_reach_tolerance
            checkers = {t: ReachChecker(self.spec.name, t, tolerance=tol) for t in self.tools}
            self._reach = {t: (lambda tv, obj, c=c: c(tv)[1]) for t, c in checkers.items()}
        return self._reach

    def scene(self, tool: str):
        from ..tasks.direct import make_direct_env

        env = make_direct_env(self.spec.name, tool, self.seed)
        if self.place_object is not None:
            self.place_object(env)
        return env

    # --- stages -------------------------------------------------------------------------------
    def keyframe(self, env) -> KeyframeResult:
        root, joints = env.object_state()
        obj_state = self.space.from_pose(root, joints if self.space.dof else None)
        fixed = obj_state if self.kc.object == "fixed" else None
        anchor = None
        if self.kc.anchor_axes:
            anchor = Anchor(self.kc.anchor_axes, root[:3, 3].copy(), self.kc.anchor_tolerance)
        space = KeyframeSpace(self.spec, self.tools, self.space,
                              {t: b.info["frames"]["work"] for t, b in self.tool_bodies.items()}, fixed,
                              joint_bounds=self._keyframe_joint_bounds(), anchor=anchor)
        objective = KeyframeObjective(self.spec, self.tools, self.method, self.space, self.obj_body,
                                      self.tool_bodies, env.fixture_bodies(), self.models(), self.reach(),
                                      self.kc.margin, anchor, contact_tolerance=-self.kc.fixture_margin,
                                      support=fixed is not None,
                                      tool_fixtures=[f for f in env.fixture_bodies() if f[0] in self.spec.escape.fixtures])
        opt = KeyframeOptimizer(space, objective, popsize=self.kc.popsize, sigma0=self.kc.sigma0, seed=self.optimizer_seed)
        result = opt.run(self.kc.iterations, progress=self.progress, polish=self.kc.polish)
        if self.kc.settle is not None:
            result = settle_keyframes(opt, objective, self.kc.settle)
        return result

    def _keyframe_joint_bounds(self):
        js = self.spec.object_space.joint_sample
        jb = self.space.joint_bounds.copy()
        if js is not None and len(jb):
            jb[:, 0], jb[:, 1] = np.maximum(jb[:, 0], js[0]), np.minimum(jb[:, 1], js[1])
        return jb

    def trajectory_setup(self, env, key: KeyframeResult) -> tuple[TrajectorySetup, dict]:
        """Place the scene at the trajectory's start and describe the optimization."""
        tc = self.tc
        lo = np.array([v.low for v in self.spec.tool_space.variables])
        hi = np.array([v.high for v in self.spec.tool_space.variables])
        key_tool = np.asarray(key.tool_values, float)
        root, joints = env.object_state()
        if tc.start == "keyframe":
            q0 = key_tool
        else:
            q0 = self._behind_object(key, root, joints)
        q0 = np.clip(q0, lo, hi)
        env.set_driven_target(q0, 1)
        env.step_physics(1)
        env.set_object_state(root, joints if self.space.dof else None)
        start = env.get_state_dict()
        key_obj = None
        if tc.keyframe_phase > 0 and key.obj_state is not None:
            key_obj = self.space.root_poses(key.obj_state[None])[0, :3, 3]
        # CMA-ES mean of a free end: move the tool as far as the object must go.
        qT = key_tool.copy() if tc.keyframe_phase > 0 else q0.copy()
        if tc.free_end:
            names = self.spec.tool_space.names
            obj_now = root[:3, 3] if tc.goal_kind == "root_xy" else self.obj_body.com(self.space.link_poses(
                self.space.from_pose(root, joints if self.space.dof else None)[None]))[0]
            for i, axis in enumerate("xyz"[: len(tc.goal_target)]):
                if axis in names:
                    qT[names.index(axis)] += tc.goal_target[i] - obj_now[i]
            qT = np.clip(qT, lo, hi)
        setup = TrajectorySetup(
            q0=q0, qT=qT, free_end=tc.free_end, v_max=tc.v_max, a_max=tc.a_max, scale=np.maximum(hi - lo, 1e-6),
            goal=goal_distance(tc.goal_kind, tc.goal_target, self.obj_body), keyframe_phase=tc.keyframe_phase,
            keyframe_tool=key_tool if tc.keyframe_phase > 0 else None, keyframe_obj=key_obj, n_via=tc.n_via,
            popsize=tc.popsize, iterations=tc.iterations, steps=tc.steps, sigma0=tc.sigma0,
            beta=0.0 if self.method == "norob" else tc.beta, w_goal=tc.weights["goal"],
            w_key_tool=tc.weights["key_tool"], w_key_obj=tc.weights["key_obj"], seed=self.optimizer_seed, low=lo, high=hi,
            reach=self._path_reach(key.tool))
        return setup, start

    def _path_reach(self, tool: str):
        """Reach violation of tool configurations along a candidate path (None without a reach check)."""
        f = self.reach().get(tool)
        if f is None:
            return None
        return lambda tv: f(tv, None)

    def _behind_object(self, key: KeyframeResult, root, joints) -> np.ndarray:
        """Tool start on the table with its leading edge (its foremost point low down, tool frame +x)
        ``gap`` behind the object's rearmost point, at height ``z`` and pitch ``pitch``."""
        off = self.tc.start_offset
        names = self.spec.tool_space.names
        q0 = np.asarray(key.tool_values, float).copy()
        verts = np.concatenate([p.mesh[0] for _, p in self.tool_bodies[key.tool].pieces])
        edge = float(verts[verts[:, 2] < 0.02, 0].max())
        lp = self.space.link_poses(self.space.from_pose(root, joints if self.space.dof else None)[None])[0]
        obj_pts = np.concatenate([lp[li, :3, :3] @ p.mesh[0].T + lp[li, :3, 3:4] for li, p in self.obj_body.pieces], 1)
        values = {"x": float(obj_pts[0].min()) - off["gap"] - edge, "y": float(root[1, 3]), "z": off["z"],
                  "pitch": off["pitch"], "roll": 0.0, "yaw": 0.0}
        for i, n in enumerate(names):
            q0[i] = values[n]
        return q0

    def trajectory(self, env, key: KeyframeResult) -> tuple[TrajectoryPlan, dict, list[TrajectoryPlan]]:
        """VP-STO through the keyframe: (best plan, start state, candidates for the execution check)."""
        from .rollout import Rollouts

        setup, start = self.trajectory_setup(env, key)
        model = None if self.method == "norob" else self.models()[key.tool]
        robustness = None if model is None else (lambda tv, st: model(tv, st).unified)
        # Rollouts run in their own (robot-less) scene, started from the planning scene's state.
        with Rollouts(self.spec.name, key.tool, self.seed, self.workers, sim_freq=self.tc.rollout_sim_freq) as ro:
            opt = TrajectoryOptimizer(setup, ro, start, self.space, robustness)
            best = opt.run(progress=self.progress)
        return best, start, opt.ranked(max(1, self.tc.check_candidates))

    def timed(self, traj: TrajectoryPlan):
        """The executor's trajectory of a VP-STO plan (tool values clipped to the task's bounds)."""
        from ..motion import TimedTrajectory

        lo = np.array([v.low for v in self.spec.tool_space.variables])
        hi = np.array([v.high for v in self.spec.tool_space.variables])
        return TimedTrajectory.from_tool_values(self.spec, traj.times, np.clip(traj.values, lo, hi))

    def checked(self, tool: str, start: dict, candidates: list[TrajectoryPlan]):
        """The first of ``candidates`` (lowest cost first) whose execution by ``self.check`` succeeds
        (executed as the plan's consumer will; see ``execution.sim.PlanCheck``). Rollouts are robot-less
        and reuse their scenes (PhysX contact caches); for a fish barely on the blade that can decide the
        outcome, so the chosen plan is one seen to work. Returns (plan, timed trajectory, check info);
        with none succeeding, the lowest-cost candidate and ``passed`` None."""
        tried, first = [], None
        for i, cand in enumerate(candidates):
            timed = self.timed(cand)
            first = first or timed
            ok, why = self.check(tool, start, timed)
            tried.append({"cost": cand.cost, "success": bool(ok), **({"reason": why} if why else {})})
            if ok:
                return cand, timed, {"passed": i, "tried": tried}
        return candidates[0], first, {"passed": None, "tried": tried}

    def plan(self) -> Plan:
        t0 = time.perf_counter()
        env = self.scene(self.tools[0])
        t1 = time.perf_counter()
        key = self.keyframe(env)
        t2 = time.perf_counter()
        if not key.feasible:
            from .errors import PlanningError

            why = "; ".join(f"{t}: {b.reason() or 'infeasible'}" for t, b in key.per_tool.items())
            err = PlanningError(f"{self.spec.name}: no feasible keyframe for any of {', '.join(self.tools)} ({why}); "
                                "try more iterations or other tools")
            err.rejected = {t: {"rejected": b.rejected, "of": b.rejected_of, "reason": b.reason()}
                            for t, b in key.per_tool.items()}
            raise err
        if key.tool != self.tools[0]:
            env.reset(seed=self.seed, options={"tool": key.tool})
            if self.place_object is not None:
                self.place_object(env)
        timings = {}
        if isinstance(self.tc, InsertionConfig):
            from .insertion import InsertionPlanner

            timed, info = InsertionPlanner(self, self.tc).plan(env, key)
            traj, start = None, None
        else:
            traj, start, candidates = self.trajectory(env, key)
            check = None
            t_check = time.perf_counter()
            if self.check is not None and self.tc.check_candidates and candidates:
                traj, timed, check = self.checked(key.tool, start, candidates)
            else:
                timed = self.timed(traj)
            timings["check"] = time.perf_counter() - t_check
            info = {"duration": traj.duration, "cost": traj.cost, **traj.terms}
            if check is not None:
                info.update(check_tried=len(check["tried"]), check_passed=-1 if check["passed"] is None else check["passed"])
                info["check"] = check
        t3 = time.perf_counter()
        timings = {"scene": t1 - t0, "keyframe": t2 - t1, "trajectory": t3 - t2 - timings.get("check", 0.0), **timings}
        return Plan(self.spec.name, self.method, self.seed, key.tool, key, timed, traj, start, info, timings)
