"""``tooluse-demo``: one scripted episode per task in direct tool control, one line of results each.

The scripts are simple hand-written motions (not the planner): TapePulling slides the umbrella's crook
around the roll and pulls it toward the robot; FishScooping slides the wide shovel under the fish against
the block and lifts it; ScissorsHanging picks the scissors up with the free suction cup, carries them
over the hook and lets go. Each prints the tool, the number of steps, the object's displacement, the
task's success and the wall time.
"""
from __future__ import annotations

import sys
import time

import gymnasium as gym
import numpy as np

from ..geometry.transforms import make_pose, matrix_to_rpy


def _ramp(a: np.ndarray, b: np.ndarray, n: int) -> list[np.ndarray]:
    """n configurations from a (exclusive) to b (inclusive), smoothstep-timed (rest to rest)."""
    s = np.arange(1, n + 1) / n
    s = s * s * (3 - 2 * s)
    return [a + (b - a) * si for si in s]


def tape_pulling_script(env) -> list[np.ndarray]:
    """Tool (x, y, yaw) waypoints for the umbrella, whose crook opens toward -x: pass the roll on its -y
    side (the shaft stays clear of it), step in behind it, pull the roll to x = 0.30 m, wait."""
    roll = env.object_state()[0][:3, 3]
    start = np.array([0.55, 0.0, 0.0])
    side = np.array([0.55, roll[1] - 0.20, 0.0])
    past = np.array([roll[0] + 0.16, roll[1] - 0.20, 0.0])
    behind = np.array([roll[0] + 0.16, roll[1], 0.0])
    pulled = np.array([0.30, roll[1], 0.0])
    return (_ramp(start, side, 8) + _ramp(side, past, 12) + _ramp(past, behind, 10) + _ramp(behind, pulled, 60)
            + [pulled] * 10)


def fish_scooping_script(env) -> list[np.ndarray]:
    """Tool (x, z, pitch) waypoints: tip the blade's leading edge down to the table, slide it under the
    fish against the block, tilt the leading edge up and lift."""
    z0 = env.task_spec.tool_space.nominal[2, 3]
    reach = float(env.tool_body.mesh()[0][:, 0].max())  # leading edge ahead of the tool frame (m)
    dip = np.arcsin(min(0.9, max(z0 - 0.001, 0.0) / reach))  # leading edge 1 mm above the table
    start = np.array([0.10, z0, 0.0])
    tipped = np.array([0.10, z0, dip])
    under = np.array([0.30, z0, dip])
    lifted = np.array([0.26, 0.16, np.radians(-20.0)])
    return _ramp(start, tipped, 5) + _ramp(tipped, under, 50) + _ramp(under, lifted, 35) + [lifted] * 10


def scissors_hanging_script(env) -> list[np.ndarray]:
    """Cup (x, y, z, roll, pitch, yaw) + suction waypoints: press the cup on blade A's shank, suck, lift,
    turn the scissors blade-down, thread ring A over the hook's upturned tip, slide it down the bend to
    1 cm above its resting height, release, back off."""
    body = env.object_body
    root = env.object_state()[0]
    # cup on blade A's shank between ring A and the pivot, approaching along the scissors' -z
    gx, gy = 0.045, -0.012
    top = max(float((p.core_points[:, 2] + p.core_radius).max()) for p in body.links[0].pieces
              if p.core_points[:, 0].min() <= gx <= p.core_points[:, 0].max()
              and p.core_points[:, 1].min() <= gy <= p.core_points[:, 1].max())
    grip = make_pose((gx, gy, top), (0.0, 1.0, 0.0, 0.0))
    hook, work = env.tool_pose(), env.tool_pose() @ env.work_frame
    nominal = env.task_spec.object_space.nominal
    r_in = body.info.get("ring_inner_radius", 0.0)
    # the working prong's highest point beyond the work point: its upturned tip
    v = env.tool_body.mesh()[0]
    w_local = env.work_frame[:3, 3]
    prong = v[(np.abs(v[:, 1] - w_local[1]) < 0.01) & (v[:, 0] > w_local[0])]
    tip_local = prong[np.argmax(prong[:, 2])]
    tip = hook[:3, :3] @ tip_local + hook[:3, 3]

    def ring_at(p, tilt=0.0):
        """Scissors root pose with ring A's centre at world point p, hanging (nominal orientation) turned
        by ``tilt`` about the world y axis (90 deg: ring flat, blades pointing away from the wall)."""
        t = np.eye(4)
        c, s_ = np.cos(tilt), np.sin(tilt)
        t[:3, :3] = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]]) @ (work @ nominal)[:3, :3]
        t[:3, 3] = p
        return t

    def cfg(t, lift=0.0):
        return np.concatenate([t[:3, 3] + [0, 0, lift], matrix_to_rpy(t)])

    hang_p = work[:3, 3] + [0, 0, 0.01 - r_in]
    park = cfg(env.cup_start)
    above = cfg(root @ grip, 0.08)
    touch = cfg(root @ grip, -0.001)
    carry = cfg(root @ grip, 0.20)
    # the side of the wall the robot is on: blades point this way while the ring is threaded
    flat = np.pi / 2 if (hook[:3, :3] @ [1.0, 0, 0])[0] < 0 else -np.pi / 2
    over_tip = cfg(ring_at(tip + [0, 0, 0.03], flat) @ grip)
    on_tip = cfg(ring_at(tip + [0, 0, -0.008], flat) @ grip)
    halfway = cfg(ring_at(0.5 * (tip + hang_p), flat / 2) @ grip)
    at = cfg(ring_at(hang_p) @ grip)
    away = at + np.concatenate([hook[:3, :3] @ [0.08, 0.0, 0.0], np.zeros(3)])
    # unwrap the angles so that every ramp turns the short way
    seq = [park, above, touch, carry, over_tip, on_tip, halfway, at, away]
    for i in range(1, len(seq)):
        d = (seq[i][3:] - seq[i - 1][3:] + np.pi) % (2 * np.pi) - np.pi
        seq[i] = np.concatenate([seq[i][:3], seq[i - 1][3:] + d])
    park, above, touch, carry, over_tip, on_tip, halfway, at, away = seq
    off, on = -1.0, 1.0
    steps = [(q, off) for q in _ramp(park, above, 12) + _ramp(above, touch, 8)]
    steps += [(touch, on)] * 2
    steps += [(q, on) for q in _ramp(touch, carry, 10) + _ramp(carry, over_tip, 22) + _ramp(over_tip, on_tip, 8)
              + _ramp(on_tip, halfway, 6) + _ramp(halfway, at, 6)]
    steps += [(at, on)] * 3 + [(at, off)] * 2
    steps += [(q, off) for q in _ramp(at, away, 8)]
    steps += [(away, off)] * (150 - len(steps))
    return [np.append(q, s) for q, s in steps]


SCRIPTS = {
    "TapePulling-v1": ("umbrella", tape_pulling_script),
    "FishScooping-v1": ("wide_shovel", fish_scooping_script),
    "ScissorsHanging-v1": ("treble_hook", scissors_hanging_script),
}


def run_episode(env_id: str, tool: str | None = None, seed: int = 0) -> dict:
    """Run one scripted direct-control episode; returns tool, steps, displacement (m), success, wall time (s)."""
    default_tool, script = SCRIPTS[env_id]
    tool = tool or default_tool
    t0 = time.perf_counter()
    env = gym.make(env_id, tool=tool, tool_control="direct", sim_backend="physx_cpu", render_backend="none")
    u = env.unwrapped
    env.reset(seed=seed)
    start = u.object_com()
    waypoints = script(u)
    info = {}
    steps = 0
    for w in waypoints:
        extra = w[len(u._lo):]
        action = np.concatenate([u.values_to_action(w[: len(u._lo)]), extra]).astype(np.float32)
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
        if bool(truncated[0]):
            break
    moved = float(np.linalg.norm(u.object_com() - start))
    out = dict(env=env_id, tool=tool, steps=steps, displacement=moved, success=bool(info["success"][0]),
               wall_time=time.perf_counter() - t0)
    env.close()
    return out


def main(argv=None) -> int:
    from ..cli.args import Parser, seed, task_name
    from ..config import USER_ERRORS, user_error

    parser = Parser(prog="tooluse-demo", description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=seed, default=0)
    parser.add_argument("--task", type=task_name, action="append",
                        help=f"task (TapePulling, tape_pulling or TapePulling-v1; repeatable; default: all)")
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:   # a bad argument (printed in one line) or --help
        return int(e.code or 0)
    ids = list(SCRIPTS) if not args.task else list(dict.fromkeys(f"{t}-v1" for t in args.task))
    unscripted = [i for i in ids if i not in SCRIPTS]
    if unscripted:
        print(f"tooluse-demo: error: argument --task: no demo script for {unscripted[0].removesuffix('-v1')}; "
              f"scripted: {', '.join(i.removesuffix('-v1') for i in SCRIPTS)}", file=sys.stderr)
        return 2
    import maniskill_tooluse  # noqa: F401  (registers the ids)

    try:
        for env_id in ids:
            r = run_episode(env_id, seed=args.seed)
            print(f"{r['env']:<20} tool={r['tool']:<12} steps={r['steps']:>4}  object moved {r['displacement']:.3f} m  "
                  f"success={r['success']}  wall {r['wall_time']:.2f} s", flush=True)
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        return user_error("tooluse-demo", e)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
