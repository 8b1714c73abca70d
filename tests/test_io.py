"""File I/O from Python: round trips (hypothesis), markers, atomic writes, corrupted input."""

from __future__ import annotations

import os
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cellmesh
from cellmesh import CellmeshError, SurfaceMesh

from .conftest import SHARED_DATA, shared_params

SETTINGS = settings(deadline=None, max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])

names = st.text(alphabet=string.ascii_letters + "_", min_size=1, max_size=1).flatmap(
    lambda first: st.text(alphabet=string.ascii_letters + string.digits + "_", max_size=8).map(lambda r: first + r)
)


@st.composite
def meshes(draw, finite_scale=True):
    nv = draw(st.integers(3, 40))
    nf = draw(st.integers(1, 60))
    coords = draw(
        st.lists(
            st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False, width=64),
            min_size=3 * nv,
            max_size=3 * nv,
        )
    )
    v = np.array(coords, dtype=np.float64).reshape(nv, 3)
    f = np.array(draw(st.lists(st.integers(0, nv - 1), min_size=3 * nf, max_size=3 * nf))).reshape(nf, 3)
    ids = draw(st.lists(st.integers(0, 6), min_size=nf, max_size=nf))
    table_ids = sorted({i for i in ids if i})
    tnames = draw(st.lists(names, min_size=len(table_ids), max_size=len(table_ids), unique=True))
    return SurfaceMesh(v, f, np.array(ids), dict(zip(table_ids, tnames)))


@SETTINGS
@given(m=meshes())
def test_ply_binary_round_trip_is_bit_exact(tmp_path, m):
    for enc in ("binary_little_endian", "binary_big_endian"):
        p = tmp_path / f"m_{enc}.ply"
        cellmesh.write(m, p, ply_encoding=enc)
        back = cellmesh.read(p)
        assert back.vertices.tobytes() == m.vertices.tobytes()
        assert np.array_equal(back.faces, m.faces)
        assert np.array_equal(back.markers, m.markers)
        assert back.marker_table == m.marker_table


@SETTINGS
@given(m=meshes())
def test_obj_round_trip_keeps_markers(tmp_path, m):
    p = tmp_path / "m.obj"
    cellmesh.write(m, p)
    back = cellmesh.read(p)
    np.testing.assert_allclose(back.vertices, m.vertices, rtol=1e-12, atol=0)
    assert np.array_equal(back.faces, m.faces)
    assert np.array_equal(back.markers, m.markers)
    for marker in m.marker_table:
        assert back.marker_table.name_of(marker.id) == marker.name


@SETTINGS
@given(m=meshes())
def test_off_round_trip_keeps_geometry(tmp_path, m):
    p = tmp_path / "m.off"
    cellmesh.write(m, p)
    back = cellmesh.read(p)
    np.testing.assert_allclose(back.vertices, m.vertices, rtol=1e-12, atol=0)
    assert np.array_equal(back.faces, m.faces)
    assert np.array_equal(back.markers, m.markers)


@SETTINGS
@given(m=meshes())
def test_stl_round_trip_keeps_geometry_in_single_precision(tmp_path, m):
    for enc in ("binary", "ascii"):
        p = tmp_path / f"m_{enc}.stl"
        cellmesh.write(m, p, stl_encoding=enc)
        back = cellmesh.read(p)
        assert back.n_faces == m.n_faces
        want = m.vertices[m.faces].astype(np.float32)
        got = back.vertices[back.faces].astype(np.float32)
        assert np.array_equal(got, want)


def test_input_arrays_are_not_mutated(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2]])
    v0, f0 = v.copy(), f.copy()
    m = SurfaceMesh(v, f, [5])
    cellmesh.write(m, tmp_path / "a.ply")
    cellmesh.info(m)
    m.vertices[0, 0] = 99.0
    assert np.array_equal(v, v0) and np.array_equal(f, f0)


def test_writes_are_atomic_and_leave_no_partial_file(tmp_path):
    target = tmp_path / "keep.ply"
    target.write_bytes(b"original")
    bad = SurfaceMesh.__new__(SurfaceMesh)  # bypass validation: inconsistent arrays
    bad.vertices = np.zeros((3, 3))
    bad.faces = np.array([[0, 1, 7]], dtype=np.uint32)
    bad.markers = np.zeros(1, dtype=np.int32)
    bad.marker_table = cellmesh.MarkerTable()
    with pytest.raises(cellmesh.InvalidMeshError, match="vertex 7"):
        cellmesh.write(bad, target)
    assert target.read_bytes() == b"original"
    assert sorted(os.listdir(tmp_path)) == ["keep.ply"]


@pytest.mark.parametrize("ext", ["vtu", "vtk", "msh", "xdmf"])
def test_meshio_formats_keep_markers(tmp_path, ext):
    m = cellmesh.datasets.icosphere(1.0, 2)
    markers = (np.arange(m.n_faces) % 3).astype(np.int32)
    m = SurfaceMesh(m.vertices, m.faces, markers, {1: "PSD", 2: "PM"})
    p = tmp_path / f"m.{ext}"
    cellmesh.write(m, p)
    back = cellmesh.read(p)
    np.testing.assert_allclose(back.vertices, m.vertices)
    assert np.array_equal(back.faces, m.faces)
    assert np.array_equal(back.markers, m.markers)
    if ext == "msh":
        assert back.marker_table.name_of(1) == "PSD"


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.obj"):
        cellmesh.read(tmp_path / "nope.obj")
    with pytest.raises(cellmesh.CellmeshError):
        cellmesh.read(tmp_path / "nope.vtu")


def test_unknown_extension_is_named(tmp_path):
    p = tmp_path / "mesh.xyz"
    p.write_text("1 2 3\n")
    with pytest.raises(cellmesh.UnsupportedFormatError, match=r"mesh\.xyz"):
        cellmesh.read(p)


def test_out_of_range_index_names_face_vertex_and_line(tmp_path):
    p = tmp_path / "bad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n")
    with pytest.raises(cellmesh.MeshParseError) as e:
        cellmesh.read(p)
    msg = str(e.value)
    assert "bad.obj" in msg and "line 5" in msg and "9" in msg and "3 vertices" in msg


@pytest.mark.parametrize("row", shared_params())
def test_corrupted_real_files_never_crash(row, tmp_path):
    """Truncations and flipped bytes of real files: a valid mesh or CellmeshError naming the file."""
    src = SHARED_DATA / row["local_path"]
    data = src.read_bytes()
    rng = np.random.default_rng(len(data))
    variants = [data[: len(data) // k] for k in (2, 3, 7, 50)]
    for _ in range(6):
        b = bytearray(data[: 200_000])
        idx = rng.integers(0, len(b), size=20)
        for i in idx:
            b[i] = int(rng.integers(0, 256))
        variants.append(bytes(b))
    for n, blob in enumerate(variants):
        p = tmp_path / f"corrupt{n}{src.suffix}"
        p.write_bytes(blob)
        try:
            m = cellmesh.read(p)
        except CellmeshError as e:
            assert p.name in str(e)
        else:
            assert m.faces.size == 0 or int(m.faces.max()) < m.n_vertices


@settings(deadline=None, max_examples=60)
@given(blob=st.binary(max_size=400), ext=st.sampled_from(["off", "obj", "ply", "stl"]))
def test_random_bytes_never_crash(tmp_path_factory, blob, ext):
    p = tmp_path_factory.mktemp("rnd") / f"random.{ext}"
    p.write_bytes(blob)
    try:
        cellmesh.read(p)
    except CellmeshError as e:
        assert "random." + ext in str(e)
