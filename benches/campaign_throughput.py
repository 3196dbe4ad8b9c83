"""ddafs.campaign throughput: in-process and on a two-worker local Dask cluster.

    python benches/campaign_throughput.py [--episodes N] [--particles P] [--json OUT]

One custom cell: the paper's task with P particles (default 2000), the ideal sensor,
the 0.25 x 0.15 m rectangle at N random poses (default 128) on the 1 m table. It runs

* in-process on every core (``executor=None``) and on one thread (``threads=1``);
* on a ``dask.distributed.LocalCluster`` with two worker processes of one thread each,
  with batches of 1, 4, 16 and 64 episodes.

Every run gives the same numbers (checked). The overhead per batch is the workers' time
not spent inside the batch function, per batch: (2 x wall time - the sum of the tasks'
compute time in Dask's task stream) / batches. It holds scheduling, shipping the task,
the scenarios and the Episodes both ways (pickled) and idle time at the end, and is
less disturbed by other load on the machine than a difference of wall times. Prints a
Markdown table with the load average; ``--json`` also writes the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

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
    rows.append(("in-process, every core (batch 32)", t_all, ref.batches, None))
    t_one, r1 = timed(cells=cells, batch_size=32, threads=1)
    assert r1.without_timings() == ref.without_timings()
    rows.append(("in-process, one thread (batch 32)", t_one, r1.batches, None))

    import distributed

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        # Warm-up: the workers import ddafs.
        ddafs.campaign(cells=[cell(4, a.particles)], executor=client, batch_size=1, progress=False)
        overheads = []
        for b in (1, 4, 16, 64):
            with distributed.get_task_stream(client) as ts:
                t, r = timed(cells=cells, executor=client, batch_size=b)
            assert r.without_timings() == ref.without_timings(), b
            compute = sum(
                ss["stop"] - ss["start"]
                for task in ts.data
                for ss in task.get("startstops", [])
                if ss.get("action") == "compute"
            )
            per_batch = (2.0 * t - compute) / r.batches
            overheads.append((b, per_batch))
            rows.append((f"Dask LocalCluster, 2 workers x 1 thread (batch {b})", t, r.batches,
                         per_batch))

    load = os.getloadavg()
    print(f"ddafs {ddafs.__version__}, {a.episodes} episodes, paper task with {a.particles} particles,"
          f" ideal sensor; {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()};"
          f" load average after the run {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}")
    print()
    print("| run | wall time (s) | batches | episodes/s | overhead per batch (ms) |")
    print("|---|---|---|---|---|")
    for name, t, n, o in rows:
        oh = "—" if o is None else f"{o * 1e3:.1f}"
        print(f"| {name} | {t:.2f} | {n} | {a.episodes / t:.1f} | {oh} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({
                "episodes": a.episodes,
                "particles": a.particles,
                "load_average": load,
                "rows": [{"run": n, "seconds": t, "batches": b, "episodes_per_s": a.episodes / t,
                          "overhead_per_batch_s": o} for n, t, b, o in rows],
            }, f, indent=1)


if __name__ == "__main__":
    main()
