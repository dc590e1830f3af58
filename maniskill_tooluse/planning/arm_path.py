"""Arm joint paths for a commanded frame's trajectory, and their retiming: what turns a planned
:class:`~maniskill_tooluse.motion.TimedTrajectory` of world poses into joint targets an executor follows.

:class:`ArmPath` solves the joints of every sample with the robot's own kinematics (the reach checker's
IK, :mod:`maniskill_tooluse.robots.kinematics`), checks that they reach each pose within the reach
tolerance and stay under joint-speed limits, and slows a path down where a joint would exceed them. The
simulator backend and the xArm backend both use it, with the same kinematics, so a path the simulator
follows is the path the rig is sent.

* :meth:`ArmPath.plan_joints`: IK sample by sample, warm-started from the previous one (the first from
  the present joints), so the path stays on one branch; given ``traj.joints`` are checked instead.
* :meth:`ArmPath.path_joints`: several IK chains at once (forward from diverse first-pose solutions,
  backward from diverse last-pose ones), the one with the lowest peak joint speed kept: a path that runs
  into a joint limit from the present joints often stays clear on another branch.
* :meth:`ArmPath.joint_lead`: a rest-to-rest joint-space move onto a path's first joints.
* :meth:`ArmPath.retimed`: IK, then the trajectory stretched locally where a joint exceeds its speed
  limit (the simulator's execution); :func:`fit_to_limits` slows a joint path smoothly until joint speed,
  joint acceleration and TCP speed all keep given caps (the rig's envelope).

Frames and units: world poses 4x4 (metres), joint angles the description's arm joint order (radians),
times in seconds.
"""
from __future__ import annotations

import numpy as np

from ..motion import TimedTrajectory
from ..robots.kinematics import rotation_angle

MAX_RETIME = 8.0
"""Largest joint-speed excess (× the limits) that a path may have and still be handed to the executor,
which slows the trajectory down locally until the joints keep their limits (and refuses it otherwise).
A near-singular stretch of a pull needs 3–6× locally; an IK branch flip needs far more."""
PATH_IK_PROX = 1e-6
"""m²/rad²: weight of ‖q − q_previous‖² in the path IK (1 rad of null-space drift costs as much as a
1 mm pose error), see :meth:`~maniskill_tooluse.robots.kinematics.ArmKinematics.ik_batch`."""


def fmt_pose(t: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in t[:3, 3]) + ") m"


def pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(position error m, orientation error rad) between two 4x4 poses."""
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), float(rotation_angle(a[:3, :3], b[:3, :3]))


class ArmPath:
    """Joint paths of one robot for one commanded frame (see the module docstring).

    ``reach``: a :class:`~maniskill_tooluse.tasks.reach.ReachChecker` (kinematics, reach tolerance, the
    robot's root pose, the commanded frame's tips); ``grasp``: index of the tip in use (a hand-held tool's
    grasp; 0 for a TCP); ``max_velocity`` (n,) rad/s: the joint-speed limits a path must keep (default:
    the URDF's); ``frame``: the commanded frame's name (in messages).
    """

    def __init__(self, reach, grasp: int = 0, *, max_velocity=None, frame: str = "tcp"):
        self.reach = reach
        self.kin = reach.kin
        self.grasp = int(grasp)
        self.frame = frame
        self.vmax = (self.kin.max_velocity if max_velocity is None
                     else np.broadcast_to(np.asarray(max_velocity, dtype=float), (self.kin.n,)).copy())

    @property
    def tip(self) -> np.ndarray:
        return self.reach.tips[self.grasp]

    def world_pose(self, q: np.ndarray) -> np.ndarray:
        """World pose (4x4) of the commanded frame for arm joints ``q`` (rad)."""
        return self.reach.root_pose @ self.kin.fk(q) @ self.tip

    def world_poses(self, q: np.ndarray) -> np.ndarray:
        """World poses (N, 4, 4) of the commanded frame for joint rows ``q`` (N, n), batched."""
        return np.einsum("ij,njk->nik", self.reach.root_pose, self.kin.fk_batch(np.atleast_2d(q)) @ self.tip)

    # ------------------------------------------------------------------------------------------ #
    def speed_ratio(self, q: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Joint speed over the limit between samples of joint paths ``q`` (..., N, n) at ``times`` (N,):
        the largest ratio over the joints, shape (..., N − 1); > 1 exceeds a limit."""
        dt = np.diff(np.asarray(times, float))[:, None]
        return (np.abs(np.diff(q, axis=-2)) / dt / self.vmax).max(axis=-1)

    def nearest_turn(self, q: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        """A joint whose range spans more than a turn (the xArm7's joint 7) may come back from IK a full
        turn away from where it was: the equivalent angle nearest ``q_prev``, where within the limits."""
        kin = self.kin
        near = q_prev + (q - q_prev + np.pi) % (2 * np.pi) - np.pi
        return np.where((near >= kin.lower) & (near <= kin.upper), near, q)

    def followable(self, q, reason, times) -> bool:
        """Whether joints ``q`` (or None) with ``reason`` can be executed: moderate joint-speed excesses are
        retimed, larger ones (an IK branch jump) are not."""
        return q is not None and (not reason or reason.startswith("joint speed")
                                  and self.speed_ratio(q, times).max() < MAX_RETIME)

    # ------------------------------------------------------------------------------------------ #
    def plan_joints(self, traj: TimedTrajectory, q_start: np.ndarray) -> tuple[np.ndarray | None, str]:
        """Arm joint targets (N, n) for the trajectory's samples, followed from joints ``q_start``, and ""
        or the reason it cannot be followed (a pose out of reach, a joint-speed limit). IK is warm-started
        from the previous sample (the first from ``q_start``), so the path stays on one branch; given
        ``traj.joints`` are checked by forward kinematics instead."""
        kin, reach, g = self.kin, self.reach, self.grasp
        tp, tr = reach.tolerance
        q_prev = np.asarray(q_start, dtype=float)
        out = np.zeros((len(traj), kin.n))
        inv_root = np.linalg.inv(reach.root_pose)
        vmax = self.vmax
        for k in range(len(traj)):
            target = inv_root @ traj.poses[k]  # the commanded frame, in the robot's root frame
            tip = reach.tips[g]
            if traj.joints is not None:
                q = np.asarray(traj.joints[k], dtype=float)
                if q.shape != (kin.n,):
                    raise ValueError(f"trajectory joints have {q.shape} entries per sample, the arm has {kin.n}")
                dp, dr = pose_error(kin.fk(q) @ tip, target)
                if dp > tp or dr > tr:
                    return None, (f"joints: sample {k} (t = {traj.times[k]:.2f} s) puts the {self.frame} "
                                  f"{dp * 1e3:.1f} mm / {dr:.3f} rad away from its pose")
            else:
                # Warm-started, with a small pull toward the previous joints: a redundant arm then
                # follows the path without drifting through its null space.
                qb, dpb, drb = kin.ik_batch(target[None], q_prev[None], tip[None], prox=PATH_IK_PROX)
                q, dp, dr = qb[0], float(dpb[0]), float(drb[0])
                if dp > tp or dr > tr:
                    q, dp, dr = kin.ik_one(target, q_prev, tip)
                if dp > tp or dr > tr:
                    # the warm start may sit on a poor branch: the checker's seeds as well
                    q2, _, dp2, dr2, _ = reach.solve(traj.poses[k][None], seeds=q_prev[None], grasp=g)
                    if dp2[0] + 0.1 * dr2[0] < dp + 0.1 * dr:
                        q, dp, dr = q2[0], float(dp2[0]), float(dr2[0])
                if dp > tp or dr > tr:
                    return None, (f"unreachable: sample {k} (t = {traj.times[k]:.2f} s), {self.frame} at "
                                  f"{fmt_pose(traj.poses[k])}: IK misses by {dp * 1e3:.1f} mm / {dr:.3f} rad "
                                  f"(tolerance {tp * 1e3:.1f} mm / {tr:.3f} rad)")
            q = self.nearest_turn(q, q_prev)
            out[k] = q
            q_prev = q
        # speeds only once every sample is known reachable: near the reach boundary the joints speed up
        # before IK fails, and "out of reach" is the more useful reason
        if len(traj) > 1:
            speed = np.abs(np.diff(out, axis=0)) / np.diff(traj.times)[:, None]
            over = speed / vmax
            k, j = np.unravel_index(int(np.argmax(over)), over.shape)
            if over[k, j] > 1.0:
                return out, (f"joint speed: {kin.arm_names[j]} would turn at {speed[k, j]:.2f} rad/s between "
                             f"samples {k} and {k + 1} (t = {traj.times[k]:.2f} s; limit {vmax[j]:.2f} rad/s)")
        return out, ""

    def path_joints(self, traj: TimedTrajectory, q_start: np.ndarray, chains: int = 12,
                    seed: int = 0) -> tuple[np.ndarray | None, str]:
        """Arm joints (N, n) for a trajectory's commanded-frame poses when the arm need not start the path
        from ``q_start`` (a joint-space lead, :meth:`joint_lead`, brings it to the first sample): "" or
        why no joint path was found.

        Several chains are solved at once, each warm-started sample to sample: forward from diverse IK
        solutions of the first pose (random seeds within the limits, seeded; the first from ``q_start``)
        and backward from diverse solutions of the last. The chain kept is the one that reaches every pose
        within the reach tolerance with the lowest peak joint speed (as a fraction of the limits)."""
        kin, reach, g = self.kin, self.reach, self.grasp
        tp, tr = reach.tolerance
        inv_root = np.linalg.inv(reach.root_pose)
        tip = reach.tips[g]
        targets = np.einsum("ij,bjk->bik", inv_root, traj.poses)
        rng = np.random.default_rng(seed)
        m = max(1, chains // 2)
        best, best_over, why = None, np.inf, "no IK solution of the path's end poses"
        for direction in (1, -1):
            order = np.arange(len(traj))[::direction]
            seeds = rng.uniform(kin.lower, kin.upper, (m, kin.n))
            seeds[0] = q_start
            q = seeds
            worst = np.zeros(m)
            out = np.zeros((m, len(traj), kin.n))
            for k in order:
                qb, dp, dr = kin.ik_batch(np.repeat(targets[k][None], m, 0), q, np.repeat(tip[None], m, 0),
                                          prox=PATH_IK_PROX if k != order[0] else 0.0)
                q = self.nearest_turn(qb, q)
                out[:, k] = q
                worst = np.maximum(worst, np.maximum(dp / tp, dr / tr))
            over = self.speed_ratio(out, traj.times).max(axis=1)
            for c in range(m):
                if worst[c] <= 1.0 and over[c] < best_over:
                    best, best_over = out[c], float(over[c])
            if best is None:
                c = int(np.argmin(worst))
                why = f"no chain of IK solutions follows the path (best misses by {worst[c]:.2f}× the tolerance)"
        if best is None:
            return None, why
        if best_over > 1.0:
            return best, f"joint speed: the best joint path needs {best_over:.2f}× the joint speed limits"
        return best, ""

    def joint_lead(self, q_start: np.ndarray, q_goal: np.ndarray, dt: float,
                   speed_fraction: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
        """A rest-to-rest joint-space move from ``q_start`` to ``q_goal`` at a fraction of the joint speed
        limits: (joints (M, n), commanded-frame world poses (M, 4, 4)) sampled every ``dt`` s (smoothstep
        in time, so its peak speed is 1.5× the mean)."""
        kin = self.kin
        q0 = np.asarray(q_start, dtype=float)
        span = float(np.max(np.abs(q_goal - q0) / (self.vmax * speed_fraction)))
        m = max(2, int(np.ceil(1.5 * span / dt)) + 1)
        u = np.linspace(0.0, 1.0, m)
        s = u * u * (3 - 2 * u)
        q = q0[None] + s[:, None] * (q_goal - q0)[None]
        poses = np.stack([self.world_pose(qi) for qi in q])
        return q, poses

    def retimed(self, traj: TimedTrajectory, q_start: np.ndarray, dt: float, rounds: int = 4):
        """IK (:meth:`plan_joints`) and, where a joint would exceed its speed limit, the same poses over
        stretched times (each interval by its excess × 1.05, resampled every ``dt``), up to ``rounds``
        times: (trajectory, joints or None, "" or the reason it cannot be followed, info)."""
        info: dict = {}
        q_plan, reason = self.plan_joints(traj, q_start)
        for _ in range(rounds):
            # Slow down where a joint would exceed its speed limit (poses unchanged, times stretched).
            if not reason.startswith("joint speed") or q_plan is None:
                break
            over = self.speed_ratio(q_plan, traj.times)
            traj = traj.stretched(np.maximum(1.0, over * 1.05)).resample(dt)
            info["retimed_duration"] = traj.duration
            q_plan, reason = self.plan_joints(traj, q_start)
        return traj, q_plan, reason, info


# ---------------------------------------------------------------------------------------------- #
# Retiming to caps (the rig's envelope)
# ---------------------------------------------------------------------------------------------- #
def _window_max(x: np.ndarray, half: int) -> np.ndarray:
    if half <= 0:
        return x.copy()
    pad = np.concatenate([np.full(half, x[0]), x, np.full(half, x[-1])])
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1)
    return win.max(axis=1)


def _window_mean(x: np.ndarray, half: int) -> np.ndarray:
    if half <= 0:
        return x.copy()
    pad = np.concatenate([np.full(half, x[0]), x, np.full(half, x[-1])])
    c = np.concatenate([[0.0], np.cumsum(pad)])
    return (c[2 * half + 1:] - c[:-2 * half - 1]) / (2 * half + 1)


def sample_rates(q: np.ndarray, times: np.ndarray, positions: np.ndarray | None = None) -> dict:
    """Finite-difference rates of a sampled joint path that starts and ends at rest: ``joint_speed``
    (N−1, n) rad/s between samples, ``joint_acc`` (N, n) rad/s² at every sample (the first and last
    from rest: the robot stands still before the first command and after the last), ``joint_step``
    (N−1, n) rad per interval and, with ``positions`` (N, 3) m, ``tcp_speed`` (N−1,) m/s, ``tcp_acc``
    (N,) m/s², ``tcp_step`` (N−1,) m."""
    q = np.asarray(q, float)
    t = np.asarray(times, float)
    dt = np.diff(t)
    step = np.diff(q, axis=0)
    out = {"joint_step": np.abs(step)}
    v = step / dt[:, None] if len(dt) else np.zeros((0, q.shape[1]))
    out["joint_speed"] = np.abs(v)
    out["joint_acc"] = np.abs(_acc(v, dt))
    if positions is not None:
        p = np.asarray(positions, float)
        dp = np.diff(p, axis=0)
        vp = dp / dt[:, None] if len(dt) else np.zeros((0, 3))
        out["tcp_step"] = np.linalg.norm(dp, axis=1)
        out["tcp_speed"] = np.linalg.norm(vp, axis=1)
        out["tcp_acc"] = np.linalg.norm(_acc(vp, dt), axis=1)
    return out


def _acc(v: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Accelerations (N, d) at the samples of interval velocities v (N−1, d), at rest before and after."""
    if len(v) == 0:
        return np.zeros((1, v.shape[1]))
    z = np.zeros((1, v.shape[1]))
    vv = np.concatenate([z, v, z])
    span = np.concatenate([[dt[0]], 0.5 * (dt[1:] + dt[:-1]), [dt[-1]]])
    return np.diff(vv, axis=0) / span[:, None]


def fit_to_limits(traj: TimedTrajectory, q: np.ndarray, dt: float, *, joint_speed, joint_acc, tcp_speed, tcp_acc,
                  positions_of, window: float = 0.25, rounds: int = 8, margin: float = 0.97):
    """Slow a joint path down until every sample keeps the caps: ``joint_speed`` (n,) rad/s, ``joint_acc``
    (n,) rad/s², ``tcp_speed`` m/s, ``tcp_acc`` m/s² (at ``margin`` of each, so finite differences of
    the resampled path stay under the caps themselves).

    The stretch is smooth: each sample's needed factor (speed excess, square root of acceleration
    excess) is spread by a running maximum over ± ``window`` s and averaged over the same window, so the
    clock slows gradually and does not itself cause acceleration spikes; the path (joints and poses,
    events moving with it) is then resampled every ``dt`` s and checked again, up to ``rounds`` times.
    ``positions_of(q)`` gives the TCP world positions (N, 3) of joint rows. Returns (trajectory with
    ``joints`` set, its joints (M, n), the largest excess left (≤ 1 when it fits))."""
    jv = np.broadcast_to(np.asarray(joint_speed, float), (q.shape[1],)) * margin
    ja = np.broadcast_to(np.asarray(joint_acc, float), (q.shape[1],)) * margin
    tv, ta = float(tcp_speed) * margin, float(tcp_acc) * margin
    cur = TimedTrajectory(traj.times, traj.poses, traj.frame, q, list(traj.events))
    half = max(1, int(round(window / dt)))
    for i in range(rounds + 1):
        qq = cur.joints
        r = sample_rates(qq, cur.times, positions_of(qq))
        n = len(cur.times)
        need = np.sqrt(np.maximum((r["joint_acc"] / ja).max(axis=1), r["tcp_acc"] / ta))   # per sample
        if n > 1:
            sp = np.maximum((r["joint_speed"] / jv).max(axis=1), r["tcp_speed"] / tv)     # per interval
            need[:-1] = np.maximum(need[:-1], sp)
            need[1:] = np.maximum(need[1:], sp)
        worst = float(need.max())
        if worst <= 1.0 + 1e-9 or i == rounds or n < 2:
            return cur, qq, worst * margin
        f = np.maximum(_window_mean(_window_max(need, 2 * half), half), 1.0)
        cur = cur.stretched(0.5 * (f[:-1] + f[1:])).resample(dt)
    raise AssertionError("unreachable")


def joined(lead_times_n: int, lead_poses: np.ndarray, lead_q: np.ndarray, traj: TimedTrajectory, q: np.ndarray,
           dt: float) -> TimedTrajectory:
    """A lead of ``lead_times_n`` samples (every ``dt`` s, its last sample the path's first) followed by
    the path ``traj`` with joints ``q``; events move with the path."""
    lead_t = np.arange(lead_times_n) * dt
    shift = lead_t[-1]
    return TimedTrajectory(np.concatenate([lead_t, traj.times[1:] + shift]), np.concatenate([lead_poses, traj.poses[1:]]),
                           traj.frame, np.concatenate([lead_q, q[1:]]), [(t + shift, n) for t, n in traj.events])


def limited_trajectory(arm: ArmPath, traj: TimedTrajectory, q_now: np.ndarray, dt: float, *, joint_speed, joint_acc,
                       tcp_speed, tcp_acc, start_tolerance: float, approach_speed: float):
    """The joint trajectory a rig is sent for a plan: IK of every sample followed from the measured
    joints ``q_now`` (or the best of several IK chains when that one runs into a limit), a slow joint-space
    approach first when the path's first joints are more than ``start_tolerance`` rad from ``q_now`` (at
    ``approach_speed`` of the joint-speed cap), and the whole slowed down smoothly until joint speed and
    acceleration and TCP speed and acceleration keep the caps (:func:`fit_to_limits`).

    Returns (trajectory on the ``dt`` grid with ``joints``, "" or why no such trajectory was found, info).
    ``arm`` is rooted at the rig's base and limited to its joint-speed cap."""
    traj = traj if traj.on_grid(dt) else traj.resample(dt)
    q, why = arm.plan_joints(traj, q_now)
    info = {"ik": "warm-started from the measured joints"}
    if not arm.followable(q, why, traj.times):
        q2, why2 = arm.path_joints(traj, q_now)
        if arm.followable(q2, why2, traj.times):
            q, why, info["ik"] = q2, why2, "best of several IK chains"
        else:
            return None, why2 if q is None or why.startswith("joint speed") else why, info
    gap = float(np.abs(q[0] - q_now).max())
    info["start_gap_rad"] = gap
    if gap > start_tolerance:
        lead_q, lead_poses = arm.joint_lead(q_now, q[0], dt, approach_speed)
        lead_q[-1] = q[0]
        lead_poses[-1] = traj.poses[0]
        full = joined(len(lead_q), lead_poses, lead_q, traj, q, dt)
        info["approach_s"] = float((len(lead_q) - 1) * dt)
    else:
        full = TimedTrajectory(traj.times, traj.poses, traj.frame, q, list(traj.events))
    positions = lambda qq: arm.world_poses(qq)[:, :3, 3]  # noqa: E731
    fitted, qf, worst = fit_to_limits(full, full.joints, dt, joint_speed=joint_speed, joint_acc=joint_acc,
                                      tcp_speed=tcp_speed, tcp_acc=tcp_acc, positions_of=positions)
    info.update(planned_s=traj.duration, executed_s=fitted.duration, slowdown=fitted.duration / max(full.duration, 1e-9))
    if worst > 1.0 + 1e-9:
        return fitted, f"retiming: the path still needs {worst:.2f}× a cap after slowing it down", info
    return fitted, "", info
