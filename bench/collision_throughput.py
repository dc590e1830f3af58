"""Collision-check throughput per object–tool pair: numba checker vs PhysX vs python-fcl.

Configurations are sampled as in the agreement test (object root uniformly around the tool's work
frame, random orientation and joint angles, ~25–55 % colliding). Numba is timed on batches of 4096 with
one thread and with all threads, for ``collides`` (margin 0 and 5 mm) and ``distance``, and for single
configurations (the cost of one call from a planner's validity checker). No gating: prints a table.

    python bench/collision_throughput.py [--n 4096] [--physx-n 2000] [--synthetic]
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "robustness"))  # the agreement test's pairs and sampler

from collision_cases import TOOL_POSE, load_pair, pick_scale, sample_configs, synthetic_pairs, task_pairs  # noqa: E402
from maniskill_tooluse.robustness.collision.numba_checker import CollisionChecker, numba_threads  # noqa: E402


def rate(fn, n_items: int, repeats: int = 5) -> float:
    """Items per second of ``fn()`` (which handles n_items): the best of ``repeats`` timed calls, as
    the machine is shared and the best run is the one least disturbed."""
    fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n_items / best


def machine_label() -> str:
    from maniskill_tooluse.machine import machine_info

    m = machine_info()
    return f"{m['cpu'] or 'unknown CPU'}, {m['cores']} cores, {platform.python_implementation()} {m['python']}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4096, help="numba batch size")
    ap.add_argument("--physx-n", type=int, default=1000, help="configurations timed with PhysX and FCL")
    ap.add_argument("--synthetic", action="store_true", help="also the three synthetic pairs")
    ap.add_argument("--no-fcl", action="store_true")
    args = ap.parse_args()

    import numba

    from maniskill_tooluse.robustness.collision.physx_checker import PhysxCollisionChecker
    fcl_cls = None
    if not args.no_fcl:
        try:
            from maniskill_tooluse.robustness.collision.fcl_checker import FclCollisionChecker as fcl_cls
        except ImportError:
            print("python-fcl not importable: skipping FCL")

    pairs = [(f"{o}/{t}", load_pair(o, t)) for o, t in task_pairs()]
    if args.synthetic:
        pairs += [(name, (o, t)) for name, o, t in synthetic_pairs()]
    threads = numba_threads()
    print(f"machine: {machine_label()}; numba threads available: {threads}")
    t0 = time.perf_counter()
    CollisionChecker(*synthetic_pairs()[0][1:])
    print(f"first checker construction (compile or cache load): {time.perf_counter() - t0:.2f} s")
    head = (f"{'pair':28s} {'pieces':>7s} {'coll':>5s} | {'nb 1thr':>9s} {'nb ' + str(threads) + 'thr':>9s} "
            f"{'nb m5mm':>9s} {'nb dist':>9s} {'nb call':>8s} | {'physx':>7s} {'fcl':>7s} | "
            f"{'nb/physx':>8s} {'nb/fcl':>7s}")
    print("configurations per second (nb = numba, batch %d; 'nb call' = one configuration per call;"
          " ratios use 1 thread)" % args.n)
    print(head)
    print("-" * len(head))
    for name, got in pairs:
        if isinstance(got, str):
            print(f"{name:28s} skipped: {got}")
            continue
        obj, tool = got
        rng = np.random.default_rng(0)
        nb = CollisionChecker(obj, tool)
        scale = pick_scale(nb, obj, tool, rng)
        poses = sample_configs(obj, tool, args.n, rng, scale)
        coll = nb.collides(poses, TOOL_POSE).mean()
        numba.set_num_threads(1)
        r1 = rate(lambda: nb.collides(poses, TOOL_POSE), args.n)
        numba.set_num_threads(threads)
        rn = rate(lambda: nb.collides(poses, TOOL_POSE), args.n)
        rm = rate(lambda: nb.collides(poses, TOOL_POSE, 0.005), args.n)
        rd = rate(lambda: nb.distance(poses, TOOL_POSE), args.n)
        one = poses[:200]
        rc = rate(lambda: [nb.collides(one[i], TOOL_POSE) for i in range(len(one))], len(one))
        sub = poses[: args.physx_n]
        px = PhysxCollisionChecker(obj, tool)
        rp = rate(lambda: px.collides(sub, TOOL_POSE), len(sub), repeats=2)
        rf = float("nan")
        if fcl_cls is not None:
            fc = fcl_cls(obj, tool)
            rf = rate(lambda: fc.collides(sub, TOOL_POSE), len(sub), repeats=2)
        n_pieces = f"{len(obj.pieces)}x{len(tool.pieces)}"
        print(f"{name:28s} {n_pieces:>7s} {coll:5.2f} | {r1:9.0f} {rn:9.0f} {rm:9.0f} {rd:9.0f} {rc:8.0f} | "
              f"{rp:7.0f} {rf:7.0f} | {r1 / rp:8.0f} {r1 / rf:7.0f}")


if __name__ == "__main__":
    main()
