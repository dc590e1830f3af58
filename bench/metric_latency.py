"""Learned-metric query speed vs the paper (§VI Discussion: 0.057 ± 0.019 ms per single query on a CPU;
≈ 29 s for the ≈ 5·10^5 queries of one plan). Prints our figures, labelled with this machine, and the
ratios, today's query path (numpy features) against the compiled one, in one run; never gates anything.

    python bench/metric_latency.py [--task ScissorsHanging --tool treble_hook --metric mee]
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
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
    from maniskill_tooluse.metric.model import clamp_value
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

    def old(t, o):   # the query path before issue 27: numpy features (FeatureMap), the network on the BLAS threads
        xn = (np.asarray(model.features(t, o), np.float32) - model.x_mean) / model.x_std   # as loaded (two here)
        logit, v = model.folded._forward(xn)
        v = clamp_value(model.metric, v * model.v_std + model.v_mean)
        return model.unified(0.5 * (1.0 + np.tanh(0.5 * logit)), v)

    def new(t, o):
        return model(t, o).unified

    # single queries (one configuration per call, the paper's measurement), old and new interleaved;
    # CPU time of this thread (the machine is shared: wall time includes waiting for a core)
    lat = {"old": ([], []), "new": ([], [])}
    for f in (old, new):
        for i in range(20):
            f(tv[i:i + 1], obj[i:i + 1])
    for i in range(args.trials):
        j = i % 10_000
        for name, f in (("old", old), ("new", new)):
            w, c = time.perf_counter(), time.thread_time()
            f(tv[j:j + 1], obj[j:j + 1])
            lat[name][0].append(time.thread_time() - c)
            lat[name][1].append(time.perf_counter() - w)
    feats1 = model.fast_features(tv[:1000], obj[:1000])
    net_lat = []
    for i in range(args.trials):
        t0 = time.thread_time()
        model.predict_features(feats1[i % 1000:i % 1000 + 1])
        net_lat.append(time.thread_time() - t0)
    net_lat = np.array(net_lat) * 1e3
    # the planner's batch shape: one VP-STO iteration = 100 candidates × 100 steps in one call
    batch = 100 * 100
    reps = PLAN_QUERIES // batch
    tvb = np.resize(tv, (batch, tv.shape[1])) if tv.shape[1] else np.zeros((batch, 0))
    ob = np.resize(obj, (batch, obj.shape[1]))
    cpu, wall = {}, {}
    for name, f in (("old", old), ("new", new), ("old", old), ("new", new)):
        f(tvb, ob)
        t0, w0 = _cpu(), time.perf_counter()
        for _ in range(reps):
            f(tvb, ob)
        cpu[name] = min(cpu.get(name, np.inf), _cpu() - t0)
        wall[name] = min(wall.get(name, np.inf), time.perf_counter() - w0)
    feats = model.fast_features(tvb, ob)
    t0 = _cpu()
    for _ in range(reps):
        model.predict_features(feats)
    net_s = _cpu() - t0
    cpu_name = platform.processor() or platform.machine()
    print(f"machine: {cpu_name}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; numpy {np.__version__}; "
          "times are CPU time of this process (threads included) unless called wall")
    print(f"pair: {args.task}/{args.tool}/{args.metric} ({model.features.width} inputs)")
    for name in ("old", "new"):
        c, w = (np.array(x) * 1e3 for x in lat[name])
        print(f"single query {name}, configuration -> unified metric: {c.mean():.4f} ± {c.std():.4f} ms CPU "
              f"(median {np.median(c):.4f}; wall median {np.median(w):.4f}) over {args.trials} (paper 0.057 ± 0.019 ms; "
              f"ratio paper/ours {PAPER_SINGLE_MS / c.mean():.2f}×)")
    print(f"single query old/new: {np.mean(lat['old'][0]) / np.mean(lat['new'][0]):.2f}× (CPU mean), "
          f"{np.median(lat['old'][1]) / np.median(lat['new'][1]):.2f}× (wall median)")
    print(f"single query, network only (normalized features -> status, value): {net_lat.mean():.4f} ± "
          f"{net_lat.std():.4f} ms CPU (median {np.median(net_lat):.4f})")
    print(f"{PLAN_QUERIES:.0e} queries in batches of {batch}: old {cpu['old']:.3f} s, new {cpu['new']:.3f} s "
          f"(old/new {cpu['old'] / cpu['new']:.2f}×), network only {net_s:.3f} s (paper ≈ 29 s; ratio "
          f"{PAPER_PLAN_S / cpu['new']:.0f}×; target ≤ 0.5 s on an idle machine)")
    print(f"{PLAN_QUERIES:.0e} queries, wall: old {wall['old']:.3f} s, new {wall['new']:.3f} s "
          f"(old/new {wall['old'] / wall['new']:.2f}×; old: the network on the BLAS's threads, new: on one thread)")


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


if __name__ == "__main__":
    main()
