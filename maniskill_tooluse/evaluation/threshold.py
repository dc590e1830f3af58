"""ScissorsHanging: the force at which hung scissors fall off each hook (paper §VII-B: "scissors
typically fall from Coat Hook at around 18 N, from Slatwall Hook at 30 N, and remain on Treble Hook up
to 40 N"). Two protocols, fixed in advance and the same for every hook (``docs/protocol.md``; numbers
in the task's ``disturbance`` section):

1. **Keyframe.** The hook's best keyframe from the planner's keyframe optimization with that hook only
   (``Planner(task, method, tools=[hook], seed=s).keyframe(env)``; method ``mee``, or ``norob`` when the
   learned models are missing: then the keyframe is merely a feasible hanging pose). Its object state is
   the scissors' release pose on the hook.
2. **Hang.** In a freshly built direct-control scene (the free suction cup parked away, suction off) the
   scissors are placed at that pose at rest and released; physics runs ``settle`` seconds. The pair
   hangs if then the task's success holds (released, touching the hook, ring A slow, centre of mass at
   least ``goal.min_height`` above the table) and it has not met the escape test. If it does not, the
   next seed's keyframe is tried (at most ``tries``); a hook with no hanging keyframe is reported as such.
   Every push below starts from this state (the scene rebuilt for each).
3. **Still hanging / fallen.** The scissors *still hang* while they touch the hook with their centre of
   mass at least ``goal.min_height`` above the table (:meth:`HangingTest.still_hangs`). They have
   *fallen* when the task's escape test holds (centre of mass ``escape.below`` under the hook's lowest
   point, or ``escape.beyond`` away from its work point). Ring A leaving ``goal.capture_radius`` is not
   a fall, nor the fall point: pushed toward the wall the ring slides along the wire out of that ball
   and stays on the hook.

**Ramp** (quasi-static). Along a fixed world direction a force grows linearly from 0 to ``max_force``
over ``ramp`` seconds, acting through the scissors' centre of mass (split over the two blades in
proportion to their masses, each part at its blade's centre of mass); the force during each control
period is the ramp's value at the period's start; then it stays at ``max_force`` for ``hold`` seconds.
The fall force is the ramp's value in the last control period after which the scissors still hung,
before they fell. "Held" means no fall up to ``max_force``. Directions (world frame, from the hook's
pose: it protrudes along its tool frame's +x): ``away`` (off the wall, along the hook), ``toward``
(into the wall), ``left``/``right`` (along the wall, seen facing it; ``right`` = the hook frame's +y),
``down`` and ``up``, and the four horizontal ones tilted 45° upward (``away_up`` …): a ring threaded on
a wire comes off only by rising over the hook's tip or bend, which a purely horizontal push at the
centre of mass (below the ring) barely does. The hook's ramp threshold is the minimum over directions.

**Impulse.** For each force level F of ``impulse.levels``, ``impulse.episodes`` episodes; an episode
applies ``impulse.pulses`` pushes of magnitude F through the centre of mass, each lasting
``impulse.duration`` (the other tasks' primary reading, one control period), one starting every
``impulse.interval`` control periods, each in a direction uniform on the sphere (episode e's directions
from ``default_rng([seed, e])``: the same for every hook and every level), then leaves the scissors free
for ``impulse.after`` seconds. The episode falls when the scissors met the escape test or no longer hang
at its end (still hanging: touching the hook in one of the last :data:`END_PERIODS` control periods, with
the centre of mass above ``goal.min_height``). The fall fraction per level gives the threshold: the level at which half the episodes fall,
linearly interpolated between the two levels around the first crossing of 1/2 (:func:`half_fall_level`).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..geometry.registry import load_object, load_tool
from ..tasks.spec import load_task

TASK = "ScissorsHanging"
END_PERIODS = 10
"""Control periods at the end of an impulse episode in which touching the hook counts as still hanging."""
DIRECTION_NAMES = ("away", "toward", "left", "right", "down", "up", "away_up", "toward_up", "left_up", "right_up")
PAPER_THRESHOLDS_N = {"coat_hook": "≈ 18 N (falls)", "slatwall_hook": "≈ 30 N (falls)",
                      "treble_hook": "holds up to 40 N"}


@dataclass
class ThresholdConfig:
    """The ramp protocol (and the hang shared with the impulse protocol)."""
    settle: float = 2.0         # s of free hanging before any push
    max_force: float = 50.0     # N at the end of the ramp
    ramp: float = 5.0           # s from 0 to max_force
    hold: float = 1.0           # s at max_force after the ramp (a pair coming off at the end may fall)
    tries: int = 10             # keyframe seeds tried per hook until one hangs


@dataclass
class ImpulseConfig:
    levels: tuple = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 18.0, 25.0, 35.0, 50.0)   # N
    episodes: int = 20
    pulses: int = 100
    duration: Any = "control_period"     # a named duration or seconds (disturbance.parse_duration)
    interval: int = 3                    # control periods from one push's start to the next
    after: float = 1.0                   # s free after the last push


def load_threshold_config(spec=None) -> tuple[ThresholdConfig, ImpulseConfig]:
    """The task's ``disturbance`` section (``kind: hanging``) as the two protocols' configs."""
    from .disturbance import parse_duration

    spec = spec or load_task(TASK)
    node = spec.section("disturbance")
    node.req("kind", str, choices=("hanging",))
    ramp = node.node("ramp")
    cfg = ThresholdConfig(settle=node.req("settle", float, min=0, dim="time"), tries=node.opt("tries", 10, int, min=1),
                          max_force=ramp.req("max_force", float, min=0, dim="force"),
                          ramp=ramp.req("duration", float, min=1e-3, dim="time"),
                          hold=ramp.opt("hold", 0.0, float, min=0, dim="time"))
    ramp.done()
    imp = node.node("impulse")
    levels = imp.req("levels", "vec", min=0, dim="force")
    if not levels or any(b <= a for a, b in zip(levels, levels[1:])) or levels[0] <= 0:
        raise imp.error("levels", f"expected increasing positive forces, got {levels}")
    raw = imp.opt("duration", "control_period", Any)
    try:
        duration = parse_duration(raw)
    except ValueError as e:
        raise imp.error("duration", str(e)) from None
    icfg = ImpulseConfig(levels=tuple(levels), episodes=imp.req("episodes", int, min=1),
                         pulses=imp.req("pulses", int, min=1), duration=duration,
                         interval=imp.req("interval", int, min=1), after=imp.opt("after", 1.0, float, min=0, dim="time"))
    imp.done()
    node.done()
    return cfg, icfg


def half_fall_level(levels, fractions) -> tuple[float | None, str]:
    """The force at which half the episodes fall: linear interpolation between the two grid levels
    around the first crossing of 1/2 (fraction ≥ 1/2 at a level, < 1/2 at the one before). Returns
    (force, kind): kind ``interpolated``, ``at_or_below_first`` (≥ 1/2 already at the first level: the
    force is that level, an upper bound) or ``held`` (never ≥ 1/2: None)."""
    levels = np.asarray(levels, float)
    f = np.asarray(fractions, float)
    hit = np.flatnonzero(f >= 0.5)
    if len(hit) == 0:
        return None, "held"
    i = int(hit[0])
    if i == 0:
        return float(levels[0]), "at_or_below_first"
    a, b = f[i - 1], f[i]
    return float(levels[i - 1] + (0.5 - a) / (b - a) * (levels[i] - levels[i - 1])), "interpolated"


#: Bootstrap resamples of the impulse protocol's episodes (intervals of the half-fall level).
BOOTSTRAP = 2000


def _boot_levels(levels, falls: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Half-fall levels of bootstrap resamples ``idx`` (B, E) of the episodes of ``falls`` (levels × E);
    a resample in which fewer than half fall at every level counts as one step above the last level."""
    top = float(levels[-1]) * 1.5
    frac = falls[:, idx].mean(axis=2).T          # (B, levels)
    out = np.empty(len(idx))
    for b, f in enumerate(frac):
        thr, kind = half_fall_level(levels, f)
        out[b] = top if kind == "held" else thr
    return out


def half_fall_interval(levels, falls, *, boot: int = BOOTSTRAP, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """A percentile-bootstrap interval of the half-fall level: episodes resampled with replacement,
    each episode's outcomes at every level kept together (they share one push sequence)."""
    falls = np.asarray(falls, float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, falls.shape[1], (boot, falls.shape[1]))
    t = _boot_levels(np.asarray(levels, float), falls, idx)
    a = (1 - level) / 2
    return float(np.quantile(t, a)), float(np.quantile(t, 1 - a))


def paired_half_fall_difference(levels, falls_a, falls_b, *, boot: int = BOOTSTRAP, seed: int = 0,
                                level: float = 0.95) -> dict:
    """Hook a's half-fall level minus hook b's, with a paired percentile-bootstrap interval: both hooks
    face episode e's push sequence, so one resample of the episode indices serves both. Returns
    {difference, low, high, share_above} (share of resamples in which a's level is the higher)."""
    fa, fb = np.asarray(falls_a, float), np.asarray(falls_b, float)
    if fa.shape != fb.shape:
        raise ValueError(f"the two hooks' impulse runs differ in shape: {fa.shape} and {fb.shape}")
    lv = np.asarray(levels, float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, fa.shape[1], (boot, fa.shape[1]))
    d = _boot_levels(lv, fa, idx) - _boot_levels(lv, fb, idx)
    ta = half_fall_level(lv, fa.mean(axis=1))
    tb = half_fall_level(lv, fb.mean(axis=1))
    top = float(lv[-1]) * 1.5
    point = (top if ta[1] == "held" else ta[0]) - (top if tb[1] == "held" else tb[0])
    a = (1 - level) / 2
    return {"difference": float(point), "low": float(np.quantile(d, a)), "high": float(np.quantile(d, 1 - a)),
            "share_above": float(np.mean(d > 0))}


def sphere_directions(seed: int, episode: int, n: int) -> np.ndarray:
    """(n, 3) unit vectors uniform on the sphere from ``default_rng([seed, episode])``."""
    v = np.random.default_rng([int(seed), int(episode)]).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def hook_directions(hook_pose: np.ndarray) -> dict[str, np.ndarray]:
    """Unit world directions of :data:`DIRECTION_NAMES` for a hook whose tool frame is ``hook_pose``
    (4x4; +x along the hook, away from the wall)."""
    x = hook_pose[:3, 0].copy()
    x[2] = 0.0
    x /= np.linalg.norm(x)
    # Facing the wall (looking against the hook's +x), "right" is the hook frame's +y.
    y = np.cross([0.0, 0.0, 1.0], x)
    z = np.array([0.0, 0.0, 1.0])
    out = {"away": x, "toward": -x, "left": -y, "right": y, "down": -z, "up": z}
    for name in ("away", "toward", "left", "right"):
        out[name + "_up"] = (out[name] + z) / np.sqrt(2.0)
    return out


class HangingTest:
    """Hang the scissors on one hook at an object state and push them off (module docstring)."""

    def __init__(self, hook: str, seed: int = 0, config: ThresholdConfig | None = None,
                 impulse: ImpulseConfig | None = None):
        from ..robustness.problem import EscapeProblem
        from ..tasks.direct import make_direct_env

        self.spec = load_task(TASK)
        self.hook = self.spec.check_tool(hook)
        self.seed = int(seed)
        self.cfg = config or ThresholdConfig()
        self.impulse_cfg = impulse or ImpulseConfig()
        self.obj = load_object(self.spec.object)
        self.problem = EscapeProblem(self.spec, self.obj, load_tool(self.hook))
        self.space = self.problem.space
        self.env = make_direct_env(TASK, self.hook, self.seed)
        self.dt = 1.0 / float(self.spec.control_freq)
        self._share = self.obj.link_masses / self.obj.link_masses.sum()
        self._hung_state: dict | None = None

    def close(self) -> None:
        self.env.close()

    # ------------------------------------------------------------------------------------------ #
    def _state(self) -> tuple[float, bool]:
        env = self.env
        root, joints = env.object_state()
        ring = float(np.linalg.norm(root[:3, 3] - env.hook_work_point()))
        from ..robustness.cspace import states_from_poses

        st = states_from_poses(self.space, root[None], np.asarray(joints)[None])
        return ring, bool(self.problem.escaped(st)[0])

    def still_hangs(self) -> bool:
        """The scissors touch the hook (any prong) with their centre of mass at least ``goal.min_height``
        above the table: the task's hanging test without the ring-speed part (a pushed pair moves)."""
        env = self.env
        on_hook, = env.object_touches(env.tool.root)
        return bool(on_hook and float(env.object_com()[2]) >= env.min_height)

    def hang(self, obj_state: np.ndarray) -> dict:
        """Rebuild the scene, release the scissors at ``obj_state`` (C-space state: root pose and
        opening angle) and let them settle; returns {hung, ring_distance_m, com_height_m, evaluation}.
        The settled state is kept for :meth:`restore`."""
        env = self.env
        env.reset(seed=self.seed)
        s = np.asarray(obj_state, float)[None]
        root = self.space.root_poses(s)[0]
        joints = self.space.joints(s)[0] if self.space.dof else None
        env.set_object_state(root, joints)
        for _ in range(max(1, int(round(self.cfg.settle / self.dt)))):
            env.step_physics()
        ev = {k: (v.item() if hasattr(v, "item") else v) for k, v in env.evaluate().items()}
        ring, escaped = self._state()
        hung = bool(ev["success"]) and not escaped
        self._hung_state = env.get_state_dict() if hung else None
        return {"hung": hung, "ring_distance_m": ring, "com_height_m": float(env.object_com()[2]), "evaluation": ev}

    def restore(self) -> None:
        """A freshly rebuilt scene in the settled hanging state of the last :meth:`hang` (bit-identical
        starts: PhysX keeps contact caches in a reused scene)."""
        if self._hung_state is None:
            raise RuntimeError("restore() needs a successful hang() first")
        self.env.reset(seed=self.seed)
        self.env.set_state_dict(self._hung_state)

    def _push_com(self, force: np.ndarray, duration: float) -> np.ndarray:
        """``force`` (3,) N through the centre of mass (shares ∝ blade masses) for ``duration`` s."""
        lp = self.env.object_link_poses()
        coms = self.obj.world_coms(lp[None])[0]
        for i, w in enumerate(self._share):
            self.env.apply_object_force(w * force, coms[i], duration, link=i)
        return lp

    def push(self, obj_state: np.ndarray, direction: np.ndarray, recorder=None, name: str = "") -> dict:
        """Hang at ``obj_state``, then ramp a force along ``direction`` (unit, world) until the scissors
        fall. Returns {hung, fell, force_N (the fall force: the last ramp value after which they still
        hung; None if held), escape_force_N (the value when the escape test held), capture_force_N (the
        value when ring A last left the capture radius before that, the earlier definition), time_s,
        max_ring_distance_m, left_capture}."""
        env, cfg = self.env, self.cfg
        h = self.hang(obj_state)
        out = {"hung": h["hung"], "fell": None, "force_N": None, "escape_force_N": None, "capture_force_N": None,
               "time_s": None, "max_ring_distance_m": h["ring_distance_m"], "left_capture": False}
        if not h["hung"]:
            return out
        d = np.asarray(direction, float) / np.linalg.norm(direction)
        n_ramp = int(round(cfg.ramp / self.dt))
        n_hold = int(round(cfg.hold / self.dt))
        rate = cfg.max_force / cfg.ramp
        capture = self.env.capture_radius
        ring_max, inside, leave_force, last_hung = 0.0, True, None, 0.0
        rec = recorder
        if rec is not None:
            rec.scene(self.obj, self.problem.tool, env.tool_pose(), env.fixture_bodies())
        out["fell"] = False
        for j in range(n_ramp + n_hold + 1):
            t = j * self.dt
            mag = min(rate * t, cfg.max_force)
            f = mag * d
            lp = self._push_com(f, self.dt)
            if rec is not None:
                rec.poses("object", self.obj, lp, j, sim_time=t)
                rec.force("disturbance", self.obj.com(lp[None])[0], f, j)
                rec.scalar("disturbance/force_norm", float(mag), j)
            env.step_physics()
            ring, escaped = self._state()
            ring_max = max(ring_max, ring)
            if rec is not None:
                rec.scalar("object/ring_distance", ring, j)
            if inside and ring > capture:
                leave_force, inside = mag, False
                out["left_capture"] = True
            elif ring <= capture:
                inside = True
            if not escaped and self.still_hangs():
                last_hung = mag
            if escaped:
                out.update(fell=True, force_N=float(last_hung), escape_force_N=float(mag), time_s=float(t),
                           capture_force_N=None if leave_force is None else float(leave_force))
                if rec is not None:
                    rec.event("object_escaped", f"fell at {out['force_N']:.1f} N ({name})", step=j, **out)
                break
        env.clear_object_forces()
        out["max_ring_distance_m"] = ring_max
        return out

    def impulse_episode(self, level: float, directions: np.ndarray) -> dict:
        """One impulse episode from the settled hanging state (:meth:`restore`): the pushes of
        ``directions`` (P, 3) at ``level`` N (module docstring). Returns {fell, escaped, still_hangs,
        pushes (applied before the end or the escape), com_height_m, ring_distance_m}."""
        from .disturbance import push_substeps

        env, ic = self.env, self.impulse_cfg
        self.restore()
        n_sub = push_substeps(ic.duration, env.sim_freq, env.control_freq)
        if n_sub is None:
            raise ValueError("the impulse protocol needs a fixed push duration, not plan_step")
        duration = n_sub / env.sim_freq
        escaped, pushes = False, 0
        for p in range(len(directions)):
            for c in range(ic.interval):
                if c == 0:
                    self._push_com(level * np.asarray(directions[p], float), duration)
                    pushes += 1
                env.step_physics()
                if self._state()[1]:
                    escaped = True
                    break
            if escaped:
                break
        # hanging at the end: touching the hook in one of the last control periods (a ring rolling on the
        # wire can lose contact for an instant) with the centre of mass above goal.min_height
        n_after = int(round(ic.after / self.dt))
        touched = False
        if not escaped:
            for j in range(n_after):
                env.step_physics()
                if self._state()[1]:
                    escaped = True
                    break
                if j >= n_after - END_PERIODS:
                    touched |= self.still_hangs()
        env.clear_object_forces()
        hangs = (not escaped) and (touched or self.still_hangs()) and float(env.object_com()[2]) >= env.min_height
        ring, _ = self._state()
        return {"fell": bool(escaped or not hangs), "escaped": bool(escaped), "still_hangs": bool(hangs),
                "pushes": pushes, "com_height_m": float(env.object_com()[2]), "ring_distance_m": ring}

    def impulse_curve(self, seed: int, progress=None) -> dict:
        """Every level × episode of the impulse protocol from the last :meth:`hang`: {levels, episodes,
        fall_fraction (per level), falls (levels × episodes), threshold_N, threshold_kind, seconds}."""
        ic = self.impulse_cfg
        t0 = time.perf_counter()
        dirs = [sphere_directions(seed, e, ic.pulses) for e in range(ic.episodes)]
        falls, rows = [], []
        for level in ic.levels:
            row = []
            for e in range(ic.episodes):
                r = self.impulse_episode(float(level), dirs[e])
                row.append(r["fell"])
                rows.append({"level_N": float(level), "episode": e, **r})
                if progress is not None:
                    progress()
            falls.append(row)
        frac = [float(np.mean(r)) for r in falls]
        thr, kind = half_fall_level(ic.levels, frac)
        return {"levels": [float(x) for x in ic.levels], "episodes": ic.episodes, "fall_fraction": frac,
                "falls": falls, "rows": rows, "threshold_N": thr, "threshold_kind": kind,
                "seconds": time.perf_counter() - t0}


def find_hanging_keyframe(hook: str, method: str, seed: int, *, budget_scale: float = 1.0,
                          config: ThresholdConfig | None = None, test: HangingTest | None = None) -> dict:
    """The hook's keyframe (method ``method``) from seed ``seed`` on, the first whose released scissors
    hang. Returns {hook, method, seed, value, obj_state (list), attempts: [{seed, feasible, value, hung}]}."""
    from ..planning.planner import Planner

    cfg = config or ThresholdConfig()
    own = test is None
    test = test or HangingTest(hook, seed, cfg)
    attempts = []
    try:
        for s in range(seed, seed + cfg.tries):
            planner = Planner(TASK, method, tools=[hook], seed=s, budget_scale=budget_scale)
            test.env.reset(seed=s)
            t0 = time.perf_counter()
            key = planner.keyframe(test.env)
            a = {"seed": s, "feasible": bool(key.feasible), "value": float(key.value),
                 "keyframe_seconds": time.perf_counter() - t0}
            if key.feasible:
                h = test.hang(key.obj_state)
                a.update(hung=h["hung"], ring_distance_m=h["ring_distance_m"])
                attempts.append(a)
                if h["hung"]:
                    return {"hook": hook, "method": method, "seed": s, "value": float(key.value),
                            "obj_state": np.asarray(key.obj_state, float).tolist(), "attempts": attempts}
            else:
                attempts.append(a)
        return {"hook": hook, "method": method, "seed": None, "value": None, "obj_state": None, "attempts": attempts}
    finally:
        if own:
            test.close()


def run_threshold(hooks=None, *, method: str = "mee", seed: int = 0, budget_scale: float = 1.0,
                  config: ThresholdConfig | None = None, impulse: ImpulseConfig | None = None, ramp: bool = True,
                  impulse_test: bool = True, parts=None, progress: bool = False, recorder_for=None) -> dict:
    """For every hook: its hanging keyframe, then the ramp's fall force per direction and their minimum,
    and the impulse protocol's fall fractions and half-fall level. ``recorder_for(hook, direction)`` may
    return a Recorder to log a ramp push into. With ``parts`` (:class:`~.parts.Parts`) each hook's
    keyframe, ramp and impulse curve are saved and resumed."""
    from tqdm import tqdm

    spec = load_task(TASK)
    hooks = [spec.check_tool(h) for h in (hooks or spec.tools)]
    if config is None or impulse is None:
        c, i = load_threshold_config(spec)
        config, impulse = config or c, impulse or i
    out = {"method": method, "seed": seed, "config": asdict(config), "impulse_config": asdict(impulse),
           "protocols": [p for p, on in (("ramp", ramp), ("impulse", impulse_test)) if on], "hooks": {}}
    per_hook = 1 + (len(DIRECTION_NAMES) if ramp else 0) + (len(impulse.levels) * impulse.episodes if impulse_test else 0)
    bar = tqdm(total=len(hooks) * per_hook, desc="threshold", disable=not progress, leave=False)

    def get(name, compute):
        return compute() if parts is None else parts.get(name, compute)

    for hook in hooks:
        t0 = time.perf_counter()
        test = HangingTest(hook, seed, config, impulse)
        try:
            key = get(f"keyframe-{hook}-{method}-s{seed}", lambda: find_hanging_keyframe(
                hook, method, seed, budget_scale=budget_scale, config=config, test=test))
            bar.update(1)
            entry = {"keyframe": key, "directions": {}, "threshold_N": None, "held_all": None, "weakest": None,
                     "impulse": None}
            if key["obj_state"] is None:
                bar.update(per_hook - 1)
            if key["obj_state"] is not None and ramp:
                def ramp_all():
                    res = {}
                    dirs = hook_directions(test.env.tool_pose())
                    for name in DIRECTION_NAMES:
                        rec = recorder_for(hook, name) if recorder_for is not None else None
                        if rec is None:
                            r = test.push(np.array(key["obj_state"]), dirs[name])
                        else:
                            with rec:
                                rec.event("run_started", task=TASK, stage="evaluation", tool=hook, seed=key["seed"],
                                          direction=name, escape_distance=spec.escape.beyond)
                                r = test.push(np.array(key["obj_state"]), dirs[name], recorder=rec, name=name)
                        r["direction"] = dirs[name].tolist()
                        res[name] = r
                        bar.update(1)
                    return res
                entry["directions"] = get(f"ramp-{hook}-{method}-s{seed}", ramp_all)
                falls = [r["force_N"] for r in entry["directions"].values() if r["fell"]]
                entry["threshold_N"] = min(falls) if falls else None
                entry["held_all"] = not falls
                entry["weakest"] = (min((r["force_N"], n) for n, r in entry["directions"].items() if r["fell"])[1]
                                    if falls else None)
            if key["obj_state"] is not None and impulse_test:
                def curve():
                    h = test.hang(np.array(key["obj_state"]))
                    if not h["hung"]:
                        return {"error": "the keyframe did not hang again", **h}
                    return test.impulse_curve(seed, progress=lambda: bar.update(1))
                entry["impulse"] = get(f"impulse-{hook}-{method}-s{seed}-n{impulse.episodes}", curve)
            entry["wall_seconds"] = time.perf_counter() - t0
            out["hooks"][hook] = entry
        finally:
            test.close()
    bar.close()
    return out
