"""ScissorsHanging: the force at which hung scissors fall off each hook (paper §VII-B: "scissors
typically fall from Coat Hook at around 18 N, from Slatwall Hook at 30 N, and remain on Treble Hook up
to 40 N").

Protocol (fixed in advance, the same for every hook):

1. **Keyframe.** The hook's best keyframe from the planner's keyframe optimization with that hook only
   (``Planner(task, method, tools=[hook], seed=s).keyframe(env)``; method ``mee``, or ``norob`` when the
   learned models are missing: then the keyframe is merely a feasible hanging pose). Its object state is
   the scissors' release pose on the hook.
2. **Hang.** In a freshly built direct-control scene (the free suction cup parked away, suction off) the
   scissors are placed at that pose at rest and released; physics runs ``settle`` seconds (2 s). The
   pair hangs if then the task's success holds (ring A within ``goal.capture_radius`` of the hook's work
   point, slow, centre of mass above ``goal.min_height``). If it does not, the next seed's keyframe is
   tried (at most ``tries``); a hook with no hanging keyframe is reported as such.
3. **Ramp.** From the settled state (rebuilt and settled again for every direction, so each direction
   starts from the same state), a force along a fixed world direction grows linearly from 0 to
   ``max_force`` (50 N) over ``ramp`` seconds (5 s), acting through the scissors' centre of mass (split
   over the two blades in proportion to their masses, each part at its blade's centre of mass). The
   force during each 10 ms control period is the ramp's value at the period's start.
   After the ramp the force stays at ``max_force`` for ``hold`` seconds (1 s).
4. **Fall.** The scissors have fallen when the task's escape test holds (their centre of mass
   ``escape.below`` under the hook's lowest point, or ``escape.beyond`` away from its work point): they
   left the hook and dropped (or flew) away. The reported fall force is the ramp's value at the moment
   ring A's centre last left the ``goal.capture_radius`` ball around the hook's work point before that
   (when it came off the hook; the escape comes ~0.2 s later). Leaving the ball alone is not a fall:
   pushed toward the wall the ring slides along the wire out of it and stays hooked. "Held" means no
   fall up to ``max_force``.

Directions (world frame, from the hook's pose: it protrudes along its tool frame's +x):
``away`` (off the wall, along the hook), ``toward`` (into the wall), ``left``/``right`` (along the
wall, seen facing it; ``right`` = the hook frame's +y), ``down`` and ``up``, and the four horizontal ones tilted 45° upward
(``away_up`` …): a ring threaded on a wire comes off only by rising over the hook's tip or bend, which a
purely horizontal push at the centre of mass (below the ring) barely does. The hook's threshold is the
minimum over directions.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..geometry.registry import load_object, load_tool
from ..tasks.spec import load_task

TASK = "ScissorsHanging"
DIRECTION_NAMES = ("away", "toward", "left", "right", "down", "up", "away_up", "toward_up", "left_up", "right_up")
PAPER_THRESHOLDS_N = {"coat_hook": "≈ 18 N (falls)", "slatwall_hook": "≈ 30 N (falls)",
                      "treble_hook": "holds up to 40 N"}


@dataclass
class ThresholdConfig:
    settle: float = 2.0         # s of free hanging before the ramp
    max_force: float = 50.0     # N at the end of the ramp
    ramp: float = 5.0           # s from 0 to max_force
    hold: float = 1.0           # s at max_force after the ramp (a pair coming off at the end may fall)
    tries: int = 10             # keyframe seeds tried per hook until one hangs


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

    def __init__(self, hook: str, seed: int = 0, config: ThresholdConfig | None = None):
        from ..tasks.direct import make_direct_env
        from ..robustness.problem import EscapeProblem

        self.spec = load_task(TASK)
        self.hook = self.spec.check_tool(hook)
        self.seed = int(seed)
        self.cfg = config or ThresholdConfig()
        self.obj = load_object(self.spec.object)
        self.problem = EscapeProblem(self.spec, self.obj, load_tool(self.hook))
        self.space = self.problem.space
        self.env = make_direct_env(TASK, self.hook, self.seed)
        self.dt = 1.0 / float(self.spec.control_freq)
        self._share = self.obj.link_masses / self.obj.link_masses.sum()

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

    def hang(self, obj_state: np.ndarray) -> dict:
        """Rebuild the scene, release the scissors at ``obj_state`` (C-space state: root pose and
        opening angle) and let them settle; returns {hung, ring_distance_m, com_height_m, evaluation}."""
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
        return {"hung": bool(ev["success"]) and not escaped, "ring_distance_m": ring,
                "com_height_m": float(env.object_com()[2]), "evaluation": ev}

    def push(self, obj_state: np.ndarray, direction: np.ndarray, recorder=None, name: str = "") -> dict:
        """Hang at ``obj_state``, then ramp a force along ``direction`` (unit, world) until the scissors
        fall. Returns {hung, fell, force_N (the fall force, None if held), escape_force_N, time_s,
        max_ring_distance_m, left_capture (ring A left the capture radius at some point)}."""
        env, cfg = self.env, self.cfg
        h = self.hang(obj_state)
        out = {"hung": h["hung"], "fell": None, "force_N": None, "escape_force_N": None, "time_s": None,
               "max_ring_distance_m": h["ring_distance_m"], "left_capture": False}
        if not h["hung"]:
            return out
        d = np.asarray(direction, float) / np.linalg.norm(direction)
        n_ramp = int(round(cfg.ramp / self.dt))
        n_hold = int(round(cfg.hold / self.dt))
        rate = cfg.max_force / cfg.ramp
        capture = self.env.capture_radius
        ring_max, inside, leave_force = 0.0, True, None
        rec = recorder
        if rec is not None:
            rec.body("object", self.obj)
            rec.body("tool", self.problem.tool, env.tool_pose()[None])
            for fname, fb, pose in env.fixture_bodies():
                v, f = fb.mesh(pose[None])
                rec.static_mesh(fname, v, f)
        out["fell"] = False
        for j in range(n_ramp + n_hold + 1):
            t = j * self.dt
            mag = min(rate * t, cfg.max_force)
            f = mag * d
            lp = env.object_link_poses()
            coms = self.obj.world_coms(lp[None])[0]
            for i, w in enumerate(self._share):
                env.apply_object_force(w * f, coms[i], self.dt, link=i)
            if rec is not None:
                rec.poses("object", self.obj, lp, j, sim_time=t)
                rec.force("disturbance", self.obj.com(lp[None])[0], f, j)
                rec.scalar("disturbance/force_norm", float(mag), j)
            env.step_physics()
            ring, escaped = self._state()
            ring_max = max(ring_max, ring)
            if rec is not None:
                rec.scalar("object/ring_distance", ring, j)
            # The ring may slide along the wire out of the capture radius and stay on the hook (pushed
            # toward the wall, lifted inside the ring's hole): leaving the radius is when it came off
            # only if the pair then escapes the hook's region (drops under it or moves away).
            if inside and ring > capture:
                leave_force, inside = mag, False
                out["left_capture"] = True
            elif ring <= capture:
                inside = True
            if escaped:
                out.update(fell=True, force_N=float(leave_force if leave_force is not None else mag),
                           escape_force_N=float(mag), time_s=float(t))
                if rec is not None:
                    rec.event("object_escaped", f"fell at {out['force_N']:.1f} N ({name})", step=j, **out)
                break
        env.clear_object_forces()
        out["max_ring_distance_m"] = ring_max
        return out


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
                  config: ThresholdConfig | None = None, progress: bool = False, recorder_for=None) -> dict:
    """For every hook: its hanging keyframe, then the fall force per direction and the minimum.
    ``recorder_for(hook, direction)`` may return a Recorder to log that push into."""
    from tqdm import tqdm

    spec = load_task(TASK)
    hooks = [spec.check_tool(h) for h in (hooks or spec.tools)]
    cfg = config or ThresholdConfig()
    out = {"method": method, "seed": seed, "config": cfg.__dict__.copy(), "hooks": {}}
    bar = tqdm(total=len(hooks) * (1 + len(DIRECTION_NAMES)), desc="threshold", disable=not progress, leave=False)
    for hook in hooks:
        t0 = time.perf_counter()
        test = HangingTest(hook, seed, cfg)
        try:
            key = find_hanging_keyframe(hook, method, seed, budget_scale=budget_scale, config=cfg, test=test)
            bar.update(1)
            entry = {"keyframe": key, "directions": {}, "threshold_N": None, "held_all": None}
            if key["obj_state"] is not None:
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
                    entry["directions"][name] = r
                    bar.update(1)
                falls = [r["force_N"] for r in entry["directions"].values() if r["fell"]]
                entry["threshold_N"] = min(falls) if falls else None
                entry["held_all"] = not falls
                entry["weakest"] = (min((r["force_N"], n) for n, r in entry["directions"].items() if r["fell"])[1]
                                    if falls else None)
            else:
                bar.update(len(DIRECTION_NAMES))
            entry["wall_seconds"] = time.perf_counter() - t0
            out["hooks"][hook] = entry
        finally:
            test.close()
    bar.close()
    return out
