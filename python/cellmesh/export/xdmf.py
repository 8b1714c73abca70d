"""XDMF 3 + HDF5 that dolfinx reads: ``XDMFFile.read_mesh(name="mesh")`` and
``read_meshtags(mesh, name="cell_tags" / "facet_tags")``.

Datasets are contiguous and uncompressed (the dolfinx wheel's HDF5 has no deflate filter).
Layout: ``/Mesh/mesh/geometry`` (n, 3) float64, ``/Mesh/mesh/topology`` (k, 4) int64,
``/MeshTags/<name>/topology`` and ``/MeshTags/<name>/Values`` (int32, shape (k, 1)).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.atomic import atomic_path
from ..mesh import SurfaceMesh, TetMesh

_CELL = {4: "Tetrahedron", 3: "Triangle"}


def _grid_mesh(h5: str, cells: np.ndarray, n_vertices: int) -> str:
    k, w = cells.shape
    return (
        '    <Grid Name="mesh" GridType="Uniform">\n'
        f'      <Topology TopologyType="{_CELL[w]}" NumberOfElements="{k}" NodesPerElement="{w}">\n'
        f'        <DataItem Dimensions="{k} {w}" NumberType="Int" Precision="8" Format="HDF">{h5}:/Mesh/mesh/topology</DataItem>\n'
        "      </Topology>\n"
        '      <Geometry GeometryType="XYZ">\n'
        f'        <DataItem Dimensions="{n_vertices} 3" NumberType="Float" Precision="8" Format="HDF">{h5}:/Mesh/mesh/geometry</DataItem>\n'
        "      </Geometry>\n"
        "    </Grid>\n"
    )


def _grid_tags(h5: str, name: str, ents: np.ndarray) -> str:
    k, w = ents.shape
    return (
        f'    <Grid Name="{name}" GridType="Uniform">\n'
        '      <xi:include xpointer="xpointer(/Xdmf/Domain/Grid[@Name=\'mesh\']/Geometry)" />\n'
        f'      <Topology TopologyType="{_CELL[w]}" NumberOfElements="{k}" NodesPerElement="{w}">\n'
        f'        <DataItem Dimensions="{k} {w}" NumberType="Int" Precision="8" Format="HDF">{h5}:/MeshTags/{name}/topology</DataItem>\n'
        "      </Topology>\n"
        f'      <Attribute Name="{name}" AttributeType="Scalar" Center="Cell">\n'
        f'        <DataItem Dimensions="{k} 1" NumberType="Int" Precision="4" Format="HDF">{h5}:/MeshTags/{name}/Values</DataItem>\n'
        "      </Attribute>\n"
        "    </Grid>\n"
    )


def _write(path: Path, vertices, cells, tags: dict[str, tuple[np.ndarray, np.ndarray]]) -> list[Path]:
    import h5py

    h5path = path.with_suffix(".h5")
    with atomic_path(h5path) as tmp:
        with h5py.File(tmp, "w") as f:  # contiguous, no filters
            f.create_dataset("/Mesh/mesh/geometry", data=np.ascontiguousarray(vertices, np.float64))
            f.create_dataset("/Mesh/mesh/topology", data=np.ascontiguousarray(cells, np.int64))
            for name, (ents, vals) in tags.items():
                f.create_dataset(f"/MeshTags/{name}/topology", data=np.ascontiguousarray(ents, np.int64))
                f.create_dataset(f"/MeshTags/{name}/Values", data=np.ascontiguousarray(np.asarray(vals, np.int32).reshape(-1, 1)))
    xml = ['<?xml version="1.0"?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n',
           '<Xdmf Version="3.0" xmlns:xi="https://www.w3.org/2001/XInclude">\n  <Domain>\n',
           _grid_mesh(h5path.name, np.asarray(cells), len(vertices))]
    for name, (ents, _vals) in tags.items():
        xml.append(_grid_tags(h5path.name, name, np.asarray(ents)))
    xml.append("  </Domain>\n</Xdmf>\n")
    with atomic_path(path) as tmp:
        tmp.write_text("".join(xml))
    return [path, h5path]


def write_tet(mesh: TetMesh, path: Path, provenance: str | None = None) -> list[Path]:
    files = _write(
        path,
        mesh.vertices,
        mesh.tets,
        {
            "cell_tags": (mesh.tets, mesh.regions),
            "facet_tags": (mesh.boundary_faces, mesh.boundary_markers),
        },
    )
    _embed_provenance(path, provenance)
    return files


def write_surface(mesh: SurfaceMesh, path: Path, provenance: str | None = None) -> list[Path]:
    files = _write(path, mesh.vertices, mesh.faces, {"cell_tags": (mesh.faces, mesh.markers)})
    _embed_provenance(path, provenance)
    return files


def _embed_provenance(path: Path, provenance: str | None) -> None:
    """Put ``provenance`` (JSON) in an ``Information`` element named ``provenance`` (as CDATA) at
    the top of the XDMF ``Domain``; readers that do not know it (dolfinx) skip it."""
    if provenance is None:
        return
    body = provenance.replace("]]>", "]]]]><![CDATA[>")
    text = path.read_text()
    text = text.replace("  <Domain>\n", f'  <Domain>\n    <Information Name="provenance"><![CDATA[{body}]]></Information>\n', 1)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
