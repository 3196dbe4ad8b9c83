"""ddafs.Mesh: construction, derived quantities, files, and bad meshes."""

import copy
import pickle
import struct

import numpy as np
import pytest

import ddafs

TETRA_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
TETRA_T = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])


def test_box_quantities():
    m = ddafs.Mesh.box(0.2, 0.1, 0.05)
    assert m.volume == pytest.approx(0.2 * 0.1 * 0.05, rel=1e-12)
    assert m.vertices.shape == (8, 3) and m.vertices.dtype == np.float64
    assert m.triangles.shape == (12, 3) and m.triangles.dtype == np.int64
    assert m.bounding_radius == pytest.approx(np.sqrt(0.1**2 + 0.05**2 + 0.05**2))
    fp = m.footprint
    assert isinstance(fp, ddafs.ConvexPolygon)
    assert fp.area == pytest.approx(0.02)
    assert m.centroid == pytest.approx((0.0, 0.0, 0.025))
    assert m.symmetry == 2
    assert ddafs.Mesh.box(0.1, 0.1, 0.3).symmetry == 4
    assert m.vertices[:, 2].min() == 0.0


def test_from_arrays_and_signed_distance():
    m = ddafs.Mesh(TETRA_V, TETRA_T)
    assert m.volume == pytest.approx(1 / 6)
    assert m.symmetry == 3
    np.testing.assert_array_equal(m.triangles, TETRA_T)
    d = m.signed_distance([[0.1, 0.1, 0.1], [0.0, 0.0, -0.5], [2.0, 0.0, 0.0]])
    assert d[0] == pytest.approx(-0.1)
    assert d[1] == pytest.approx(0.5)
    assert d[2] == pytest.approx(1.0)
    # Integer vertices and unsigned, non-contiguous triangle arrays are accepted.
    t = np.asfortranarray(TETRA_T.astype(np.uint16))
    assert ddafs.Mesh(TETRA_V.astype(int), t).volume == pytest.approx(1 / 6)


def test_extrude_and_test_parts():
    hexagon = ddafs.ConvexPolygon(
        [[0.05 * np.cos(a), 0.05 * np.sin(a)] for a in np.arange(6) * np.pi / 3]
    )
    m = ddafs.Mesh.extrude(hexagon, 0.02)
    assert m.volume == pytest.approx(hexagon.area * 0.02)
    assert m.symmetry == 6
    bracket = ddafs.Mesh.l_bracket(0.12, 0.06, 0.08, 0.01)
    assert bracket.volume == pytest.approx((0.12 * 0.01 + 0.01 * 0.07) * 0.06)
    assert bracket.symmetry == 1
    vb = ddafs.Mesh.v_block(0.1, 0.05, 0.04, 0.03, 0.015, 0.015)
    assert vb.volume == pytest.approx((0.1 * 0.04 - 0.5 * 0.03 * 0.015) * 0.05)
    assert vb.symmetry == 1


@pytest.mark.parametrize(
    "vertices, triangles, message",
    [
        (TETRA_V, TETRA_T[:3], "triangle count"),
        (np.vstack([TETRA_V[:3], [[0, 0, np.nan]]]), TETRA_T, "finite"),
        (TETRA_V, np.vstack([TETRA_T[:3], [[0, 3, 9]]]), "index out of range"),
        (np.vstack([TETRA_V, [[5, 5, 5]]]), TETRA_T, "unused vertex"),
        (TETRA_V, np.vstack([TETRA_T[:3], [[0, 0, 2]]]), "degenerate triangle"),
        (TETRA_V, np.vstack([TETRA_T, [[2, 1, 0]]]), "duplicate triangle"),
        (TETRA_V, np.vstack([TETRA_T[:2], [[1, 3, 2]], TETRA_T[3:]]), "inconsistent orientation"),
        (TETRA_V, TETRA_T[:, ::-1], "inside out"),
        (TETRA_V + [0, 0, 0.1], TETRA_T, "not on its base"),
        (TETRA_V, np.vstack([TETRA_T[:3], [[0, -1, 2]]]), "not a vertex index"),
        (TETRA_V, TETRA_T.astype(float), "integer array"),
        (TETRA_V, TETRA_T[:, :2], "shape (M, 3)"),
        (TETRA_V[:, :2], TETRA_T, "shape"),
    ],
)
def test_bad_meshes_raise_ddafs_error(vertices, triangles, message):
    with pytest.raises(ddafs.DdafsError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ddafs.Mesh(vertices, triangles)
    assert issubclass(ddafs.DdafsError, ValueError)


def test_open_box_is_not_closed():
    b = ddafs.Mesh.box(1.0, 1.0, 1.0)
    with pytest.raises(ddafs.DdafsError, match="not closed"):
        ddafs.Mesh(b.vertices, b.triangles[1:])


def test_bad_builder_arguments():
    with pytest.raises(ddafs.DdafsError):
        ddafs.Mesh.box(0.1, -1.0, 0.1)
    with pytest.raises(ddafs.DdafsError):
        ddafs.Mesh.box(0.1, float("nan"), 0.1)
    with pytest.raises(ddafs.DdafsError):
        ddafs.Mesh.extrude(ddafs.Rectangle(0.1, 0.1), 0.0)
    with pytest.raises(ddafs.DdafsError):
        ddafs.Mesh.l_bracket(0.1, 0.1, 0.1, 0.5)
    with pytest.raises(ddafs.DdafsError):
        ddafs.Mesh.v_block(0.1, 0.05, 0.04, 0.03, 0.015, 0.04)


def _binary_stl(mesh, header=b"binary"):
    out = bytearray(header.ljust(80, b"\0"))
    out += struct.pack("<I", len(mesh.triangles))
    v = mesh.vertices
    for t in mesh.triangles:
        out += struct.pack("<3f", 0, 0, 0)
        for k in t:
            out += struct.pack("<3f", *v[k])
        out += b"\0\0"
    return bytes(out)


def _ascii_stl(mesh, dz=0.0):
    lines = ["solid part"]
    v = mesh.vertices.tolist()
    for t in mesh.triangles.tolist():
        lines += ["facet normal 0 0 0", "outer loop"]
        lines += [f"vertex {v[k][0]!r} {v[k][1]!r} {v[k][2] + dz!r}" for k in t]
        lines += ["endloop", "endfacet"]
    return "\n".join(lines + ["endsolid part", ""])


def _obj(mesh):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.vertices.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles.tolist()]
    return "\n".join(lines) + "\n"


def test_from_file_stl_and_obj(tmp_path):
    part = ddafs.Mesh.l_bracket(0.125, 0.0625, 0.0625, 0.015625)
    (tmp_path / "a.stl").write_bytes(_binary_stl(part))
    (tmp_path / "b.stl").write_bytes(_binary_stl(part, b"solid but binary"))
    (tmp_path / "c.stl").write_text(_ascii_stl(part))
    (tmp_path / "d.OBJ").write_text(_obj(part))
    for name in ["a.stl", "b.stl", "c.stl", "d.OBJ"]:
        m = ddafs.Mesh.from_file(tmp_path / name)
        assert m.volume == pytest.approx(part.volume, rel=1e-9), name
        assert len(m.triangles) == len(part.triangles)
    # Millimetres, lifted off the plane: refused unless rested, then scaled.
    mm = ddafs.Mesh.box(20.0, 10.0, 5.0)
    (tmp_path / "mm.stl").write_text(_ascii_stl(mm, dz=3.0))
    with pytest.raises(ddafs.DdafsError, match="not on its base"):
        ddafs.Mesh.from_file(str(tmp_path / "mm.stl"), scale=0.001)
    m = ddafs.Mesh.from_file(tmp_path / "mm.stl", scale=0.001, place_on_base=True)
    assert m.volume == pytest.approx(1e-6)


def test_from_file_errors_name_the_file(tmp_path):
    (tmp_path / "junk.stl").write_bytes(b"\x00\x01 not a mesh")
    with pytest.raises(ddafs.DdafsError, match="junk.stl.*STL"):
        ddafs.Mesh.from_file(tmp_path / "junk.stl")
    with pytest.raises(ddafs.DdafsError, match="missing.obj"):
        ddafs.Mesh.from_file(tmp_path / "missing.obj")
    (tmp_path / "x.ply").write_text("ply\n")
    with pytest.raises(ddafs.DdafsError, match="unknown mesh format"):
        ddafs.Mesh.from_file(tmp_path / "x.ply")
    b = ddafs.Mesh.box(1.0, 1.0, 1.0)
    open_obj = _obj(b).rsplit("f ", 1)[0]
    (tmp_path / "open.obj").write_text(open_obj)
    with pytest.raises(ddafs.DdafsError, match="open.obj.*not closed"):
        ddafs.Mesh.from_file(tmp_path / "open.obj")
    (tmp_path / "ok.obj").write_text(_obj(b))
    with pytest.raises(ddafs.DdafsError, match="scale"):
        ddafs.Mesh.from_file(tmp_path / "ok.obj", scale=-1.0)


def test_pickle_and_copy():
    m = ddafs.Mesh.v_block(0.1, 0.05, 0.04, 0.03, 0.015, 0.015)
    for c in [pickle.loads(pickle.dumps(m)), copy.deepcopy(m), copy.copy(m)]:
        np.testing.assert_array_equal(c.vertices, m.vertices)
        np.testing.assert_array_equal(c.triangles, m.triangles)
        assert c.volume == m.volume
    assert repr(m).startswith("Mesh(<14 vertices, 24 triangles")
