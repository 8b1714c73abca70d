"""cellmesh.export: every tet-mesh format read back independently (h5py, meshio, XML parsing),
the JSON marker tables, surface exports with markers, and the ``cellmesh tetmesh`` verb."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import cellmesh
from cellmesh import SurfaceMesh
from cellmesh.cli import main as cli_main
from cellmesh.datasets import icosphere
from cellmesh.export import export, export_surface, marker_table_path
from cellmesh.export.dolfin_legacy import all_facets

pytest.importorskip("tetgen")


def capped_sphere(r=1.0, k=2, z_cap=0.7, marker=11):
    s = icosphere(r, k)
    cz = s.vertices[s.faces].mean(axis=1)[:, 2]
    return SurfaceMesh(s.vertices, s.faces, np.where(cz > z_cap * r, marker, 0), {marker: "PSD"})


@pytest.fixture(scope="module")
def tet():
    mesh, rep = cellmesh.tetmesh([capped_sphere(), icosphere(0.4, 1)], names=["spine", "sa"],
                                 region_names={"spine": "cytosol"})
    return mesh, rep


def sorted_rows(a):
    a = np.sort(np.asarray(a, np.int64), axis=1)
    return a[np.lexsort(a.T[::-1])]


def test_marker_table_json(tet, tmp_path):
    mesh, rep = tet
    files = export(mesh, tmp_path / "m.vtu")
    assert files[-1] == marker_table_path(tmp_path / "m.vtu") == tmp_path / "m.markers.json"
    t = json.loads(files[-1].read_text())
    assert t["regions"]["1"]["name"] == "cytosol" and t["regions"]["2"]["name"] == "sa"
    assert t["boundaries"]["11"]["name"] == "PSD"
    assert sum(r["n_tets"] for r in t["regions"].values()) == mesh.n_tets
    assert sum(b["n_faces"] for b in t["boundaries"].values()) == len(mesh.boundary_faces)
    for k, r in t["regions"].items():
        assert r["volume"] == pytest.approx(rep.region_volumes[int(k)], rel=1e-12)
    for k, b in t["boundaries"].items():
        assert b["area"] == pytest.approx(rep.boundary_areas[int(k)], rel=1e-12)


def test_xdmf_layout_uncompressed(tet, tmp_path):
    import h5py

    mesh, _ = tet
    files = export(mesh, tmp_path / "m.xdmf")
    assert [f.name for f in files] == ["m.xdmf", "m.h5", "m.markers.json"]
    with h5py.File(files[1], "r") as f:
        names = []
        f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        for n in names:
            assert f[n].compression is None and f[n].chunks is None, n
        assert np.array_equal(f["/Mesh/mesh/geometry"][()], mesh.vertices)
        assert np.array_equal(f["/Mesh/mesh/topology"][()], mesh.tets)
        assert np.array_equal(f["/MeshTags/cell_tags/Values"][()].ravel(), mesh.regions)
        assert np.array_equal(f["/MeshTags/facet_tags/topology"][()], mesh.boundary_faces)
        assert np.array_equal(f["/MeshTags/facet_tags/Values"][()].ravel(), mesh.boundary_markers)
    root = ET.parse(files[0]).getroot()
    grids = [g.get("Name") for g in root.iter("Grid")]
    assert grids == ["mesh", "cell_tags", "facet_tags"]


def test_gmsh_41_physical_groups(tet, tmp_path):
    import meshio

    mesh, _ = tet
    path = export(mesh, tmp_path / "m.msh")[0]
    assert path.read_text().startswith("$MeshFormat\n4.1 0 8\n")
    m = meshio.read(path)
    tets = np.concatenate([c.data for c in m.cells if c.type == "tetra"])
    tris = np.concatenate([c.data for c in m.cells if c.type == "triangle"])
    phys = m.cell_data["gmsh:physical"]
    tphys = np.concatenate([p for p, c in zip(phys, m.cells) if c.type == "tetra"])
    fphys = np.concatenate([p for p, c in zip(phys, m.cells) if c.type == "triangle"])
    assert np.array_equal(sorted_rows(tets), sorted_rows(mesh.tets))
    assert np.array_equal(np.sort(tphys), np.sort(mesh.regions))
    assert len(tris) == len(mesh.boundary_faces)
    for b in np.unique(mesh.boundary_markers):
        assert np.array_equal(sorted_rows(tris[fphys == b]), sorted_rows(mesh.boundary_faces[mesh.boundary_markers == b]))
    assert m.field_data["PSD"].tolist() == [11, 2]
    assert m.field_data["cytosol"].tolist() == [1, 3]


def test_vtu_marker_arrays(tet, tmp_path):
    import meshio

    mesh, _ = tet
    m = meshio.read(export(mesh, tmp_path / "m.vtu")[0])
    blocks = {c.type: i for i, c in enumerate(m.cells)}
    assert np.array_equal(m.cells[blocks["tetra"]].data, mesh.tets)
    assert np.array_equal(m.cell_data["region"][blocks["tetra"]], mesh.regions)
    assert np.array_equal(m.cell_data["boundary"][blocks["triangle"]], mesh.boundary_markers)
    assert np.all(m.cell_data["boundary"][blocks["tetra"]] == -1)


def test_dolfin_xml_facet_collection_matches_boundary(tet, tmp_path):
    mesh, _ = tet
    files = export(mesh, tmp_path / "m.xml")
    assert [f.name for f in files] == ["m.xml", "m_cell_markers.xml", "m_facet_markers.xml", "m.markers.json"]
    root = ET.parse(files[0]).getroot()
    msh = root.find("mesh")
    assert msh.get("celltype") == "tetrahedron"
    verts = np.array([[float(v.get(c)) for c in "xyz"] for v in msh.find("vertices")])
    cells = np.array([[int(c.get(f"v{i}")) for i in range(4)] for c in msh.find("cells")])
    assert np.array_equal(verts, mesh.vertices)
    assert np.all(np.diff(cells, axis=1) > 0)  # ascending, as DOLFIN orders them
    assert np.array_equal(sorted_rows(cells), sorted_rows(mesh.tets))
    cm = ET.parse(files[1]).getroot().find("mesh_function")
    assert [int(e.get("value")) for e in cm] == mesh.regions.tolist()
    fm = ET.parse(files[2]).getroot().find("mesh_value_collection")
    assert fm.get("dim") == "2" and int(fm.get("size")) == len(mesh.boundary_faces)
    rebuilt = []
    for e in fm:
        c, k = int(e.get("cell_index")), int(e.get("local_entity"))
        rebuilt.append((*np.delete(cells[c], k).tolist(), int(e.get("value"))))
    want = sorted((*sorted(f), int(m)) for f, m in zip(mesh.boundary_faces.tolist(), mesh.boundary_markers.tolist()))
    assert sorted(rebuilt) == want


def test_smart_h5_layout(tet, tmp_path):
    import h5py

    mesh, _ = tet
    path = export(mesh, tmp_path / "m.h5")[0]
    facets, _, _ = all_facets(mesh.tets)
    with h5py.File(path, "r") as f:
        assert set(f.keys()) == {"mesh", "mf3", "mf2"}
        top = f["/mesh/topology"]
        assert top.attrs["celltype"] == b"tetrahedron"
        assert np.array_equal(f["/mesh/coordinates"][()], mesh.vertices)
        assert np.array_equal(sorted_rows(top[()]), sorted_rows(mesh.tets))
        assert np.array_equal(f["/mf3/values"][()], mesh.regions.astype(np.uint64))
        mf2 = f["/mf2/topology"][()]
        vals = f["/mf2/values"][()]
        assert len(mf2) == len(facets)  # every facet of the mesh, interior ones with 0
        assert int((vals != 0).sum()) == len(mesh.boundary_faces)
        got = sorted((*r, int(v)) for r, v in zip(np.sort(mf2, axis=1).tolist(), vals.tolist()) if v)
        want = sorted((*sorted(fc), int(m)) for fc, m in zip(mesh.boundary_faces.tolist(), mesh.boundary_markers.tolist()))
        assert got == want
        # Euler: V - E + F - T = 1 for a ball; F counted here must be the true facet count
        edges = np.unique(np.sort(mesh.tets[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]].reshape(-1, 2), axis=1), axis=0)
        assert mesh.n_vertices - len(edges) + len(mf2) - mesh.n_tets == 1


def test_surface_export_keeps_markers(tmp_path):
    import h5py

    s = capped_sphere()
    files = export_surface(s, tmp_path / "s.ply")
    back = cellmesh.read(files[0])
    assert np.array_equal(back.markers, s.markers)
    t = json.loads(files[-1].read_text())
    assert t["kind"] == "surface" and t["boundaries"]["11"]["name"] == "PSD"
    files = export_surface(s, tmp_path / "s.xdmf")
    with h5py.File(files[1], "r") as f:
        assert np.array_equal(f["/MeshTags/cell_tags/Values"][()].ravel(), s.markers)


def test_export_rejects_unknown_format_and_surfaces(tet, tmp_path):
    mesh, _ = tet
    with pytest.raises(cellmesh.UnsupportedFormatError):
        export(mesh, tmp_path / "m.stl")
    with pytest.raises(cellmesh.InvalidArgumentError):
        export(capped_sphere(), tmp_path / "m.xdmf")


def test_cli_tetmesh_writes_mesh_report_and_table(tmp_path, capsys):
    pm, er = tmp_path / "pm.ply", tmp_path / "er.off"
    cellmesh.write(capped_sphere(), pm)
    cellmesh.write(icosphere(0.4, 1), er)
    out = tmp_path / "cell.xdmf"
    rc = cli_main(["tetmesh", str(pm), str(er), "-o", str(out), "--report", str(tmp_path / "r.json"), "--min-dihedral", "12"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "region 1 pm" in text and "region 2 er" in text
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["min_dihedral_deg"] >= 12.0
    assert rep["max_relative_volume_error"] < 1e-12
    assert (tmp_path / "cell.h5").exists() and (tmp_path / "cell.markers.json").exists()


def test_cli_spec_hole_and_enclosure(tmp_path):
    pm, er = tmp_path / "pm.ply", tmp_path / "er.off"
    cellmesh.write(capped_sphere(), pm)
    cellmesh.write(icosphere(0.4, 1), er)
    spec = tmp_path / "cell.toml"
    spec.write_text(
        '[[surface]]\npath = "pm.ply"\nname = "PM"\ndefault_marker = 5\n'
        '[[surface]]\npath = "er.off"\nname = "ER"\nhole = true\n'
        '[regions]\nPM = "cytosol"\n[boundaries]\n5 = "membrane"\n'
        '[options]\nenclose = "box"\nmargin = 0.5\nenclose_marker = 99\n'
    )
    out = tmp_path / "cell.msh"
    assert cli_main(["tetmesh", "--spec", str(spec), "-o", str(out), "--quiet"]) == 0
    t = json.loads((tmp_path / "cell.markers.json").read_text())
    assert {k: v["name"] for k, v in t["regions"].items()} == {"1": "exterior", "2": "cytosol"}
    assert t["boundaries"]["5"]["name"] == "membrane" and t["boundaries"]["99"]["name"] == "enclosure"
    assert t["boundaries"]["11"]["name"] == "PSD"


def test_cli_reports_intersections_as_one_line(tmp_path, capsys):
    a, b = tmp_path / "a.off", tmp_path / "b.off"
    s = icosphere(1.0, 1)
    cellmesh.write(s, a)
    cellmesh.write(SurfaceMesh(s.vertices + [0.7, 0, 0], s.faces), b)
    assert cli_main(["tetmesh", str(a), str(b), "-o", str(tmp_path / "x.xdmf")]) == 1
    err = capsys.readouterr().err
    assert "surfaces 'a' and 'b' intersect" in err and err.count("\n") == 1
