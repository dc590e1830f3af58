"""Control steps per second of the three tasks on the PhysX CPU backend (no gating, just numbers).

For each task and tool-control mode: ``env.step`` (observations, evaluation, reward) and the fast path
``env.unwrapped.step_fast`` (the same action handling and physics substeps, nothing else). Actions hold
the start configuration, so the object rests on the table (contact-heavy but calm). Run:
``python bench/env_steps.py [--steps N]``.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import numpy as np

import maniskill_tooluse  # noqa: F401

TASKS = {"TapePulling-v1": "umbrella", "FishScooping-v1": "shovel", "ScissorsHanging-v1": "treble_hook"}


def _hold_action(env) -> np.ndarray:
    u = env.unwrapped
    if u.tool_control == "direct":
        return u.hold_action()
    # robot mode, delta joint controllers: zero keeps the joint targets
    return np.zeros(env.action_space.shape, dtype=np.float32)


def bench(env_id: str, tool: str, mode: str, steps: int) -> tuple[float, float]:
    env = gym.make(env_id, tool=tool, tool_control=mode, sim_backend="physx_cpu", render_backend="none")
    env.reset(seed=0)
    a = _hold_action(env)
    u = env.unwrapped
    t = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    full = steps / (time.perf_counter() - t)
    env.reset(seed=0)
    t = time.perf_counter()
    for _ in range(steps):
        u.step_fast(a)
    fast = steps / (time.perf_counter() - t)
    env.close()
    return full, fast


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    print(f"machine: {platform.node()} {platform.machine()} {platform.processor() or ''} "
          f"cpus={os.cpu_count()} python={platform.python_version()}")
    print(f"{'task':<20} {'tool':<12} {'mode':<7} {'env.step/s':>11} {'step_fast/s':>12} {'substeps/s (fast)':>18}")
    for env_id, tool in TASKS.items():
        for mode in ("robot", "direct"):
            full, fast = bench(env_id, tool, mode, args.steps)
            sub = fast * 5  # 500 Hz physics / 100 Hz control in every task config
            print(f"{env_id:<20} {tool:<12} {mode:<7} {full:>11.0f} {fast:>12.0f} {sub:>18.0f}", flush=True)


if __name__ == "__main__":
    main()
