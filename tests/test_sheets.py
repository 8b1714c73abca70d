"""Open sheets kept through condition → verify → tetmesh (cellmesh.sheets, open_sheets="keep").

Synthetic meshes only: a flat disk (an open sheet, one boundary loop) inside a sphere, a disk that
crosses the sphere, an open spherical cap.
"""

from __future__ import annotations

import numpy as np
import pytest

import cellmesh
from cellmesh import SurfaceMesh
from cellmesh.algorithms import self_intersecting_pairs
from cellmesh.datasets import icosphere
from cellmesh.exceptions import InvalidArgumentError, InvalidMeshError
from cellmesh.sheets import find_open_sheets, prepare_sheets

DISK = 7


def disk(radius: float, rings: int, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A flat disk in the plane z, ``rings`` rings of 6k vertices, faces counter-clockwise seen
    from +z (a regular fan triangulation between consecutive rings)."""
    pts = [np.zeros(2)]
    start = [0]
    for k in range(1, rings + 1):
        start.append(len(pts))
        a = 2 * np.pi * np.arange(6 * k) / (6 * k)
        pts += list(radius * k / rings * np.c_[np.cos(a), np.sin(a)])
    faces = []
    for k in range(1, rings + 1):
        outer = [start[k] + j for j in range(6 * k)]
        inner = [0] if k == 1 else [start[k - 1] + j for j in range(6 * (k - 1))]
        # walk the outer ring; each outer edge makes a triangle with the inner ring vertex below it
        for j in range(6 * k):
            o0, o1 = outer[j], outer[(j + 1) % (6 * k)]
            if k == 1:
                faces.append((0, o0, o1))
                continue
            side, pos = divmod(j, k)  # hexagon side and position along it
            i0 = inner[(side * (k - 1) + pos) % (6 * (k - 1))]
            faces.append((i0, o0, o1))
            if pos < k - 1:  # fill towards the next inner vertex
                i1 = inner[(side * (k - 1) + pos + 1) % (6 * (k - 1))]
                faces.append((i0, o1, i1))
    v = np.c_[np.array(pts), np.full(len(pts), z)]
    return v, np.array(faces, dtype=np.int64)


def sphere_with_disk(disk_radius: float = 0.5, rings: int = 6, z: float = 0.1, sub: int = 3) -> SurfaceMesh:
    s = icosphere(1.0, sub)
    dv, df = disk(disk_radius, rings, z)
    m = SurfaceMesh(np.concatenate([s.vertices, dv]), np.concatenate([s.faces, df + s.n_vertices]),
                    np.concatenate([np.zeros(s.n_faces, np.int32), np.full(len(df), DISK, np.int32)]))
    m.marker_table.set(DISK, "disk")
    return m


def area(v, f) -> float:
    f = np.asarray(f, dtype=np.int64)
    return float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())


def boundary_vertices(mesh: SurfaceMesh, faces) -> np.ndarray:
    f = mesh.faces[faces].astype(np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    u, c = np.unique(e, axis=0, return_counts=True)
    return np.unique(u[c == 1])


def polyline_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each point to the closed polyline ``poly`` (k×3, in order)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("pkj,kj->pk", points[:, None] - a[None], ab) / np.einsum("kj,kj->k", ab, ab), 0, 1)
    q = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - q, axis=2).min(axis=1)


def test_disk_generator_is_an_exact_open_disk():
    v, f = disk(1.0, 4)
    m = SurfaceMesh(v, f)
    i = cellmesh.info(m, self_intersections=False)
    assert i.betti == [1, 0, 0] and i.n_boundary_loops == 1 and i.n_boundary_edges == 24
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(n[:, 2] > 0)  # counter-clockwise seen from +z
    # an unfolded triangulation of the 24-gon: its area is the polygon's
    assert area(v, f) == pytest.approx(24 / 2 * np.sin(2 * np.pi / 24), rel=1e-12)


def test_find_open_sheets_lists_the_disk():
    m = sphere_with_disk()
    sheets = find_open_sheets(m)
    assert len(sheets) == 1
    sh = sheets[0]
    n_sphere = icosphere(1.0, 3).n_faces
    assert sh.component == 1 and sh.n_faces == m.n_faces - n_sphere
    assert np.array_equal(sh.faces, np.arange(n_sphere, m.n_faces))
    dv, df = disk(0.5, 6, 0.1)
    assert sh.area == pytest.approx(area(dv, df), rel=1e-12)
    assert sh.n_boundary_loops == 1 and sh.n_boundary_edges == 36 and sh.markers == [DISK]
    # the rim is a regular 36-gon of radius 0.5
    assert sh.boundary_length == pytest.approx(36 * 2 * 0.5 * np.sin(np.pi / 36), rel=1e-12)
    assert find_open_sheets(icosphere(1.0, 2)) == []


def test_keep_sheets_keeps_the_disk_through_condition():
    m = sphere_with_disk()
    dv, df = disk(0.5, 6, 0.1)
    out, rep = cellmesh.condition(m, open_sheets="keep")
    assert rep.open_sheets == "keep" and rep.sheets is not None and rep.sheets.n_sheets == 1
    assert rep.sheets.area_trimmed == 0 and rep.sheets.vertices_pushed == 0  # far from the sphere
    v = rep.verification
    assert v.ok, [str(c) for c in v.failed]
    checks = {c.name: c for c in v.checks}
    assert "not closed because of 1 kept open sheet" in checks["closed"].detail
    assert checks["open_sheets"].passed and "manifold, oriented, no intersections" in checks["open_sheets"].detail
    assert "[1, 0, 1]" in checks["topology"].detail and "input_markers_kept" not in checks
    assert v.figures["open_sheets"][0]["n_boundary_loops"] == 1
    sheets = find_open_sheets(out)
    assert len(sheets) == 1 and sheets[0].markers == [DISK]
    assert np.array_equal(np.flatnonzero(out.markers == DISK), sheets[0].faces)
    assert sheets[0].area == pytest.approx(area(dv, df), rel=0.02)
    # the sheet stays in its plane and its rim on the input rim polyline (a constrained curve)
    sv = out.vertices[np.unique(out.faces[sheets[0].faces])]
    assert np.abs(sv[:, 2] - 0.1).max() < 1e-9
    rim = dv[1 + 3 * 6 * 5: 1 + 3 * 6 * 5 + 36]  # the outer ring, in order
    assert np.allclose(np.linalg.norm(rim[:, :2], axis=1), 0.5)
    bv = out.vertices[boundary_vertices(out, sheets[0].faces)]
    assert polyline_distance(bv, rim).max() < 1e-9
    # the volume figure is the sphere's alone
    assert v.figures["volume_change_pct"] is not None and abs(v.figures["volume_change_pct"]) < 1.0


def test_default_drops_the_sheet_and_points_to_keep():
    m = sphere_with_disk()
    out, rep = cellmesh.condition(m)
    assert find_open_sheets(out) == [] and DISK not in np.unique(out.markers)
    c = {c.name: c for c in rep.verification.checks}["input_markers_kept"]
    assert not c.passed and not c.required and "open_sheets='keep'" in c.detail and "--keep-sheets" in c.detail
    with pytest.raises(InvalidMeshError, match="open sheet.*open_sheets='keep'"):
        cellmesh.condition(m, open_sheets="refuse")
    with pytest.raises(InvalidArgumentError, match="open_sheets"):
        cellmesh.condition(m, open_sheets="maybe")


def test_a_crossing_sheet_is_trimmed_to_the_inside():
    """A disk of radius 1.2 through the unit sphere: the part outside (the smaller side) is cut
    away, the rest keeps the clearance and intersects nothing."""
    m = sphere_with_disk(1.2, 12, 0.1)
    n_sphere = icosphere(1.0, 3).n_faces
    assert len(self_intersecting_pairs(m))
    out, rep = prepare_sheets(m, np.arange(n_sphere, m.n_faces), gap=0.1)
    assert np.array_equal(out.faces[:n_sphere], m.faces[:n_sphere])  # the closed part is unchanged
    assert len(self_intersecting_pairs(out)) == 0 and rep.pairs_left == 0
    sheets = find_open_sheets(out)
    assert len(sheets) == 1 and sheets[0].n_boundary_loops == 1
    sv = out.vertices[np.unique(out.faces[sheets[0].faces])]
    assert np.abs(sv[:, 2] - 0.1).max() < 1e-12  # cut within its plane
    # inside the sphere (the icosphere's faces lie inside the unit sphere: its inradius bounds them)
    r = np.linalg.norm(sv[:, :2], axis=1)
    assert r.max() < np.sqrt(1 - 0.1**2)
    # the cut follows the sphere within a disk edge (0.1) plus the clearance; the icosphere's
    # faces lie between radii 0.985 and 1
    inner = np.sqrt(0.985**2 - 0.1**2) - 0.1 - 2 * rep.gap
    assert r.max() > inner
    assert rep.area_after == pytest.approx(sheets[0].area)
    assert np.pi * inner**2 < rep.area_after < np.pi * (1 - 0.1**2)
    assert rep.area_trimmed == pytest.approx(rep.area_before - rep.area_after)
    # and the pipeline keeps it
    cond, crep = cellmesh.condition(m, open_sheets="keep")
    assert crep.verification.ok, [str(c) for c in crep.verification.failed]
    assert find_open_sheets(cond)[0].area == pytest.approx(rep.area_after, rel=0.02)


def test_verify_reports_a_sheet_crossing_the_surface():
    m = sphere_with_disk(1.3, 13, 0.1)
    v = cellmesh.verify(m, allow_open_sheets=True)
    checks = {c.name: c for c in v.checks}
    assert not v.ok and not checks["self_intersections"].passed
    assert not checks["open_sheets"].passed and "faces intersect another face" in checks["open_sheets"].detail
    assert checks["closed"].passed  # manifold apart from the sheet's rim
    plain = {c.name: c for c in cellmesh.verify(m).checks}
    assert not plain["closed"].passed and "boundary edges" in plain["closed"].detail


def spherical_cap(theta: float, rings: int) -> SurfaceMesh:
    """The cap of the unit sphere within polar angle ``theta``: the disk of radius ``theta``
    mapped onto the sphere by polar angle = distance from the centre. Its rim is a regular
    6·rings-gon on the circle z = cos(theta); faces point outward."""
    v, f = disk(theta, rings)
    r = np.linalg.norm(v[:, :2], axis=1)
    phi = np.arctan2(v[:, 1], v[:, 0])
    return SurfaceMesh(np.c_[np.sin(r) * np.cos(phi), np.sin(r) * np.sin(phi), np.cos(r)], f)


@pytest.mark.parametrize("factor", [2.0, 0.5])
def test_remesh_keeps_an_open_boundary_as_a_constrained_curve(factor):
    """An open spherical cap remeshed coarser (collapses along the rim) and finer (splits along
    it): the rim's vertices stay on the input rim polyline, every vertex within the tolerance of
    the input, the cap one disk."""
    cap = spherical_cap(1.0, 12)
    rim_ids = boundary_vertices(cap, np.arange(cap.n_faces))
    rim = _ordered_loop(cap, rim_ids)
    tol = 0.01
    L = factor * float(cellmesh.info(cap, self_intersections=False).edge_length["mean"])
    out, rep = cellmesh.remesh(cap, target_edge_length=L, tolerance=tol)
    i = cellmesh.info(out, self_intersections=False)
    assert i.betti == [1, 0, 0] and i.n_boundary_loops == 1 and i.n_nonmanifold_edges == 0
    bv = boundary_vertices(out, np.arange(out.n_faces))
    assert polyline_distance(out.vertices[bv], rim).max() < 1e-9
    assert (len(bv) > len(rim_ids)) == (factor < 1) and len(bv) != len(rim_ids)
    assert rep.max_deviation <= tol and rep.tolerance_met
    d = cellmesh.surface_distance(cap, out)
    assert d.hausdorff <= tol
    assert area(out.vertices, out.faces) == pytest.approx(area(cap.vertices, cap.faces), rel=0.02)


def test_remesh_pins_the_turns_of_a_jagged_open_rim():
    """A cap cut out of an icosphere along its edges has a zig-zag rim; at twice the input edge
    length the output's chords cut the rim's outer turns off by more than the tolerance, and the
    repair rounds slide the nearest output rim vertex onto each such turn (pin_on_curve)."""
    s = icosphere(1.0, 4)
    cen = s.vertices[s.faces].mean(axis=1)
    cap = SurfaceMesh(*_compact(SurfaceMesh(s.vertices, s.faces[cen[:, 2] > 0.3])))
    rim = _ordered_loop(cap, boundary_vertices(cap, np.arange(cap.n_faces)))
    L = 2.0 * float(cellmesh.info(cap, self_intersections=False).edge_length["mean"])
    tol = 0.05
    _, plain = cellmesh.remesh(cap, target_edge_length=L, tolerance=tol, repair_rounds=0)
    assert plain.max_deviation > tol  # the chords alone miss the turns
    out, rep = cellmesh.remesh(cap, target_edge_length=L, tolerance=tol)
    assert rep.n_pinned > 0 and rep.max_deviation <= tol
    bv = boundary_vertices(out, np.arange(out.n_faces))
    assert polyline_distance(out.vertices[bv], rim).max() < 1e-9


def _compact(m: SurfaceMesh):
    used, inv = np.unique(m.faces, return_inverse=True)
    return m.vertices[used], inv.reshape(-1, 3)


def _ordered_loop(m: SurfaceMesh, ids: np.ndarray) -> np.ndarray:
    """The boundary loop's vertex positions in order."""
    f = m.faces.astype(np.int64)
    d = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(d, axis=1)
    u, inv, c = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    nxt = {int(a): int(b) for a, b in d[c[inv] == 1]}
    start = int(ids[0])
    loop, v = [start], nxt[start]
    while v != start:
        loop.append(v)
        v = nxt[v]
    assert len(loop) == len(ids)
    return m.vertices[loop]


# ----------------------------------------------------------------------------------------------
# tetmesh


def test_tetmesh_embeds_a_sheet_as_internal_facets():
    m = sphere_with_disk()
    dv, df = disk(0.5, 6, 0.1)
    tets, rep = cellmesh.tetmesh(m)
    assert len(rep.sheets) == 1
    sh = rep.sheets[0]
    assert sh.name == "disk" and sh.region == 1 and sh.markers == [DISK] and sh.n_boundary_edges == 36
    assert rep.boundary_names[DISK] == "disk"
    # the surface kept exactly (-Y): the disk's facets are its triangles
    a = area(dv, df)
    assert abs(rep.boundary_areas[DISK] - a) < 1e-9 and abs(sh.area - a) < 1e-9
    sphere = icosphere(1.0, 3)
    assert abs(rep.boundary_areas[1] - area(sphere.vertices, sphere.faces)) < 1e-9
    assert rep.max_relative_volume_error < 1e-9
    # the disk's triangles are interior faces: two tets on each
    bf = np.sort(tets.boundary_faces[tets.boundary_markers == DISK], axis=1)
    t = tets.tets.astype(np.int64)
    tf = np.sort(np.concatenate([t[:, [0, 1, 2]], t[:, [0, 1, 3]], t[:, [0, 2, 3]], t[:, [1, 2, 3]]]), axis=1)
    u, c = np.unique(tf, axis=0, return_counts=True)
    lookup = {tuple(x): int(k) for x, k in zip(u, c)}
    assert len(bf) == len(df) and all(lookup.get(tuple(x)) == 2 for x in bf)


def test_tetmesh_names_a_sheet_crossing_a_surface():
    m = sphere_with_disk(1.3, 13, 0.1)
    with pytest.raises(InvalidMeshError,
                       match=r"open sheet 'disk' crosses surface 'surface0' \(\d+ face pairs between them\), "
                             r"e\.g\. face \d+ of input 0 and face \d+ of input 0"):
        cellmesh.tetmesh(m)
    with pytest.raises(InvalidMeshError, match="not a closed manifold"):
        cellmesh.tetmesh(sphere_with_disk(), open_sheets="refuse")
    with pytest.raises(InvalidMeshError, match="lies inside no closed surface"):
        s = icosphere(1.0, 2)
        dv, df = disk(0.5, 3, 0.0)
        cellmesh.tetmesh([s, SurfaceMesh(dv + [3.0, 0, 0], df)])


def test_dolfinx_facet_tags_hold_the_sheet(tmp_path):
    pytest.importorskip("mpi4py.MPI")
    dolfinx = pytest.importorskip("dolfinx")
    import ufl
    from dolfinx import fem

    from cellmesh import fenicsx

    m = sphere_with_disk()
    dv, df = disk(0.5, 6, 0.1)
    tets, _ = cellmesh.tetmesh(m)
    cellmesh.export_tetmesh(tets, tmp_path / "disk.xdmf")
    dm, _, ft, table = fenicsx.read_xdmf(tmp_path / "disk.xdmf")
    assert DISK in set(ft.values.tolist())
    one = fem.Constant(dm, dolfinx.default_scalar_type(1.0))
    dS = ufl.Measure("dS", domain=dm, subdomain_data=ft)
    ds = ufl.Measure("ds", domain=dm, subdomain_data=ft)
    sheet = fem.assemble_scalar(fem.form(one("+") * dS(DISK)))
    assert abs(sheet - area(dv, df)) < 1e-9
    assert abs(fem.assemble_scalar(fem.form(one * ds(DISK)))) < 1e-12  # interior, not exterior
    sphere = icosphere(1.0, 3)
    assert abs(fem.assemble_scalar(fem.form(one * ds(1))) - area(sphere.vertices, sphere.faces)) < 1e-9


# ----------------------------------------------------------------------------------------------
# command line


def test_cli_keep_sheets(tmp_path, capsys):
    from cellmesh.cli import main

    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    cellmesh.write(sphere_with_disk(), src)
    assert main(["condition", str(src), str(dst), "--keep-sheets", "--report", str(tmp_path / "r.json")]) == 0
    text = capsys.readouterr().out
    assert "kept an open sheet" in text and "not closed because of 1 kept open sheet" in text
    out = cellmesh.read(dst)
    assert len(find_open_sheets(out)) == 1 and out.marker_table.name_of(DISK) == "disk"
    import json

    r = json.loads((tmp_path / "r.json").read_text())
    assert r["open_sheets"] == "keep" and r["sheets"]["n_sheets"] == 1 and r["verification"]["ok"]
    assert main(["condition", str(src), str(tmp_path / "x.ply"), "--keep-sheets", "--refuse-open-sheets"]) == 1
    assert "contradict" in capsys.readouterr().err


def test_cli_tetmesh_embeds_the_kept_sheet(tmp_path, capsys):
    from cellmesh.cli import main

    src, cond = tmp_path / "in.ply", tmp_path / "cond.ply"
    cellmesh.write(sphere_with_disk(), src)
    assert main(["condition", str(src), str(cond), "--keep-sheets", "--quiet"]) == 0
    assert main(["tetmesh", str(cond), "-o", str(tmp_path / "t.vtu")]) == 0
    text = capsys.readouterr().out
    assert "open sheet disk" in text and "embedded as internal facets of region 1" in text
    assert main(["tetmesh", str(cond), "-o", str(tmp_path / "u.vtu"), "--refuse-open-sheets"]) == 1
    assert "not a closed manifold" in capsys.readouterr().err
    assert cellmesh.find_open_sheets is find_open_sheets


def test_mesh_job_keeps_sheets_when_asked(tmp_path):
    src = tmp_path / "cell_disk.ply"
    cellmesh.write(sphere_with_disk(), src)
    dv, df = disk(0.5, 6, 0.1)
    job = cellmesh.mesh_job(src, tmp_path / "out", config={"condition": {"open_sheets": "keep"},
                                                           "output": {"formats": ["xdmf"], "report": False}})
    b = job.summary()["tet"]["boundaries"]
    assert b["7"]["name"] == "disk" and b["7"]["area"] == pytest.approx(area(dv, df), rel=0.02)
    with pytest.raises(InvalidArgumentError, match="open_sheets"):
        cellmesh.mesh_job(src, tmp_path / "out2", config={"condition": {"open_sheets": "maybe"}})


def test_tetmesh_puts_each_sheet_in_its_own_region():
    """Nested spheres (radii 1 and 0.5) with one disk between them and one inside the inner one:
    each disk lies in the region that holds it; inside a hole it is an error."""
    outer, inner = icosphere(1.0, 3), icosphere(0.5, 2)
    d1v, d1f = disk(0.15, 3, 0.7)  # between the spheres
    d2v, d2f = disk(0.2, 3, 0.0)  # inside the inner sphere
    parts = [(outer.vertices, outer.faces, 0), (inner.vertices, inner.faces, 0), (d1v, d1f, 21), (d2v, d2f, 22)]
    v, f, m, off = [], [], [], 0
    for pv, pf, mk in parts:
        v.append(pv)
        f.append(np.asarray(pf, dtype=np.int64) + off)
        m.append(np.full(len(pf), mk, np.int32))
        off += len(pv)
    mesh = SurfaceMesh(np.concatenate(v), np.concatenate(f), np.concatenate(m))
    tets, rep = cellmesh.tetmesh(mesh)
    where = {sh.markers[0]: (sh.region, sh.surface) for sh in rep.sheets}
    assert where[21][0] == 1 and where[22][0] == 2 and where[21][1] != where[22][1]
    for mk, (dv, df) in ((21, (d1v, d1f)), (22, (d2v, d2f))):
        assert abs(rep.boundary_areas[mk] - area(dv, df)) < 1e-9
    with pytest.raises(InvalidMeshError, match="which is a hole"):
        cellmesh.tetmesh(mesh, holes=[1])
