"""Hostile arrays at every array argument of ddafs's Python API (issue 10, "Inputs nobody
should trust").

For each argument that takes a numpy array or a sequence of numbers, the same valid value is
passed as: a strided view, a Fortran-order copy, a negative-stride view, a big-endian copy,
int and float32 arrays, bool / complex / object / str arrays, a 0-d and a 3-d array, the
wrong number of columns, NaN- and inf-filled, empty, a broadcast (10**8, k) view that costs
numpy no memory, a ragged list and None.

The policy, the same for every argument:

* any layout of real numbers (strided, Fortran, negative strides, other byte order) and any
  int or float dtype is accepted and converted to float64, and gives exactly the answer of
  the equivalent C-contiguous float64 array;
* bool, complex, object, str and datetime arrays are refused with ``DdafsError`` naming the
  dtype; so are wrong shapes, non-finite values, and arrays above
  ``MAX_ARRAY_ELEMENTS`` (3 x 10**7 elements), before anything is copied;
* never an abort, never a silent wrong answer.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
import pytest

import ddafs
from ddafs import DdafsError

R = 0.0125
RECT = ddafs.Rectangle(0.25, 0.15)
SWEEP = ddafs.Sweep((0.0, 0.1), (1.0, 0.1), R)
UP = np.eye(3)

POSES = np.array([[0.5, 0.12, 0.1], [0.4, 0.3, 1.0], [0.2, 0.2, -0.5], [0.7, 0.05, 2.0]])
CENTERS = POSES[:, :2].copy()
VERTS = np.asarray(RECT.vertices)


def _grid() -> ddafs.GridBelief:
    return ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 0.1, RECT, R)


def _belief() -> ddafs.ParticleBelief:
    return ddafs.ParticleBelief(RECT, POSES, R)


def _out(x: Any) -> Any:
    """A call's result in a comparable form."""
    if isinstance(x, ddafs.ParticleBelief):
        return (np.asarray(x.poses), np.asarray(x.weights))
    if isinstance(x, ddafs.WrenchContact):
        return (x.point, x.normal, x.force, x.torque_residual)
    if isinstance(x, list):
        return [(s.start, s.end, k) for s, k in x]
    return x


# name -> (valid value, call taking the array)
ARGS: dict[str, tuple[np.ndarray, Callable[[Any], Any]]] = {
    "ConvexPolygon.vertices": (VERTS, lambda a: ddafs.ConvexPolygon(a).vertices),
    "Sweep.start": (np.array([0.0, 0.1]), lambda a: ddafs.Sweep(a, (1.0, 0.1), R).start),
    "Sweep.end": (np.array([1.0, 0.1]), lambda a: ddafs.Sweep((0.0, 0.1), a, R).end),
    "Contact.point": (np.array([0.3, 0.2]), lambda a: ddafs.Contact(a, (0.0, 1.0)).point),
    "Contact.normal": (np.array([0.0, 2.0]), lambda a: ddafs.Contact((0.3, 0.2), a).normal),
    "penetration_depth.centers": (
        CENTERS,
        lambda a: ddafs.penetration_depth(0.15, SWEEP, a),
    ),
    "depth_alpha.centers": (CENTERS, lambda a: ddafs.depth_alpha(RECT, SWEEP, a)),
    "intersected_area.poses": (POSES, lambda a: ddafs.intersected_area(RECT, SWEEP, a)),
    "no_contact_likelihood.poses": (
        POSES,
        lambda a: ddafs.no_contact_likelihood(RECT, SWEEP, a, log=True),
    ),
    "contact_likelihood.poses": (
        POSES,
        lambda a: ddafs.contact_likelihood(
            RECT, a, ddafs.Contact((0.4, 0.05), (0.0, -1.0)), 0.005, 0.1, log=True
        ),
    ),
    "ParticleBelief.poses": (POSES, lambda a: ddafs.ParticleBelief(RECT, a, R)),
    "ParticleBelief.weights": (
        np.array([0.1, 0.2, 0.3, 0.4]),
        lambda a: ddafs.ParticleBelief(RECT, POSES, R, weights=a),
    ),
    "ParticleBelief.update_blocked.start": (
        np.array([0.5, 0.12]),
        lambda a: _belief().update_blocked(a),
    ),
    "Scenario.pose": (
        np.array([0.5, 0.5, 0.3]),
        lambda a: ddafs.Scenario(RECT, a, (0.0, 0.0, 1.0, 1.0)).pose,
    ),
    "contact_from_wrench.force": (
        np.array([0.0, 0.0, 5.0]),
        lambda a: ddafs.contact_from_wrench(a, (0.0, 0.0, 0.0), (0.3, 0.2, 0.05), R),
    ),
    "contact_from_wrench.torque": (
        np.array([0.0, 0.0, 0.0]),
        lambda a: ddafs.contact_from_wrench((0.0, 0.0, 5.0), a, (0.3, 0.2, 0.05), R),
    ),
    "contact_from_wrench.tip_centre": (
        np.array([0.3, 0.2, 0.05]),
        lambda a: ddafs.contact_from_wrench((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), a, R),
    ),
    "contact_from_wrench.sensor_position": (
        np.array([0.3, 0.2, 0.25]),
        lambda a: ddafs.contact_from_wrench(
            (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.3, 0.2, 0.05), R, a, UP
        ),
    ),
    "contact_from_wrench.sensor_rotation": (
        UP,
        lambda a: ddafs.contact_from_wrench(
            (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.3, 0.2, 0.05), R, (0.3, 0.2, 0.25), a
        ),
    ),
    "face_candidates.offsets": (
        np.array([-0.3, 0.0, 0.3]),
        lambda a: ddafs.face_candidates(RECT, (0.5, 0.5, 0.2), R, 0.05, 0.2, offsets=a),
    ),
    "face_candidates.angles_deg": (
        np.array([0.0, 20.0]),
        lambda a: ddafs.face_candidates(RECT, (0.5, 0.5, 0.2), R, 0.05, 0.2, angles_deg=a),
    ),
    "motion_cost.tip": (np.array([0.2, 0.3]), lambda a: ddafs.motion_cost(SWEEP, tip=a)),
    "reward_terms.tip": (
        np.array([0.2, 0.3]),
        lambda a: ddafs.reward_terms(_belief(), SWEEP, tip=a)["motion"],
    ),
}

NAMES = sorted(ARGS)
# Arguments for which None is the documented default, not a hostile value.
OPTIONAL = {
    "Contact.normal",
    "ParticleBelief.weights",
    "contact_from_wrench.sensor_position",
    "contact_from_wrench.sensor_rotation",
    "face_candidates.offsets",
    "face_candidates.angles_deg",
    "motion_cost.tip",
    "reward_terms.tip",
}


def _strided(v: np.ndarray) -> np.ndarray:
    big = np.zeros((2 * v.shape[0],) + v.shape[1:])
    big[::2] = v
    out = big[::2]
    assert not out.flags.c_contiguous
    return out


def _negative(v: np.ndarray) -> np.ndarray:
    out = v[::-1].copy()[::-1]
    assert out.strides[0] < 0
    return out


def _fortran(v: np.ndarray) -> np.ndarray:
    if v.ndim < 2:
        return _strided(v)
    out = np.asfortranarray(v)
    assert not out.flags.c_contiguous
    return out


# Same values, another layout or dtype: the answer of the C-contiguous float64 array.
SAME = {
    "strided": _strided,
    "fortran": _fortran,
    "negative-stride": _negative,
    "big-endian": lambda v: v.astype(">f8"),
    "list": lambda v: v.tolist(),
}
# Another dtype of real numbers: converted to float64 (int truncates the values first).
CONVERTED = {
    "float32": lambda v: v.astype(np.float32),
    "int": lambda v: (v * 10).astype(np.int64),
    "uint8": lambda v: np.abs(v * 10).astype(np.uint8),
}
REFUSED_DTYPE = {
    "bool": (lambda v: v.astype(bool), "dtype bool"),
    "complex": (lambda v: v.astype(complex), "dtype complex128"),
    "object": (lambda v: v.astype(object), "dtype object"),
    "str": (lambda v: v.astype(str), "dtype <U"),
    "datetime": (lambda v: np.zeros(v.shape, dtype="datetime64[s]"), "dtype datetime64"),
    "None": (lambda v: None, "dtype object"),
}


def _same_answer(got: Any, want: Any) -> None:
    got, want = _out(got), _out(want)
    if isinstance(want, tuple) and want and isinstance(want[0], np.ndarray):
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)
    elif isinstance(want, np.ndarray):
        np.testing.assert_array_equal(got, want)
    else:
        assert got == want


def _call(fn: Callable[[Any], Any], a: Any) -> Any:
    """The result, or the DdafsError raised (the only exception a conversion may cause)."""
    try:
        return fn(a)
    except DdafsError as e:
        return ("DdafsError", str(e))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("variant", sorted(SAME))
def test_other_layouts_of_float64_give_the_same_answer(name, variant):
    valid, fn = ARGS[name]
    _same_answer(fn(SAME[variant](valid)), fn(np.ascontiguousarray(valid, dtype=np.float64)))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("variant", sorted(CONVERTED))
def test_int_and_float32_are_converted_to_float64(name, variant):
    valid, fn = ARGS[name]
    a = CONVERTED[variant](valid)
    as_f64 = np.ascontiguousarray(a, dtype=np.float64)
    got, want = _call(fn, a), _call(fn, as_f64)
    if isinstance(want, tuple) and want and want[0] == "DdafsError":
        assert got == want
    else:
        _same_answer(got, want)


@pytest.mark.parametrize(
    "name,variant",
    [
        (n, v)
        for n in NAMES
        for v in sorted(REFUSED_DTYPE)
        # None is the argument's default for the optional ones, not a bad dtype.
        if not (v == "None" and n in OPTIONAL)
    ],
)
def test_non_real_dtypes_are_refused_by_dtype(name, variant):
    valid, fn = ARGS[name]
    make, what = REFUSED_DTYPE[variant]
    arg = name.split(".")[-1]
    with pytest.raises(DdafsError, match=rf"{arg} must be an array of real numbers.*{what}"):
        fn(make(valid))


@pytest.mark.parametrize("name", NAMES)
def test_a_0d_array_is_refused(name):
    valid, fn = ARGS[name]
    with pytest.raises(DdafsError, match=r"dimension|must have|must be"):
        fn(np.float64(0.25))


@pytest.mark.parametrize("name", NAMES)
def test_an_extra_dimension_is_refused(name):
    valid, fn = ARGS[name]
    with pytest.raises(DdafsError, match=r"dimension|must have|must be"):
        fn(np.stack([valid, valid, valid])[None] if valid.ndim == 1 else valid[None])


# Any length is meaningful for face_candidates' lists and for weights (checked against the
# poses elsewhere), so they have no wrong length to test.
@pytest.mark.parametrize(
    "name",
    [n for n in NAMES if not (n.startswith("face_candidates") or n == "ParticleBelief.weights")],
)
def test_the_wrong_number_of_columns_or_values_is_refused(name):
    valid, fn = ARGS[name]
    if valid.ndim == 1:
        wrong = np.append(valid, 0.5)
    else:
        wrong = np.column_stack([valid, valid[:, :1]])
    with pytest.raises(DdafsError, match=r"shape|must have|values|coordinates|must be"):
        fn(wrong)


def test_weights_of_the_wrong_length_are_refused():
    with pytest.raises(DdafsError, match=r"weights has 3 entries, expected 4"):
        ddafs.ParticleBelief(RECT, POSES, R, weights=[1.0, 1.0, 1.0])


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("fill", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_refused(name, fill):
    valid, fn = ARGS[name]
    with pytest.raises(DdafsError, match=r"finite|nan|inf"):
        fn(np.full_like(valid, fill))


@pytest.mark.parametrize("name", NAMES)
def test_empty_arrays_give_an_error_or_an_empty_answer(name):
    valid, fn = ARGS[name]
    empty = np.empty((0,) + valid.shape[1:])
    try:
        out = fn(empty)
    except DdafsError as e:
        assert str(e)
        return
    # Vectorised kernels answer an empty batch with an empty result; nothing else may
    # accept an empty array.
    assert isinstance(out, np.ndarray) and out.shape == (0,), (name, out)


@pytest.mark.parametrize("name", NAMES)
def test_a_huge_broadcast_view_is_refused_before_it_is_copied(name):
    valid, fn = ARGS[name]
    huge = np.broadcast_to(valid[:1], (10**8,) + valid.shape[1:])
    assert huge.nbytes >= 8 * 10**8  # what a copy would cost
    with pytest.raises(DdafsError, match=r"elements \(shape \(100000000.*MAX_ARRAY_ELEMENTS = 30000000"):
        fn(huge)


@pytest.mark.parametrize("name", NAMES)
def test_a_ragged_list_is_refused(name):
    valid, fn = ARGS[name]
    with pytest.raises(DdafsError, match=r"must be an array of numbers"):
        fn([[0.1, 0.2], [0.3]])


def test_an_unaligned_array_is_copied_and_gives_the_same_answer():
    buf = np.zeros(POSES.nbytes + 1, dtype=np.uint8)
    buf[1:] = np.frombuffer(POSES.tobytes(), dtype=np.uint8)
    a = np.frombuffer(buf, dtype=np.float64, offset=1).reshape(POSES.shape)
    assert not a.flags.aligned
    np.testing.assert_array_equal(a, POSES)
    np.testing.assert_array_equal(
        ddafs.intersected_area(RECT, SWEEP, a), ddafs.intersected_area(RECT, SWEEP, POSES)
    )


# ------------------------------------------------------------------ counts and sizes


def test_particle_counts_above_the_cap_are_refused_by_name():
    g = _grid()
    with pytest.raises(DdafsError, match=r"n = 1000000000000 exceeds the limit MAX_PARTICLES"):
        ddafs.ParticleBelief.from_grid(g, 10**12, 0)
    c = ddafs.Contact((0.5, 0.5), (0.0, 1.0))
    with pytest.raises(DdafsError, match=r"MAX_PARTICLES = 10000000"):
        ddafs.ParticleBelief.from_grid_and_contact(g, c, 10**12, 0)
    b = _belief()
    before = np.asarray(b.poses).copy()
    with pytest.raises(DdafsError, match=r"particles = 1000000000000 exceeds .*MAX_PARTICLES"):
        b.resample(0, particles=10**12)
    with pytest.raises(DdafsError, match=r"move_steps = 1000000000 exceeds .*MAX_MOVE_STEPS"):
        b.resample(0, move_steps=10**9)
    np.testing.assert_array_equal(b.poses, before)  # unchanged
    with pytest.raises(OverflowError):
        ddafs.ParticleBelief.from_grid(g, -1, 0)


def test_a_nanometre_grid_is_refused_by_name():
    with pytest.raises(DdafsError, match=r"MAX_GRID_NODES = 16777216"):
        ddafs.GridBelief((0.0, 0.0, 1.0, 1.0), 1e-9, RECT, R)


def test_huge_candidate_lists_are_refused_by_name():
    with pytest.raises(DdafsError, match=r"offsets \(length\) = 1000 exceeds .*MAX_CANDIDATE_OFFSETS = 256"):
        ddafs.face_candidates(RECT, (0.5, 0.5, 0.2), R, 0.05, 0.2, offsets=np.zeros(1000))


def test_task_files_with_allocation_driving_sizes_are_refused_by_name():
    toml = ddafs.TaskSpec.paper_rectangle(2000).to_toml()
    with pytest.raises(DdafsError, match=r"subtasks\[1\]\.estimator\.count = 4000000000 exceeds the limit MAX_PARTICLES"):
        ddafs.TaskSpec.from_toml(toml.replace("count = 2000", "count = 4000000000"))
    fine = ddafs.TaskSpec.from_toml(
        toml.replace("short_side = 0.99", "short_side = 1e-8", 1)
    )
    with pytest.raises(DdafsError, match=r"subtasks\[0\]\.estimator\.spacing .*MAX_GRID_NODES"):
        ddafs.Localizer(fine, RECT, (0.0, 0.0, 1.0, 1.0))


# ------------------------------------------------------------------ hostile MCAP files

MAGIC = b"\x89MCAP0\r\n"


def _record(opcode: int, body: bytes) -> bytes:
    return bytes([opcode]) + len(body).to_bytes(8, "little") + body


def _header() -> bytes:
    return MAGIC + _record(0x01, (0).to_bytes(4, "little") + (1).to_bytes(4, "little") + b"x")


def test_a_chunk_declaring_a_terabyte_is_refused_by_name(tmp_path):
    body = (
        (0).to_bytes(8, "little") * 2
        + (1 << 40).to_bytes(8, "little")  # uncompressed size
        + (0).to_bytes(4, "little")
        + (4).to_bytes(4, "little")
        + b"zstd"
        + (4).to_bytes(8, "little")
        + b"\x28\xb5\x2f\xfd"
    )
    p = tmp_path / "bomb.mcap"
    p.write_bytes(_header() + _record(0x06, body) + MAGIC)
    for lenient in (False, True):
        with pytest.raises(DdafsError, match=r"bomb\.mcap.*1099511627776, above the limit MAX_CHUNK_UNCOMPRESSED_BYTES"):
            ddafs.read_episode(p, lenient=lenient)


def test_a_channel_topic_declaring_gigabytes_is_corrupt(tmp_path):
    body = (1).to_bytes(2, "little") + (0).to_bytes(2, "little") + (0x8000_0003).to_bytes(4, "little") + b"/x"
    p = tmp_path / "topic.mcap"
    p.write_bytes(_header() + _record(0x04, body) + MAGIC)
    with pytest.raises(DdafsError, match=r"topic\.mcap: corrupt MCAP file: a channel record's topic needs 2147483651 bytes"):
        ddafs.read_episode(p)
