"""cellmesh.mark / `cellmesh mark`: selectors against numpy oracles and analytic areas, the marker
table kept by later operations with before/after region statistics, and the safety rules."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from scipy.spatial import Delaunay

import cellmesh
from cellmesh import SurfaceMesh, select
from cellmesh.cli import main
from cellmesh.datasets import icosphere
from cellmesh.exceptions import InvalidArgumentError
from cellmesh.marking import marker_regions

from .conftest import shared_path


def centroids(m: SurfaceMesh) -> np.ndarray:
    return m.vertices[m.faces].mean(axis=1)


def mean_edge(m: SurfaceMesh) -> float:
    t = m.vertices[m.faces]
    return float(np.mean(np.linalg.norm(t[:, 1] - t[:, 0], axis=1)))


def grid(n: int = 8) -> SurfaceMesh:
    """The unit square [0,1]² in the plane z = 0, n×n cells split along one diagonal, normals +z."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    v = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return SurfaceMesh(v, np.r_[np.c_[a, b, c], np.c_[a, c, d]])


def cap_patch(radius: float, theta: float, h: float) -> SurfaceMesh:
    """An open spherical cap {polar angle <= theta} on the sphere of ``radius``, edges about h long,
    with its rim exactly on the circle at ``theta`` (rings of points, Delaunay in the azimuthal map)."""
    n_rings = max(2, int(np.ceil(radius * theta / h)))
    pts = [np.zeros(2)]
    for i in range(1, n_rings + 1):
        phi = theta * i / n_rings
        k = max(6, int(round(2 * np.pi * radius * np.sin(phi) / h)))
        a = 2 * np.pi * (np.arange(k) + 0.5 * (i % 2)) / k
        pts.append(np.c_[phi * np.cos(a), phi * np.sin(a)])
    p2 = np.vstack(pts)
    tri = Delaunay(p2).simplices
    phi = np.linalg.norm(p2, axis=1)
    alpha = np.arctan2(p2[:, 1], p2[:, 0])
    v = radius * np.c_[np.sin(phi) * np.cos(alpha), np.sin(phi) * np.sin(alpha), np.cos(phi)]
    n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    flip = np.einsum("ij,ij->i", n, v[tri].mean(axis=1)) < 0
    tri[flip] = tri[flip][:, ::-1]
    return SurfaceMesh(v, tri)


# ----------------------------------------------------------------------------------------------
# faces, safety


def test_faces_marks_exactly_the_listed_faces_and_keeps_the_input():
    s = icosphere(1.0, 2)
    s.markers[:10] = 3
    s.marker_table.set(3, "PM")
    before = s.copy()
    idx = [5, 17, 40, 41, 99]
    out, rep = cellmesh.mark(s, name="PSD", id=11, faces=idx, color="#ff0000")
    assert s == before  # input untouched
    assert np.flatnonzero(out.markers == 11).tolist() == idx
    keep = np.setdiff1d(np.arange(s.n_faces), idx)
    assert np.array_equal(out.markers[keep], s.markers[keep])
    assert out.marker_table.name_of(11) == "PSD" and out.marker_table[11].color == (1.0, 0.0, 0.0, 1.0)
    assert out.marker_table.name_of(3) == "PM"
    assert rep.n_faces == 5 and rep.faces_taken == {3: 1}  # face 5 was PM
    t = s.vertices[s.faces[idx]]
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()
    assert rep.area == pytest.approx(area, rel=1e-12)


def test_existing_id_or_name_is_refused_unless_overwrite():
    s, _ = cellmesh.mark(icosphere(1.0, 2), name="PSD", id=11, faces=[1, 2, 3])
    with pytest.raises(InvalidArgumentError, match="marker id 11 already exists.*overwrite"):
        cellmesh.mark(s, name="other", id=11, faces=[7])
    with pytest.raises(InvalidArgumentError, match="'PSD' already belongs to marker id 11"):
        cellmesh.mark(s, name="PSD", id=12, faces=[7])
    out, rep = cellmesh.mark(s, name="PSD", id=11, faces=[7, 8], overwrite=True)
    assert np.flatnonzero(out.markers == 11).tolist() == [7, 8]  # the old region was unmarked first
    assert rep.overwritten == [11] and out.marker_table.name_of(11) == "PSD"
    out, _ = cellmesh.mark(s, name="PSD", id=12, faces=[9], overwrite=True)
    assert 11 not in out.marker_table and not np.any(out.markers == 11)
    assert np.flatnonzero(out.markers == 12).tolist() == [9]


def test_marking_nothing_is_an_error_naming_the_selector():
    s = icosphere(1.0, 2)
    with pytest.raises(InvalidArgumentError, match=r"inside\(sphere:5,5,5,0.1\) selects no faces"):
        cellmesh.mark(s, name="PSD", id=11, inside="sphere:5,5,5,0.1")
    with pytest.raises(InvalidArgumentError, match=r"inside\(plane:0,0,0.5,0,0,1\) selects \d+; inside\(plane"):
        cellmesh.mark(s, name="PSD", id=11, select=select.inside(plane=((0, 0, 0.5), (0, 0, 1)))
                      & select.inside(plane=((0, 0, -0.5), (0, 0, -1))))
    with pytest.raises(InvalidArgumentError, match="at least one selector"):
        cellmesh.mark(s, name="PSD", id=11)
    for bad in (0, -3, 1.5):
        with pytest.raises(InvalidArgumentError, match="positive"):
            cellmesh.mark(s, name="PSD", id=bad, faces=[1])
    with pytest.raises(InvalidArgumentError, match="refers to face 80"):
        cellmesh.mark(icosphere(1.0, 0).copy() if False else icosphere(1.0, 1), name="x", id=1, faces=[80])


def test_named_regions_ids_overlaps_and_priority():
    s = icosphere(1.0, 2)
    s.markers[:] = 1
    s.marker_table.set(1, "cell")
    groups = {"b": [0, 1, 2], "a": [3, 4]}
    out, rep = cellmesh.mark(s, faces=groups)
    assert [(i, r.name, r.faces) for i, r in rep.regions.items()] == [(2, "b", 3), (3, "a", 2)]  # file order
    out2, _ = cellmesh.mark(s, faces=groups, id=20)
    assert np.flatnonzero(out2.markers == 20).tolist() == [0, 1, 2] and out2.marker_table.name_of(21) == "a"
    with pytest.raises(InvalidArgumentError, match="marker id 1 already exists"):
        cellmesh.mark(s, faces=groups, id=1)
    over = {"x": [0, 1, 2, 3], "y": [3, 4, 5], "z": [10]}
    with pytest.raises(InvalidArgumentError, match="regions 'x' and 'y' overlap in 1 faces.*priority"):
        cellmesh.mark(s, faces=over)
    out, _ = cellmesh.mark(s, faces=over, priority=["y", "x"])
    assert np.flatnonzero(out.markers == out.marker_table.id_of("y")).tolist() == [3, 4, 5]
    assert np.flatnonzero(out.markers == out.marker_table.id_of("x")).tolist() == [0, 1, 2]
    out, _ = cellmesh.mark(s, faces=over, priority=["x"])
    assert np.flatnonzero(out.markers == out.marker_table.id_of("x")).tolist() == [0, 1, 2, 3]
    # every face taken from "cell": its table entry goes with it
    every = {"top": np.flatnonzero(centroids(s)[:, 2] > 0), "bottom": np.flatnonzero(centroids(s)[:, 2] <= 0)}
    out, rep = cellmesh.mark(s, faces=every)
    assert 1 not in out.marker_table and rep.ids_removed == [1]


# ----------------------------------------------------------------------------------------------
# shapes and the selector algebra


def test_inside_shapes_and_algebra_match_numpy():
    s = icosphere(1.0, 3)
    c = centroids(s)
    sphere = np.linalg.norm(c - [0.3, 0, 0.8], axis=1) <= 0.7
    box = np.all((c >= [-0.5, -1, -1]) & (c <= [0.5, 1, 0.2]), axis=1)
    plane = (c - [0, 0, 0.1]) @ np.array([1.0, 1.0, 0.0]) >= 0
    S = select.inside(sphere=((0.3, 0, 0.8), 0.7))
    B = select.parse_shape("box:0.5,1,0.2,-0.5,-1,-1")  # corners in any order
    P = select.inside(plane="0,0,0.1,1,1,0")
    assert np.array_equal(S.mask(s), sphere)
    assert np.array_equal(B.mask(s), box)
    assert np.array_equal(P.mask(s), plane)
    assert np.array_equal(((S | B) - P).mask(s), (sphere | box) & ~plane)
    assert np.array_equal((S & ~B).mask(s), sphere & ~box)
    out, rep = cellmesh.mark(s, name="r", id=4, inside="sphere:0.3,0,0.8,0.7", faces=np.flatnonzero(box),
                             combine="or")
    assert np.array_equal(out.markers == 4, sphere | box)
    with pytest.raises(InvalidArgumentError, match="takes 4"):
        select.parse_shape("sphere:1,2,3")


# ----------------------------------------------------------------------------------------------
# near: a traced PSD patch


@pytest.mark.parametrize("k", [4, 5])
@pytest.mark.parametrize("side", [+1, -1])
def test_near_marks_the_cap_under_a_patch_offset_by_half_an_edge(k, side):
    R, theta = 1.0, np.radians(30)
    s = icosphere(R, k)
    h = mean_edge(s)
    patch = cap_patch(R + side * 0.5 * h, theta, h)
    out, rep = cellmesh.mark(s, name="PSD", id=11, near=patch)
    analytic = 2 * np.pi * R**2 * (1 - np.cos(theta))
    assert rep.area == pytest.approx(analytic, rel=0.05)
    # no rim band: every marked face's centroid lies within one edge of the cap's cone
    c = centroids(out)[out.markers == 11]
    polar = np.arccos(np.clip(c[:, 2] / np.linalg.norm(c, axis=1), -1, 1))
    assert polar.max() <= theta + h / R
    # the rim test, not the distance, bounds the region: five edge lengths take the same faces
    wide, _ = cellmesh.mark(s, name="PSD", id=11, near=patch, distance=5 * h)
    assert np.array_equal(wide.markers, out.markers)
    # a distance of 0.45 edge lengths does not reach a patch 0.5 away (outside: also not the chords)
    if side > 0:
        with pytest.raises(InvalidArgumentError, match="selects no faces"):
            cellmesh.mark(s, name="PSD", id=11, near=patch, distance=0.45 * h)


def test_near_accepts_a_path_and_a_whole_sphere_has_no_rim(tmp_path):
    s = icosphere(1.0, 3)
    h = mean_edge(s)
    patch = cap_patch(1.0 + 0.5 * h, np.radians(40), h)
    cellmesh.write(patch, tmp_path / "psd.ply")
    a, _ = cellmesh.mark(s, name="PSD", id=11, near=patch)
    b, _ = cellmesh.mark(s, name="PSD", id=11, near=tmp_path / "psd.ply")
    assert np.array_equal(a.markers, b.markers)
    # a closed patch has no border: everything within the distance is taken
    out, rep = cellmesh.mark(s, name="all", id=2, near=icosphere(1.0 + 0.5 * h, 3))
    assert rep.n_faces == s.n_faces


# ----------------------------------------------------------------------------------------------
# labels


@pytest.fixture(scope="module")
def labelled_ball():
    """A ball (label 1) with a PSD layer (label 2) inside its top, anisotropic voxels, and the
    marching-cubes surface of the ball in the same frame (voxel centres at index × size)."""
    from skimage.measure import marching_cubes

    s = np.array([0.5, 0.5, 1.0])
    ii, jj, kk = np.meshgrid(np.arange(40), np.arange(40), np.arange(20), indexing="ij")
    p = np.stack([ii, jj, kk], axis=-1) * s
    r = np.linalg.norm(p - 10.0, axis=-1)
    vol = np.zeros(ii.shape, np.int32)
    vol[r < 7] = 1
    vol[(r < 7) & (r >= 6) & (p[..., 2] > 14)] = 2
    v, f, _, _ = marching_cubes((vol > 0).astype(np.float32), 0.5, spacing=tuple(s))
    return vol, s, SurfaceMesh(v, f[:, ::-1])


def test_labels_marks_faces_next_to_the_label(labelled_ball, tmp_path):
    vol, s, mesh = labelled_ball
    out, rep = cellmesh.mark(mesh, name="PSD", id=11, labels=vol, label=2, voxel_size=s)
    marked = out.markers == 11
    # oracle: the marching-cubes cell of each face; its inside corners all PSD ⊆ marked ⊆ some corner PSD
    cell = np.floor(centroids(mesh) / s).astype(int)
    some = np.zeros(mesh.n_faces, bool)
    every = np.ones(mesh.n_faces, bool)
    for d in np.ndindex(2, 2, 2):
        idx = np.minimum(cell + d, np.array(vol.shape) - 1)
        lab = vol[tuple(idx.T)]
        some |= lab == 2
        every &= (lab == 0) | (lab == 2)
    assert every.sum() > 100
    assert np.all(marked[every]) and not np.any(marked & ~some)
    # the same in nm, and from .npy and TIFF files
    nm, _ = cellmesh.mark(mesh, name="PSD", id=11, labels=vol, label=2, voxel_size=s * 1000, unit="nm")
    assert np.array_equal(nm.markers, out.markers)
    np.save(tmp_path / "seg.npy", vol)
    tifffile = pytest.importorskip("tifffile")
    tifffile.imwrite(tmp_path / "seg.tif", vol)
    for name in ("seg.npy", "seg.tif"):
        f, _ = cellmesh.mark(mesh, name="PSD", id=11, labels=tmp_path / name, label=2, voxel_size=s)
        assert np.array_equal(f.markers, out.markers)
    cellmesh.write(mesh, tmp_path / "cell.ply")
    assert main(["mark", str(tmp_path / "cell.ply"), str(tmp_path / "psd.ply"), "--name", "PSD", "--id", "11",
                 "--labels", str(tmp_path / "seg.npy"), "--label", "2", "--voxel-size", "500,500,1000", "--unit", "nm",
                 "--quiet"]) == 0
    assert np.array_equal(cellmesh.read(tmp_path / "psd.ply").markers, out.markers)
    # a volume whose voxel (0,0,0) sits at origin: the shifted mesh marks the same faces
    moved = SurfaceMesh(mesh.vertices + [3.0, -2.0, 0.5], mesh.faces)
    o, _ = cellmesh.mark(moved, name="PSD", id=11, labels=vol, label=2, voxel_size=s * 1000, unit="nm",
                         origin=(3000.0, -2000.0, 500.0))
    assert np.array_equal(o.markers, out.markers)
    with pytest.raises(InvalidArgumentError, match="label 9 does not occur"):
        cellmesh.mark(mesh, name="PSD", id=11, labels=vol, label=9, voxel_size=s)


# ----------------------------------------------------------------------------------------------
# grow, shrink, smooth, region statistics


def test_grow_and_shrink_by_vertex_rings():
    s = icosphere(1.0, 3)
    seed = [100]
    out, rep = cellmesh.mark(s, name="r", id=1, faces=seed, grow=1)
    ring = np.any(np.isin(s.faces, s.faces[seed].ravel()), axis=1)  # faces sharing a vertex
    assert np.array_equal(out.markers == 1, ring) and rep.faces_grown == ring.sum() - 1
    out2, _ = cellmesh.mark(s, name="r", id=1, faces=seed, grow=2)
    ring2 = np.any(np.isin(s.faces, s.faces[ring].ravel()), axis=1)
    assert np.array_equal(out2.markers == 1, ring2)
    # shrinking the 2-ring by one ring removes the faces touching its complement
    big = np.flatnonzero(ring2)
    out3, rep3 = cellmesh.mark(s, name="r", id=1, faces=big, shrink=1)
    touching = np.any(np.isin(s.faces, s.faces[~ring2].ravel()), axis=1)
    assert np.array_equal(out3.markers == 1, ring2 & ~touching) and rep3.faces_shrunk == (ring2 & touching).sum()
    with pytest.raises(InvalidArgumentError, match="leaves no faces"):
        cellmesh.mark(s, name="r", id=1, faces=seed, shrink=1)
    # named regions grow into unselected faces only: neighbours stay disjoint and keep their faces
    a, b = np.flatnonzero(ring), np.flatnonzero(ring2 & ~ring)[:5]
    out4, _ = cellmesh.mark(s, faces={"a": a, "b": b}, id=1, grow=1)
    assert np.all(out4.markers[b] == 2) and np.all(out4.markers[a] == 1)


def test_smooth_boundary_shortens_the_border_and_never_empties():
    s = icosphere(1.0, 4)
    rng = np.random.default_rng(1)
    c = centroids(s)
    ragged = (c[:, 2] > 0.3) ^ (rng.random(s.n_faces) < 0.08)  # a cap with salt-and-pepper noise
    plain, r0 = cellmesh.mark(s, name="r", id=1, faces=ragged)
    smooth, r1 = cellmesh.mark(s, name="r", id=1, faces=ragged, smooth_boundary=True)
    assert r1.faces_smoothed > 0
    assert r1.boundary_length < 0.5 * r0.boundary_length
    assert r1.area == pytest.approx(2 * np.pi * (1 - 0.3), rel=0.05)
    one, r2 = cellmesh.mark(s, name="r", id=1, faces=[7], smooth_boundary=True)
    assert r2.n_faces >= 1


def test_marker_regions_area_and_boundary_length_exact():
    g = grid(8)
    left = centroids(g)[:, 0] < 0.5
    out, rep = cellmesh.mark(g, name="left", id=5, faces=left)
    st = marker_regions(out)[5]
    assert (st.name, st.faces) == ("left", 64)
    assert st.area == pytest.approx(0.5, abs=1e-12)
    assert st.boundary_length == pytest.approx(3.0, abs=1e-12)  # the cut (1) + the open border (0.5+1+0.5)
    assert rep.regions[5] == st and rep.boundary_length == pytest.approx(3.0)


def test_marker_regions_match_an_edge_by_edge_oracle():
    s = icosphere(1.0, 2)
    rng = np.random.default_rng(3)
    markers = rng.choice([0, 2, 5, 9], size=s.n_faces)
    m = SurfaceMesh(s.vertices, s.faces[:-7], markers[:-7], {2: "two", 5: "five", 40: "empty"})  # open: 7 faces cut
    edges: dict = {}
    for f, mk in zip(m.faces, m.markers):
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            edges.setdefault((min(a, b), max(a, b)), []).append(int(mk))
    got = marker_regions(m)
    assert sorted(got) == [2, 5, 9, 40] and got[40].faces == 0 and got[9].name is None
    for i in (2, 5, 9):
        length = sum(np.linalg.norm(m.vertices[a] - m.vertices[b]) for (a, b), mks in edges.items()
                     if i in mks and (len(mks) == 1 or len(set(mks)) > 1))
        t = m.vertices[m.faces[m.markers == i]]
        area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()
        assert got[i].faces == int((m.markers == i).sum())
        assert got[i].area == pytest.approx(area, rel=1e-12)
        assert got[i].boundary_length == pytest.approx(length, rel=1e-12)


# ----------------------------------------------------------------------------------------------
# later operations keep the table and report regions before and after


def capped(k=3):
    s = icosphere(1.0, k)
    out, _ = cellmesh.mark(s, name="PSD", id=11, inside="plane:0,0,0.6,0,0,1", color=(0, 0, 1))
    return out


def check_regions(rep, table, rel):
    assert set(rep.marker_regions_before) == set(rep.marker_regions_after) == {11}
    b, a = rep.marker_regions_before[11], rep.marker_regions_after[11]
    assert b.name == a.name == "PSD" and table.name_of(11) == "PSD" and table[11].color == (0.0, 0.0, 1.0, 1.0)
    assert a.area == pytest.approx(b.area, rel=rel)
    assert a.boundary_length == pytest.approx(b.boundary_length, rel=0.5)


def test_operations_keep_the_marker_table_and_report_regions():
    s = capped()
    for op, kw, rel in ((cellmesh.smooth, {"iterations": 3}, 0.02), (cellmesh.repair, {}, 1e-12),
                        (cellmesh.remesh, {}, 0.02), (cellmesh.smooth_normals, {}, 0.02)):
        out, rep = op(s, **kw)
        check_regions(rep, out.marker_table, rel)
    out, rep = cellmesh.condition(s)
    check_regions(rep, out.marker_table, 0.02)
    out, rep = cellmesh.condition(s, recipe="gamer")
    assert rep.marker_regions_after[11].name == "PSD" and out.marker_table.name_of(11) == "PSD"


def test_tetmesh_and_exports_keep_names_ids_and_areas(tmp_path):
    pytest.importorskip("tetgen")
    s = capped()
    tets, rep = cellmesh.tetmesh([s], names=["cell"])
    check_regions_t = rep.marker_regions_after[11]
    assert check_regions_t.name == "PSD" and tets.boundary_table.name_of(11) == "PSD"
    assert check_regions_t.area == pytest.approx(rep.marker_regions_before[11].area, rel=1e-9)
    for ext in ("xdmf", "msh", "vtu", "xml", "h5"):
        files = cellmesh.export_tetmesh(tets, tmp_path / f"cell.{ext}")
        table = json.loads(files[-1].read_text())
        assert table["boundaries"]["11"]["name"] == "PSD"
        assert table["boundaries"]["11"]["area"] == pytest.approx(check_regions_t.area, rel=1e-9)
        if ext == "msh":
            names = files[0].read_text().split("$PhysicalNames")[1].split("$EndPhysicalNames")[0]
            assert '2 11 "PSD"' in names
    files = cellmesh.export_surface(s, tmp_path / "surf.ply")
    back = cellmesh.read(files[0])
    assert back.marker_table.name_of(11) == "PSD" and np.array_equal(back.markers, s.markers)


# ----------------------------------------------------------------------------------------------
# command line


def digest(p) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_cli_mark_selectors_operators_and_safety(tmp_path, capsys):
    s = icosphere(1.0, 3)
    src = tmp_path / "cell.ply"
    cellmesh.write(s, src)
    h0 = digest(src)
    h = mean_edge(s)
    cellmesh.write(cap_patch(1.0 + 0.5 * h, np.radians(40), h), tmp_path / "psd.obj")
    out = tmp_path / "out.ply"
    assert main(["mark", str(src), str(out), "--name", "PSD", "--id", "11", "--near", str(tmp_path / "psd.obj"),
                 "--minus", "--inside", "plane:0,0,0,1,0,0", "--report", str(tmp_path / "r.json")]) == 0
    m = cellmesh.read(out)
    c = centroids(s)
    ref, _ = cellmesh.mark(s, name="PSD", id=11, select=select.near(tmp_path / "psd.obj")
                           - select.inside(plane=((0, 0, 0), (1, 0, 0))))
    assert np.array_equal(m.markers, ref.markers) and not np.any((m.markers == 11) & (c[:, 0] >= 0))
    assert m.marker_table.name_of(11) == "PSD"
    assert json.loads((tmp_path / "r.json").read_text())["regions"]["11"]["faces"] == int((m.markers == 11).sum())
    # --or, a JSON list, then an existing id without and with --overwrite
    (tmp_path / "f.json").write_text(json.dumps([0, 1, 2]))
    assert main(["mark", str(out), str(tmp_path / "o2.ply"), "--name", "extra", "--id", "12", "--faces",
                 str(tmp_path / "f.json"), "--or", "--inside", "sphere:0,0,-1,0.3"]) == 0
    m2 = cellmesh.read(tmp_path / "o2.ply")
    assert np.array_equal(m2.markers == 12, np.isin(np.arange(s.n_faces), [0, 1, 2])
                          | (np.linalg.norm(c - [0, 0, -1], axis=1) <= 0.3))
    capsys.readouterr()
    assert main(["mark", str(out), str(tmp_path / "o3.ply"), "--name", "PSD", "--id", "11", "--faces", "[5]"]) == 1
    assert "already exists" in capsys.readouterr().err and not (tmp_path / "o3.ply").exists()
    assert main(["mark", str(out), str(tmp_path / "o3.ply"), "--name", "PSD", "--id", "11", "--faces", "[5]",
                 "--overwrite", "--quiet"]) == 0
    assert np.flatnonzero(cellmesh.read(tmp_path / "o3.ply").markers == 11).tolist() == [5]
    assert main(["mark", str(src), str(tmp_path / "o4.ply"), "--name", "PSD", "--id", "11", "--inside",
                 "sphere:9,9,9,1"]) == 1
    assert "selects no faces" in capsys.readouterr().err
    assert main(["mark", str(src), str(tmp_path / "o4.ply"), "--name", "PSD", "--id", "11", "--or",
                 "--inside", "sphere:9,9,9,1"]) == 1
    assert "must stand between two selectors" in capsys.readouterr().err
    assert main(["mark", str(src), str(src), "--name", "PSD", "--id", "11", "--faces", "[1]"]) == 1
    assert digest(src) == h0  # the input is never modified


# ----------------------------------------------------------------------------------------------
# the real mesh with its regions.json


def test_rat_nmj_regions_json_marks_exactly_the_listed_faces(tmp_path):
    obj = shared_path("mcellteam_mcell_tests/rat_nmj.obj")
    regions = shared_path("mcellteam_mcell_tests/rat_nmj.regions.json")
    out = tmp_path / "nmj.ply"
    assert main(["mark", str(obj), str(out), "--faces", str(regions), "--id", "1", "--overwrite", "--quiet"]) == 0
    groups = json.loads(regions.read_text())
    m = cellmesh.read(out)
    assert [mk.name for mk in m.marker_table] == list(groups)
    for i, (name, idx) in enumerate(groups.items(), start=1):
        assert m.marker_table.name_of(i) == name
        assert np.array_equal(np.flatnonzero(m.markers == i), np.sort(idx))
    # the marked regions survive repair (no face is lost except the open lamina sheet, which the
    # default pipeline drops because it encloses no volume)
    fixed, rep = cellmesh.repair(m)
    for i, st in rep.marker_regions_before.items():
        assert rep.marker_regions_after[i].name == st.name == fixed.marker_table.name_of(i)
        assert rep.marker_regions_after[i].area == pytest.approx(st.area, rel=1e-9)


def test_dolfinx_facet_tags_of_the_marked_region_integrate_to_its_area(tmp_path):
    pytest.importorskip("mpi4py.MPI")
    dolfinx = pytest.importorskip("dolfinx")
    pytest.importorskip("tetgen")
    import dolfinx.fem
    import ufl

    from cellmesh.fenicsx import read_xdmf

    s = icosphere(1.0, 3)
    h = mean_edge(s)
    marked, mrep = cellmesh.mark(s, name="PSD", id=11, near=cap_patch(1.0 + 0.5 * h, np.radians(35), h))
    tets, trep = cellmesh.tetmesh([marked], names=["spine"])
    dmesh, ct, ft, table = read_xdmf(cellmesh.export_tetmesh(tets, tmp_path / "spine.xdmf")[0])
    assert table["boundaries"]["11"]["name"] == "PSD"
    ds = ufl.Measure("ds", domain=dmesh, subdomain_data=ft)
    one = dolfinx.fem.Constant(dmesh, 1.0)
    area = float(dolfinx.fem.assemble_scalar(dolfinx.fem.form(one * ds(11))))
    assert int((ft.values == 11).sum()) == mrep.n_faces
    assert area == pytest.approx(mrep.area, rel=1e-9)
    assert area == pytest.approx(trep.marker_regions_after[11].area, rel=1e-9)


@pytest.mark.parametrize("ext", ["obj", "off", "ply"])
def test_names_ids_and_colours_survive_files(tmp_path, ext):
    s, _ = cellmesh.mark(icosphere(1.0, 2), name="PSD top", id=11, faces=[1, 2, 3], color="#d62728")
    s, _ = cellmesh.mark(s, name="plain", id=7, faces=[20, 21])
    cellmesh.write(s, tmp_path / f"m.{ext}")
    back = cellmesh.read(tmp_path / f"m.{ext}")
    assert [(m.id, m.name) for m in back.marker_table] == [(7, "plain"), (11, "PSD top")]
    assert back.marker_table[11].color == pytest.approx((214 / 255, 39 / 255, 40 / 255, 1.0), abs=1e-7)
    assert back.marker_table[7].color is None
    assert np.array_equal(back.markers, s.markers)
