"""ddafs.campaign throughput: in-process and on a two-worker local Dask cluster.

    python benches/campaign_throughput.py [--episodes N] [--particles P] [--json OUT]

One custom cell: the paper's task with P particles (default 2000), the ideal sensor,
the 0.25 x 0.15 m rectangle at N random poses (default 128) on the 1 m table. It runs

* in-process on every core (``executor=None``) and on one thread (``threads=1``);
* on a ``dask.distributed.LocalCluster`` with two worker processes of one thread each,
  with batches of 1, 4, 16 and 64 episodes.

Every run gives the same numbers (checked). The overhead per batch is the slope of the
Dask wall time against the number of batches (least squares over the batch sizes), times
the two workers: what scheduling, pickling and shipping one batch costs a worker. Prints a
Markdown table; ``--json`` also writes the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

import ddafs


def cell(episodes: int, particles: int) -> ddafs.CampaignCell:
    task = ddafs.TaskSpec.paper_rectangle(particles=particles)
    scene = ddafs.Scenario(ddafs.Rectangle(0.25, 0.15), (0.5, 0.5, 0.0), table=(0.0, 0.0, 1.0, 1.0))
    return ddafs.CampaignCell(task, scene, episodes=episodes, seed=1, label=f"{particles} particles")


def timed(**kw):
    t0 = time.perf_counter()
    r = ddafs.campaign(progress=False, **kw)
    return time.perf_counter() - t0, r


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=128)
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    cells = [cell(a.episodes, a.particles)]
    rows = []

    # Warm-up (page in the library, the thread pool).
    ddafs.campaign(cells=[cell(4, a.particles)], progress=False)

    t_all, ref = timed(cells=cells, batch_size=32)
    rows.append(("in-process, every core (batch 32)", t_all, ref.batches))
    t_one, r1 = timed(cells=cells, batch_size=32, threads=1)
    assert r1.without_timings() == ref.without_timings()
    rows.append(("in-process, one thread (batch 32)", t_one, r1.batches))

    import distributed

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        # Warm-up: the workers import ddafs.
        ddafs.campaign(cells=[cell(4, a.particles)], executor=client, batch_size=1, progress=False)
        dask = []
        for b in (1, 4, 16, 64):
            t, r = timed(cells=cells, executor=client, batch_size=b)
            assert r.without_timings() == ref.without_timings(), b
            dask.append((b, t, r.batches))
            rows.append((f"Dask LocalCluster, 2 workers x 1 thread (batch {b})", t, r.batches))
    nb = np.array([d[2] for d in dask], dtype=float)
    tt = np.array([d[1] for d in dask])
    slope, intercept = np.polyfit(nb, tt, 1)
    overhead_ms = 2.0 * slope * 1e3

    print(f"ddafs {ddafs.__version__}, {a.episodes} episodes, paper task with {a.particles} particles,"
          f" ideal sensor; {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    print()
    print("| run | wall time (s) | batches | episodes/s |")
    print("|---|---|---|---|")
    for name, t, n in rows:
        print(f"| {name} | {t:.2f} | {n} | {a.episodes / t:.1f} |")
    print()
    print(f"Dask overhead per batch (slope x 2 workers): {overhead_ms:.1f} ms; "
          f"fitted time with no batch overhead: {intercept:.2f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({
                "episodes": a.episodes,
                "particles": a.particles,
                "rows": [{"run": n, "seconds": t, "batches": b, "episodes_per_s": a.episodes / t}
                         for n, t, b in rows],
                "dask_overhead_per_batch_ms": overhead_ms,
            }, f, indent=1)


if __name__ == "__main__":
    main()
