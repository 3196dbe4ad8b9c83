"""The decoupling study from Python (issue 12): ``ddafs.decoupling`` runs the preset's rows,
or a study's own, on the same scenes and seeds, and returns the CLI's record fields.

The rows run here are the single 6-DOF stage at small particle budgets with a short sweep
budget, so that the test stays fast; the preset's own rows are checked by name."""

from __future__ import annotations

import pathlib
import re

import pytest

import ddafs

REPO = pathlib.Path(__file__).resolve().parents[2]
SINGLE = REPO / "examples" / "tasks" / "single-6dof-human.toml"

ROW_FIELDS = {"row", "task", "particles", "subtasks", "wall_s", "peak_heap_bytes", "summary"}
SUMMARY_FIELDS = {
    "episodes",
    "successes",
    "converged",
    "converged_wrong",
    "median_translation",
    "median_rotation",
    "mean_sweeps",
    "mean_path_m",
    "mean_compute_s",
    "mean_compute_per_sweep_s",
    "records",
}


def single(count: int, sweeps: int) -> ddafs.TaskSpec:
    text = SINGLE.read_text()
    assert "count = 16000" in text and "max_sweeps = 45" in text
    text = text.replace("count = 16000", f"count = {count}")
    text = re.sub(r"max_sweeps = 45", f"max_sweeps = {sweeps}", text)
    return ddafs.TaskSpec.from_toml(text)


def reproducible(result: dict) -> list:
    return [
        (r["row"], e["seed"], e["truth"], e["estimate"], e["success"], len(e["sweeps"]))
        for r in result["rows"]
        for e in r["summary"]["records"]
    ]


def test_the_preset_rows_are_the_chain_and_the_single_stage():
    rows = ddafs.decoupling_rows()
    assert [n for n, _ in rows] == [
        "chain",
        "single-6dof",
        "single-6dof-10x",
        "single-6dof-annealed",
    ]
    assert [t.name for _, t in rows] == [
        "human-experiment",
        "single-6dof-human",
        "single-6dof-human-10x",
        "single-6dof-human-annealed",
    ]
    assert all(isinstance(t, ddafs.TaskSpec) for _, t in rows)


def test_a_study_gets_every_record_field_on_the_same_scenes_and_seeds():
    rows = [("small", single(300, 3)), ("large", single(3000, 3))]
    one = ddafs.decoupling(rows, episodes=2, seed=11, threads=1)
    assert (one["preset"], one["episodes"], one["seed"]) == ("decoupling", 2, 11)
    assert [r["row"] for r in one["rows"]] == ["small", "large"]
    for r in one["rows"]:
        assert ROW_FIELDS <= set(r), set(r)
        assert SUMMARY_FIELDS <= set(r["summary"]), set(r["summary"])
        assert r["task"] == "single-6dof-human"
        assert r["subtasks"] == ["S3"]
        s = r["summary"]
        assert s["episodes"] == 2 and len(s["records"]) == 2
        assert 0 <= s["successes"] <= 2
        assert 0 < s["mean_sweeps"] <= 3
        assert s["mean_path_m"] > 0 and s["mean_compute_s"] > 0
        assert isinstance(r["peak_heap_bytes"], int) and r["peak_heap_bytes"] > 0
        assert r["wall_s"] > 0
    assert [r["particles"] for r in one["rows"]] == [300, 3000]
    small, large = one["rows"]
    for a, b in zip(small["summary"]["records"], large["summary"]["records"]):
        assert a["truth"] == b["truth"] and a["seed"] == b["seed"]
    # More particles, more heap at the peak.
    assert large["peak_heap_bytes"] > small["peak_heap_bytes"] + 2700 * 6 * 8
    two = ddafs.decoupling(rows, episodes=2, seed=11, threads=2)
    assert reproducible(one) == reproducible(two)
    other = ddafs.decoupling(rows[:1], episodes=2, seed=12, threads=1)
    assert other["rows"][0]["summary"]["records"][0]["truth"] != small["summary"]["records"][0]["truth"]


@pytest.mark.parametrize(
    "rows, kwargs, message",
    [
        (["annealing"], {}, "'annealing' is not a row"),
        ([("a", "not a task")], {}, "(name, TaskSpec)"),
        ([("a", None), ("a", None)], {}, "must differ"),
        ([("flat", ddafs.TaskSpec.builtin("paper-rectangle"))], {}, "planar"),
        ([], {}, "at least one row"),
        (None, {"episodes": 0}, "at least one scene"),
        (None, {"sensor": "ideal", "faults": ["harsh"]}, "need the arm"),
        (None, {"sensor": "sonar"}, "sonar"),
    ],
)
def test_bad_arguments_are_refused_by_name(rows, kwargs, message):
    if rows and isinstance(rows[0], tuple) and rows[0][1] is None:
        task = single(300, 1)
        rows = [(n, task) for n, _ in rows]
    with pytest.raises(ddafs.DdafsError, match=re.escape(message)):
        ddafs.decoupling(rows, episodes=kwargs.pop("episodes", 1), **kwargs)


def test_the_annealed_row_takes_its_sweeps_in_stages():
    text = SINGLE.read_text().replace("count = 16000", "count = 300")
    text = text.replace("max_sweeps = 45", "max_sweeps = 14")
    old = "resampling = { ess_threshold = 0.5, move_steps = 1 }"
    assert old in text
    annealed = ddafs.TaskSpec.from_toml(
        text.replace(
            old,
            "resampling = { ess_threshold = 0.5, move_steps = 1, anneal = { ess = 0.5, max_stages = 6 } }",
        )
    )
    plain = ddafs.TaskSpec.from_toml(text)
    out = ddafs.decoupling(
        [("plain", plain), ("annealed", annealed)], episodes=2, seed=3, threads=1
    )
    logs = {
        r["row"]: [m for e in r["summary"]["records"] for _, m in e["event_log"]]
        for r in out["rows"]
    }
    staged = [m for m in logs["annealed"] if m.startswith("annealed update in")]
    assert staged, logs["annealed"]
    assert not any(m.startswith("annealed update in") for m in logs["plain"])
    # The preset's own annealed row is the single stage with annealing on.
    rows = dict(ddafs.decoupling_rows())
    assert "anneal" in rows["single-6dof-annealed"].to_toml()
    assert "anneal" not in rows["single-6dof"].to_toml()
    with pytest.raises(ddafs.DdafsError, match=r"resampling\.anneal\.max_stages"):
        ddafs.TaskSpec.from_toml(
            text.replace(old, "resampling = { ess_threshold = 0.5, move_steps = 1, anneal = { max_stages = 0 } }")
        )
