"""ddafs.campaign: presets and custom cells, in-process and on a ProcessPoolExecutor, a
two-worker dask.distributed LocalCluster and a local Ray instance, each giving the same
numbers; a worker killed mid-campaign; failures named; JSON, pandas and progress."""

from __future__ import annotations

import functools
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import ddafs
from ddafs import CampaignCell, CampaignError, CampaignResult, DdafsError
from ddafs.campaign import run_batch

PARTICLES = 300
TABLE = (0.0, 0.0, 1.0, 1.0)


def small_cells():
    task = ddafs.TaskSpec.paper_rectangle(particles=PARTICLES)
    rect = ddafs.Rectangle(0.25, 0.15)
    scene = ddafs.Scenario(rect, (0.5, 0.5, 0.0), table=TABLE)
    fixed = [
        ddafs.Scenario(rect, (0.62, 0.41, 0.7), table=TABLE),
        ddafs.Scenario(ddafs.Rectangle(0.2, 0.12), (0.3, 0.6, 2.0), table=TABLE),
    ]
    return [
        CampaignCell(task, scene, episodes=5, seed=3, label="random poses"),
        CampaignCell(task, fixed, episodes=3, seed=8, label="two scenes"),
    ]


@pytest.fixture(scope="module")
def reference():
    """The in-process run everything else is compared with."""
    return ddafs.campaign(cells=small_cells(), batch_size=2, progress=False)


def test_in_process_result(reference):
    r = reference
    assert r.summary["preset"] == "custom"
    assert [c["episodes"] for c in r.cells] == [5, 3]
    assert [c["mode"] for c in r.cells] == ["random poses", "two scenes"]
    assert len(r) == 8 and r.batches == 5 and not r.failures
    e = r.episodes
    assert e["cell"].tolist() == [0] * 5 + [1] * 3
    assert e["episode"].tolist() == [0, 1, 2, 3, 4, 0, 1, 2]
    assert e["seed"].dtype == np.uint64 and e["seed"][1] == 3 + 1_000_003
    assert e["success"].dtype == np.bool_ and e["error_translation"].dtype == np.float64
    # The second cell runs its scenes as given, cycling.
    assert tuple(e["truth_x"][5:8]) == (0.62, 0.3, 0.62)
    # Summaries are built from the episodes.
    c0 = r.cells[0]
    assert c0["successes"] == int(e["success"][:5].sum())
    assert c0["error_translation_m"]["max"] == float(e["error_translation"][:5].max())
    # Batch size and worker count change nothing.
    again = ddafs.campaign(cells=small_cells(), batch_size=3, threads=1, progress=False)
    assert again.without_timings() == r.without_timings()


def test_a_preset_gives_the_cli_fields():
    task = ddafs.TaskSpec.paper_rectangle(particles=PARTICLES)
    r = ddafs.campaign("paper-robot-random", episodes=3, sensor="ideal", task=task, progress=False)
    assert r.summary["preset"] == "paper-robot-random" and r.summary["poses_deg"] == []
    (c,) = r.cells
    for k in ("label", "sensor", "table_m", "particles", "mode", "policy", "episodes", "successes",
              "found", "error_translation_m", "error_yaw_rad", "sweeps", "s2_sweeps", "path_length_m",
              "sweep_compute_ms", "s1_sweep_compute_ms", "worst", "faults", "converged",
              "converged_wrong", "converged_wrong_episodes", "inconsistent", "events"):
        assert k in c, k
    assert c["episodes"] == 3 and c["sensor"] == "ideal" and c["particles"] == 16000
    # The same episodes as `ddafs campaign`: seeds seed + 1 000 003 k.
    assert r.episodes["seed"].tolist() == [1, 1_000_004, 2_000_007]
    with pytest.raises(DdafsError, match="unknown preset"):
        ddafs.campaign("paper-fig10", progress=False)
    with pytest.raises(DdafsError, match="particles"):
        ddafs.campaign("paper-robot", particles=[2000], progress=False)


def test_bad_arguments_are_named():
    with pytest.raises(DdafsError, match="either preset"):
        ddafs.campaign(progress=False)
    with pytest.raises(DdafsError, match="executor must be"):
        ddafs.campaign(cells=small_cells(), executor=42, progress=False)
    with pytest.raises(DdafsError, match="unknown executor 'spark'"):
        ddafs.campaign(cells=small_cells(), executor="spark", progress=False)
    with pytest.raises(DdafsError, match=r"cells\[0\].task must be a TaskSpec"):
        ddafs.campaign(cells=[CampaignCell("task", small_cells()[0].scenario)], progress=False)
    with pytest.raises(DdafsError, match="needs episodes=N"):
        ddafs.campaign(cells=[CampaignCell(small_cells()[0].task, lambda k: None)], progress=False)
    with pytest.raises(DdafsError, match="batch_size"):
        ddafs.campaign(cells=small_cells(), batch_size=0, progress=False)


def always_fails(task, scenarios, episodes, threads=None):
    raise ValueError("boom")


def test_a_failing_batch_is_retried_then_named(reference):
    with pytest.raises(CampaignError) as e:
        ddafs.campaign(cells=small_cells(), batch_size=2, retries=1, batch_function=always_fails,
                       progress=False)
    assert len(e.value.failures) == 5
    assert "cell 0 (random poses) episodes 0-1 (after 2 attempts): ValueError: boom" in str(e.value)
    r = ddafs.campaign(cells=small_cells(), batch_size=2, retries=0, batch_function=always_fails,
                       errors="report", progress=False)
    assert len(r.failures) == 5 and len(r) == 0 and r.cells[0]["episodes"] == 0


def short(task, scenarios, episodes, threads=None):
    return run_batch(task, scenarios, episodes, threads)[:-1]


def test_a_batch_that_loses_episodes_is_a_failure():
    with pytest.raises(CampaignError, match="returned 1 episodes, expected 2"):
        ddafs.campaign(cells=small_cells(), batch_size=2, retries=0, batch_function=short,
                       progress=False)


def test_progress_callback_json_and_pandas(reference, tmp_path):
    calls = []
    r = ddafs.campaign(cells=small_cells(), batch_size=2, progress=lambda d, t: calls.append((d, t)))
    assert calls[-1] == (8, 8) and len(calls) == 5
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    back = CampaignResult.from_json(r.to_json())
    assert back.summary == json.loads(json.dumps(r.summary))
    for k, v in r.episodes.items():
        assert back.episodes[k].dtype == v.dtype, k
        assert back.episodes[k].tolist() == v.tolist(), k
    path = tmp_path / "c.json"
    r.to_json(path)
    assert CampaignResult.from_json(path).without_timings() == r.without_timings()
    with pytest.raises(DdafsError, match="format"):
        CampaignResult.from_json('{"a": 1}')
    df = r.to_pandas()
    assert len(df) == 8 and list(df["seed"]) == r.episodes["seed"].tolist()
    assert df.groupby("cell")["success"].sum().tolist() == [c["successes"] for c in r.cells]


def test_process_pool_executor(reference):
    with ProcessPoolExecutor(max_workers=2) as ex:
        r = ddafs.campaign(cells=small_cells(), executor=ex, batch_size=2, progress=False)
    assert r.without_timings() == reference.without_timings()


@pytest.fixture(scope="module")
def dask_client():
    import distributed  # installed by the test command: never skipped
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_dask_local_cluster_with_two_workers(reference, dask_client):
    assert len(dask_client.scheduler_info()["workers"]) == 2
    r = ddafs.campaign(cells=small_cells(), executor=dask_client, batch_size=2, progress=False)
    assert r.without_timings() == reference.without_timings()


def dies_once(task, scenarios, episodes, threads=None, *, marker):
    """Kills its worker process the first time it runs (a marker file remembers)."""
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return run_batch(task, scenarios, episodes, threads)
    os.close(fd)
    os._exit(1)


def test_a_killed_dask_worker_is_retried(reference, dask_client, tmp_path):
    import cloudpickle

    marker = tmp_path / "killed"
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        r = ddafs.campaign(cells=small_cells(), executor=dask_client, batch_size=2, retries=2,
                           batch_function=functools.partial(dies_once, marker=str(marker)),
                           progress=False, errors="report")
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert marker.exists(), "no worker was killed"
    # The lost batch ran again elsewhere, or is named: nothing is dropped silently.
    if r.failures:
        assert all(f.startswith("cell ") and " episodes " in f for f in r.failures)
        assert len(r) + sum(int(f.split(" episodes ")[1].split("-")[1].split()[0])
                            - int(f.split(" episodes ")[1].split("-")[0]) + 1
                            for f in r.failures) == 8
    else:
        assert r.without_timings() == reference.without_timings()


def test_ray_local_instance(reference):
    import ray  # installed by the test command: never skipped
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        r = ddafs.campaign(cells=small_cells(), executor="ray", batch_size=2, progress=False)
    finally:
        if started:
            ray.shutdown()
    assert r.without_timings() == reference.without_timings()


def test_import_ddafs_imports_no_optional_package():
    import subprocess

    code = (
        "import sys, ddafs; "
        "bad = [m for m in ('pandas', 'dask', 'distributed', 'ray', 'tqdm') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
