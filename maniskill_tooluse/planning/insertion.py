"""Plans for tasks whose tool is fixed and whose object is carried (ScissorsHanging): the robot picks the
object, carries it to the keyframe (the release pose on the hook) and lets go.

The way onto the hook is found from the keyframe outward: the object's escape path that keeps the
most clearance from the hook, wall and table (a minimax search on minus the clearance, the PCC search
of :mod:`maniskill_tooluse.robustness.labels.label`) is a collision-free way off the hook, so reversed it is a
way on — it threads the finger ring over the hook's tip. It is straightened (shortcuts that keep
``shortcut_margin`` of clearance) and followed at a set speed. VP-STO plans the free-space transfer from
the lifted pick to the insertion path's start (fixed ends; cost = duration + clearance and reach
penalties), and a rest-to-rest pick precedes it: approach above the grasp, descend, suction on, lift.
All poses are the suction TCP's (world frame); the object is rigid in the cup at ``grasp``.
"""
from __future__ import annotations

import numpy as np

from ..geometry.transforms import euler_to_quat, invert, make_pose, matrix_to_rpy
from ..motion import TimedTrajectory
from ..robustness.search.bottleneck import BottleneckSearch
from ..robustness.collision.numba_checker import CollisionChecker
from ..robustness.labels.dataset import load_label_config
from ..robustness.problem import EscapeProblem
from .vpsto import VPSTO
from .errors import PlanningError


def pose_of(v: np.ndarray) -> np.ndarray:
    v = np.atleast_2d(v)
    return make_pose(v[:, :3], euler_to_quat(v[:, 3], v[:, 4], v[:, 5]))


class InsertionPlanner:
    def __init__(self, planner, cfg):
        self.p, self.cfg = planner, cfg
        self.spec, self.space, self.obj = planner.spec, planner.space, planner.obj_body
        self.grasp = np.asarray(cfg.grasp, float)

    # --- the keyframe's reach: the cup holding the object there ---------------------------------
    def reach(self) -> dict:
        from ..tasks.reach import ReachChecker

        checker = ReachChecker(self.spec.name)
        grasp = self.grasp
        f = lambda tv, obj: checker.check_poses(self.space.root_poses(obj) @ grasp)[1]  # noqa: E731
        return {t: f for t in self.p.tools}

    def cup_poses(self, states: np.ndarray) -> np.ndarray:
        return self.space.root_poses(np.atleast_2d(states)) @ self.grasp

    # --- the insertion path -----------------------------------------------------------------------
    def insertion_states(self, env, tool: str, key_state: np.ndarray) -> np.ndarray:
        """Object states from outside the hook's reach to the keyframe (reversed max-clearance escape)."""
        fixtures = [(b, pose) for _, b, pose in env.fixture_bodies()]
        tool_body = self.p.tool_bodies[tool]
        checker = CollisionChecker(self.obj, tool_body, fixtures)
        problem = EscapeProblem(self.spec, self.obj, tool_body, checker)
        problem.set_tool(np.zeros(len(self.spec.tool_space.variables)))
        params = load_label_config(self.spec.name).search
        params.max_evals = self.cfg.insertion_evals
        params.time_budget = 300.0
        res = BottleneckSearch(problem.space, problem.clearance_field(), problem.escaped, problem.search_box(),
                               key_state, params, np.random.default_rng(self.p.optimizer_seed)).run()
        if not res.escaped:
            raise PlanningError(f"{self.spec.name}: no collision-free way onto the {tool} was found from the "
                                f"keyframe within {self.cfg.insertion_evals} evaluations")
        path = res.path[::-1]
        self.checker = checker
        return self._shortcut(path)

    def _clear(self, states: np.ndarray) -> np.ndarray:
        return self.checker.distance(self.space.link_poses(states), self.spec.tool_space.nominal)

    def _edge_ok(self, a: np.ndarray, b: np.ndarray) -> bool:
        d = float(self.space.distance(a[None], b[None])[0])
        n = max(2, int(np.ceil(d / 0.003)) + 1)
        pts = self.space.interpolate(np.repeat(a[None], n, 0), np.repeat(b[None], n, 0), np.linspace(0, 1, n))
        return bool((self._clear(pts) >= self.cfg.shortcut_margin).all())

    def _shortcut(self, path: np.ndarray) -> np.ndarray:
        """Greedy shortcuts: from each kept state jump to the farthest later one joined by a straight,
        clear edge. The last (keyframe) state is kept; edges that were already in the path stay."""
        out, i = [path[0]], 0
        while i < len(path) - 1:
            j = len(path) - 1
            while j > i + 1 and not self._edge_ok(path[i], path[j]):
                j -= 1
            out.append(path[j])
            i = j
        return np.array(out)

    # --- timing -------------------------------------------------------------------------------------
    def _segment_time(self, a: np.ndarray, b: np.ndarray) -> float:
        dp = np.linalg.norm(b[:3, 3] - a[:3, 3])
        dr = np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1))
        return float(max(dp / self.cfg.speed, dr / self.cfg.angular_speed, 0.05))

    def transfer(self, start: np.ndarray, end: np.ndarray, key_joints: np.ndarray, dt: float):
        """VP-STO between two cup poses in (x, y, z, roll, pitch, yaw): fixed ends, cost = duration +
        clearance penalty (object vs hook, wall, table) + reach penalty."""
        from ..tasks.reach import ReachChecker

        q0, q1 = np.concatenate([start[:3, 3], matrix_to_rpy(start)]), np.concatenate([end[:3, 3], matrix_to_rpy(end)])
        q1[3:] = q0[3:] + (q1[3:] - q0[3:] + np.pi) % (2 * np.pi) - np.pi   # turn the short way
        c = self.cfg
        vp = VPSTO(q0, q1, v_max=c.v_max, a_max=c.a_max, n_via=c.n_via, n_eval=40, pop_size=c.popsize,
                   sigma0=c.sigma0, seed=self.p.optimizer_seed)
        reach = ReachChecker(self.spec.name)
        inv_grasp = invert(self.grasp)
        joints = np.asarray(key_joints, float).reshape(-1)

        def cost(traj):
            p, n, _ = traj.q.shape
            cups = pose_of(traj.q.reshape(-1, 6))
            roots = cups @ inv_grasp
            states = np.concatenate([roots[:, :3, 3], _quat(roots)], 1)
            if self.space.dof:
                states = np.concatenate([states, np.repeat(joints[None], len(states), 0)], 1)
            clear = self._clear(states).reshape(p, n)
            pen = np.maximum(0.0, c.clearance - clear).sum(axis=1)
            sub = cups.reshape(p, n, 4, 4)[:, :: max(1, n // 8)].reshape(-1, 4, 4)
            rv = reach.check_poses(sub)[1].reshape(p, -1).sum(axis=1)
            return traj.T + 100.0 * pen + 10.0 * rv

        best, hist = vp.optimize(cost, c.iterations)
        # Resample the best trajectory at the control period.
        times = np.arange(0.0, best.T[0] + 1e-9, dt)
        s = np.clip(times / best.T[0], 0, 1)
        q = np.stack([np.interp(s, best.phase, best.q[0, :, i]) for i in range(6)], 1)
        return pose_of(q), hist

    # --- the whole carry --------------------------------------------------------------------------------
    def plan(self, env, key) -> tuple[TimedTrajectory, dict]:
        c, dt = self.cfg, 1.0 / float(self.spec.control_freq)
        root, joints = env.object_state()
        grasp_pose = root @ self.grasp
        up = np.eye(4)
        up[2, 3] = c.approach
        above = up @ grasp_pose
        lifted = grasp_pose.copy()
        lifted[2, 3] += c.lift
        states = self.insertion_states(env, key.tool, key.obj_state)
        path = self.cup_poses(states)
        transfer, hist = self.transfer(lifted, path[0], self.space.joints(key.obj_state[None])[0] if self.space.dof else [], dt)
        # Pick: above -> grasp (suction on) -> lifted, rest to rest.
        pick = TimedTrajectory.through_keyframes(np.stack([above, grasp_pose, grasp_pose, lifted]),
                                                 [c.pick_duration, 0.3, c.pick_duration], dt, frame="tcp")
        t_on = pick.times[np.argmin(np.abs(pick.times - (c.pick_duration + 0.15)))]
        ins_durations = [self._segment_time(a, b) for a, b in zip(path[:-1], path[1:])]
        insertion = TimedTrajectory.through_keyframes(path, ins_durations, dt, frame="tcp") if len(path) > 1 else None
        settle = max(1, int(round(c.settle / dt)))
        poses = [pick.poses, transfer[1:]]
        if insertion is not None:
            poses.append(insertion.poses[1:])
        poses = np.concatenate(poses)
        t_off = (len(poses) - 1) * dt
        poses = np.concatenate([poses, np.repeat(poses[-1:], settle, 0)])
        times = np.arange(len(poses)) * dt
        traj = TimedTrajectory(times, poses, "tcp", None, [(t_on, "suction_on"), (t_off, "suction_off")])
        info = {"insertion_waypoints": len(path), "transfer_cost": hist[-1] if hist else None,
                "release_time": t_off, "duration": float(times[-1])}
        return traj, info


def _quat(poses: np.ndarray) -> np.ndarray:
    from ..geometry.transforms import matrix_to_quat

    return matrix_to_quat(poses[:, :3, :3])
