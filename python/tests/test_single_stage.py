"""The decoupling study's baseline from Python: a single 6-DOF particle stage over the whole
uncertainty from the first sweep (`single-6dof`), which explores with S1's raster until its
first contact and then probes the mesh's features."""

import math

import numpy as np
import pytest

import ddafs

TABLE = (0.0, 0.0, 0.5, 0.8)


def vblock():
    return ddafs.Mesh.v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03)


def small():
    text = ddafs.TaskSpec.builtin("single-6dof").to_toml().replace("count = 16000", "count = 400", 1)
    return ddafs.TaskSpec.from_toml(text)


def test_the_single_stage_explores_the_table_then_holds_6dof_particles():
    task = ddafs.TaskSpec.builtin("single-6dof")
    assert task.subtasks == ["S3"]
    loc = ddafs.Localizer(small(), vblock(), TABLE, 3)
    assert loc.region == TABLE
    # Nothing is known before the first sweep.
    cov = loc.covariance()
    assert cov.shape == (6, 6) and math.isinf(cov[0, 0])
    with pytest.raises(ddafs.DdafsError, match="no planar subtasks"):
        loc.consistency()
    assert loc.grid() is None and loc.particles() is None and loc.fits() == []
    action = loc.next_action()
    s, e = np.array(action.sweep.start), np.array(action.sweep.end)
    # The raster's first leg: horizontal, along the table's y axis.
    assert abs(s[2] - e[2]) < 1e-9 and abs(s[0] - e[0]) < 1e-9 and abs(e[1] - s[1]) > 0.5
    # The 6-DOF particles span the table from the first sweep.
    loc.observe(action.sweep)
    poses, weights = loc.particles3()
    assert poses.shape == (400, 6)
    assert poses[:, 0].min() < 0.1 and poses[:, 0].max() > 0.4
    assert poses[:, 1].min() < 0.15 and poses[:, 1].max() > 0.65
    assert abs(weights.sum() - 1.0) < 1e-9


def test_a_bad_exploration_names_the_field():
    text = ddafs.TaskSpec.builtin("single-6dof").to_toml().replace('explore = "raster"', 'explore = "spiral"', 1)
    assert 'explore = "spiral"' in text
    with pytest.raises(ddafs.DdafsError, match=r"subtasks\[0\]\.policy\.explore"):
        ddafs.TaskSpec.from_toml(text)
