"""The Ray engine against the local engine on this machine: labelling throughput (rows per second, the same
job on each, the rows checked equal) and the cost of one Ray task, to choose ``--chunk`` (prints tables,
gates nothing; results of a run here are in ``bench/engines.md``).

1. **Per-task overhead.** A work whose items cost nothing (``engines.probe``), ``--items`` of them on Ray in
   chunks of 1, 8 and 64 (tasks per second and milliseconds per task, with both CPUs busy), and on the local
   pool (items per second).
2. **Labelling.** Each pair's shipped label budget (``configs/labels.yaml``), ``--rows`` rows on the local
   engine then on Ray, alternated ``--repeats`` times (the machine's other jobs change the pace from minute to
   minute); the Ray instance's start (seconds, once) is left out of the rates. A pair's chunk is chosen from
   the overhead of step 1 and its seconds per label (``data/labels/README.md``): a task of at least ~20 × its
   overhead.

    python bench/engines.py                          # both parts, 2 CPUs (≈ 10 min at a load of 15–20 on 2 cores)
    python bench/engines.py --pairs TapePulling/umbrella/mee --rows 40 --repeats 1
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("RAY_AUTH_MODE", "disabled")   # a bench writes no token into ~/.ray

# pair/metric: rows per engine run, rows per Ray task. The first two run by default: rows of ~0.6 s and of ~0.05 s
# (data/labels/README.md, an idle machine). The coat hook's MEE rows are 0.01 s at the median but 2–3 s on its
# held starts (a quarter of them): ~0.5 s on average, 400 rows took 13 min per run at a load of 20.
PAIRS = {"TapePulling/umbrella/mee": (24, 2), "FishScooping/shovel/pcc": (160, 16),
         "ScissorsHanging/coat_hook/mee": (400, 32)}
DEFAULT_PAIRS = ["TapePulling/umbrella/mee", "FishScooping/shovel/pcc"]


def overhead(engine_ray, items: int, cpus: int) -> list[tuple]:
    from maniskill_tooluse.engines import probe
    from maniskill_tooluse.engines.local import LocalEngine

    rows = []
    for chunk in (1, 8, 64):
        engine_ray.chunk = chunk
        got = {}
        engine_ray.map(probe.work(), range(min(64, items)), got.__setitem__)   # warm: the workers exist
        got.clear()
        tasks0 = engine_ray.tasks
        t0 = time.perf_counter()
        engine_ray.map(probe.work(), range(items), got.__setitem__)
        wall = time.perf_counter() - t0
        tasks = engine_ray.tasks - tasks0
        rows.append((f"ray, chunk {chunk}", items / wall, tasks / wall, 1e3 * wall * cpus / tasks))
    local = LocalEngine(cpus)
    walls = []
    for n in (items, 10 * items):             # a new pool each time: its start (processes, imports, setup) cancels
        got = {}
        t0 = time.perf_counter()
        local.map(probe.work(), range(n), got.__setitem__, remaining=n)
        walls.append(time.perf_counter() - t0)
    rows.append((f"local pool, {items} items, its start included", items / walls[0], items / walls[0],
                 1e3 * walls[0] * cpus / items))
    per = (walls[1] - walls[0]) / (9 * items)
    if per > 0:
        rows.append((f"local pool, per item ({10 * items} against {items} items)", 1 / per, 1 / per, 1e3 * per * cpus))
    return rows


def label_rate(task, tool, metric, n, engine, out) -> tuple[float, list]:
    from maniskill_tooluse.datasets.labels import read_dataset
    from maniskill_tooluse.robustness.labels.dataset import LabelJob

    job = LabelJob(task, tool, metric, n, seed=11, out=out, progress=False, overwrite=True, engine=engine)
    t0 = time.perf_counter()
    path = job.run()
    wall = time.perf_counter() - t0
    rows = [{k: repr(v) for k, v in r.items() if k != "seconds"} for r in read_dataset(path)[0].to_pylist()]
    return n / wall, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cpus", type=int, default=2, help="CPUs of the Ray instance and processes of the local pool")
    ap.add_argument("--items", type=int, default=4000, help="probe items of the overhead part")
    ap.add_argument("--pairs", nargs="*", default=DEFAULT_PAIRS, help=f"task/tool/metric of the labelling part (known "
                    f"sizes: {', '.join(PAIRS)})")
    ap.add_argument("--rows", type=int, help="rows per engine run (default: per pair)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--skip-overhead", action="store_true")
    a = ap.parse_args(argv)
    try:
        import ray  # noqa: F401
    except ImportError:
        print("bench/engines.py: ray is not installed (pip install -e '.[ray]'); skipped")
        return 0
    from maniskill_tooluse.engines.local import LocalEngine
    from maniskill_tooluse.engines.ray_engine import RayEngine

    import ray

    from maniskill_tooluse.machine import machine_line

    print(f"bench/engines.py, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: {machine_line()}; Ray "
          f"{ray.__version__}, Python {platform.python_version()}")
    print("The machine is shared with other jobs: absolute rates move with its load from minute to minute; the "
          "Ray / local ratio of runs alternated in one invocation is the figure to compare.", flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="bench-engines-"))
    t0 = time.perf_counter()
    ray_engine = RayEngine(workers=a.cpus, temp_dir=str(tmp / "ray")).connect()
    started = time.perf_counter() - t0
    print(f"Ray instance with {a.cpus} CPUs: started and its node checked in {started:.1f} s (left out of the "
          f"rates below); load average {os.getloadavg()[0]:.1f}", flush=True)
    try:
        if not a.skip_overhead:
            print("\n| engine | items/s | tasks/s | ms per task (× CPUs) |\n|---|---|---|---|")
            for name, ips, tps, ms in overhead(ray_engine, a.items, a.cpus):
                print(f"| {name} | {ips:.0f} | {tps:.0f} | {ms:.2f} |", flush=True)
        print("\nLocal: a new pool per job (its processes' start, imports and setup included); Ray: the instance above "
              "(each worker's setup per job included).")
        print("\n| job | rows | chunk | local rows/s | Ray rows/s | Ray / local | per run | rows equal |\n"
              "|---|---|---|---|---|---|---|---|")
        for pair in a.pairs:
            task, tool, metric = pair.split("/")
            n, chunk = PAIRS.get(pair, (100, 4))
            n = a.rows or n
            ray_engine.chunk = chunk
            local_rates, ray_rates, same = [], [], True
            for r in range(a.repeats):
                rate, local_rows = label_rate(task, tool, metric, n, LocalEngine(a.cpus), tmp / f"local{r}")
                local_rates.append(rate)
                rate, ray_rows = label_rate(task, tool, metric, n, ray_engine, tmp / f"ray{r}")
                ray_rates.append(rate)
                same &= ray_rows == local_rows
            lo, ra = sum(local_rates) / len(local_rates), sum(ray_rates) / len(ray_rates)
            runs = " ".join(f"{r / q:.2f}" for r, q in zip(ray_rates, local_rates))
            print(f"| {pair} | {n} × {a.repeats} | {chunk} | {lo:.2f} | {ra:.2f} | {ra / lo:.2f} | {runs} | {same} |",
                  flush=True)
    finally:
        ray_engine.close()
    print(f"\nload average at the end {os.getloadavg()[0]:.1f} (2 cores: above 2, other jobs shared the CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
