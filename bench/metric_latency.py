"""Learned-metric query speed vs the paper (§VI Discussion: 0.057 ± 0.019 ms per single query on a CPU;
≈ 29 s for the ≈ 5·10^5 queries of one plan). Prints our figures, labelled with this machine, and the
ratios; never gates anything.

    python bench/metric_latency.py [--task ScissorsHanging --tool treble_hook --metric mee]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

PAPER_SINGLE_MS = 0.057
PAPER_PLAN_S = 29.0
PLAN_QUERIES = 50 * 100 * 100   # VP-STO iterations × candidates × time steps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="ScissorsHanging")
    ap.add_argument("--tool", default="treble_hook")
    ap.add_argument("--metric", default="mee")
    ap.add_argument("--trials", type=int, default=1000)
    args = ap.parse_args()
    from maniskill_tooluse.metric.query import RobustnessModel
    from maniskill_tooluse.robustness.problem import EscapeProblem
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.tasks.spec import load_task

    model = RobustnessModel.for_pair(args.task, args.tool, args.metric)
    spec = load_task(args.task)
    problem = EscapeProblem(spec, load_object(spec.object), load_tool(args.tool))
    rng = np.random.default_rng(0)
    tv = problem.sample_tool_values(10_000, rng)
    obj = problem.sample_object_states(10_000, rng)
    # single queries (one configuration per call, the paper's measurement)
    for i in range(20):
        model(tv[i:i + 1], obj[i:i + 1])
    lat = []
    for i in range(args.trials):
        t0 = time.perf_counter()
        model(tv[i % 10_000:i % 10_000 + 1], obj[i % 10_000:i % 10_000 + 1])
        lat.append(time.perf_counter() - t0)
    lat = np.array(lat) * 1e3
    feats1 = model.features(tv[:1000], obj[:1000])
    net_lat = []
    for i in range(args.trials):
        t0 = time.perf_counter()
        model.predict_features(feats1[i % 1000:i % 1000 + 1])
        net_lat.append(time.perf_counter() - t0)
    net_lat = np.array(net_lat) * 1e3
    # the planner's batch shape: one VP-STO iteration = 100 candidates × 100 steps in one call
    batch = 100 * 100
    reps = PLAN_QUERIES // batch
    tvb = np.resize(tv, (batch, tv.shape[1])) if tv.shape[1] else np.zeros((batch, 0))
    ob = np.resize(obj, (batch, obj.shape[1]))
    model(tvb, ob)
    t0 = time.perf_counter()
    for _ in range(reps):
        model(tvb, ob)
    plan_s = time.perf_counter() - t0
    feats = model.features(tvb, ob)
    t0 = time.perf_counter()
    for _ in range(reps):
        model.predict_features(feats)
    net_s = time.perf_counter() - t0
    cpu = platform.processor() or platform.machine()
    print(f"machine: {cpu}, {os.cpu_count()} cores (shared), numpy {np.__version__}")
    print(f"pair: {args.task}/{args.tool}/{args.metric} ({model.features.width} inputs)")
    print(f"single query, configuration -> unified metric: {lat.mean():.4f} ± {lat.std():.4f} ms "
          f"(median {np.median(lat):.4f}) over {args.trials} (paper 0.057 ± 0.019 ms; ratio paper/ours "
          f"{PAPER_SINGLE_MS / lat.mean():.2f}×)")
    print(f"single query, network only (normalized features -> status, value): {net_lat.mean():.4f} ± "
          f"{net_lat.std():.4f} ms (median {np.median(net_lat):.4f}; ratio paper/ours {PAPER_SINGLE_MS / net_lat.mean():.2f}×)")
    print(f"{PLAN_QUERIES:.0e} queries in batches of {batch}: {plan_s:.3f} s incl. features, {net_s:.3f} s network only "
          f"(paper ≈ 29 s; ratio {PAPER_PLAN_S / plan_s:.0f}×; target < 1 s)")


if __name__ == "__main__":
    main()
