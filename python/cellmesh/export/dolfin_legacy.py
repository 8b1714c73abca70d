"""Legacy DOLFIN (FEniCS 2019) files: XML, and the HDF5 layout SMART reads.

XML (``OUT.xml``)
    ``<mesh celltype="tetrahedron" dim="3">`` with every tet's vertices in ascending order (as
    DOLFIN orders them), ``OUT_cell_markers.xml`` (a ``mesh_function`` of dim 3, one value per
    tet) and ``OUT_facet_markers.xml`` (a ``mesh_value_collection`` of dim 2: one entry per marked
    triangle, given as (tet, local facet), local facet ``i`` being the facet opposite the tet's
    ``i``-th vertex).
HDF5 (``OUT.h5``)
    What ``HDF5File.write(mesh, "/mesh")`` and ``write(MeshFunction, "/mf3" / "/mf2")`` produce:
    ``/mesh/coordinates`` (n, 3), ``/mesh/topology`` (k, 4) with attributes ``celltype`` and
    ``partition``, ``/mesh/cell_indices``; ``/mf3`` and ``/mf2`` each hold ``coordinates``,
    ``topology`` (entities by vertex) and ``values`` (uint64). ``/mf2`` lists every facet of the
    mesh (0 for unmarked interior facets), so SMART's ``MeshFunction("size_t", mesh, 2)`` is
    complete. Uncompressed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..exceptions import InvalidArgumentError
from ..io.atomic import atomic_path
from ..mesh import TetMesh


def _check_unsigned(mesh: TetMesh) -> None:
    if (mesh.regions.size and mesh.regions.min() < 0) or (mesh.boundary_markers.size and mesh.boundary_markers.min() < 0):
        raise InvalidArgumentError("legacy DOLFIN markers are unsigned: relabel negative region/boundary markers")


def all_facets(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique facets of a tet mesh: (facets (f, 3) sorted vertex ids, tet of each of the 4k local
    facets' facet id (k, 4), first tet of each facet (f,))."""
    t = np.sort(tets.astype(np.int64), axis=1)
    local = np.stack([t[:, [1, 2, 3]], t[:, [0, 2, 3]], t[:, [0, 1, 3]], t[:, [0, 1, 2]]], axis=1)  # opposite vertex i
    flat = local.reshape(-1, 3)
    uniq, idx, inv = np.unique(flat, axis=0, return_index=True, return_inverse=True)
    return uniq, inv.reshape(-1, 4), idx // 4


def _facet_values(mesh: TetMesh, facets: np.ndarray) -> np.ndarray:
    """Marker per unique facet (0 where unmarked)."""
    vals = np.zeros(len(facets), np.int64)
    if len(mesh.boundary_faces):
        b = np.sort(mesh.boundary_faces.astype(np.int64), axis=1)
        # locate each boundary face among the unique facets by an integer key
        n = int(max(facets.max(), b.max())) + 1
        fk = (facets[:, 0] * n + facets[:, 1]) * n + facets[:, 2]
        bk = (b[:, 0] * n + b[:, 1]) * n + b[:, 2]
        order = np.argsort(fk)
        pos = np.searchsorted(fk[order], bk)
        pos = np.clip(pos, 0, len(fk) - 1)
        found = fk[order][pos] == bk
        if not np.all(found):
            raise InvalidArgumentError(f"{int(np.sum(~found))} boundary faces are not facets of the tets")
        vals[order[pos]] = mesh.boundary_markers
    return vals


def _xml_comment(provenance: str | None) -> list[str]:
    if provenance is None:
        return []
    return ["<!-- cellmesh provenance (JSON):\n", provenance.replace("--", "- -"), "\n-->\n"]


def write_xml(mesh: TetMesh, path: Path, provenance: str | None = None) -> list[Path]:
    _check_unsigned(mesh)
    t = np.sort(mesh.tets.astype(np.int64), axis=1)
    v = mesh.vertices
    out = ['<?xml version="1.0" encoding="UTF-8"?>\n', *_xml_comment(provenance),
           '<dolfin xmlns:dolfin="http://fenicsproject.org">\n',
           '  <mesh celltype="tetrahedron" dim="3">\n', f'    <vertices size="{len(v)}">\n']
    out += [f'      <vertex index="{i}" x="{x!r}" y="{y!r}" z="{z!r}" />\n' for i, (x, y, z) in enumerate(v.tolist())]
    out += ["    </vertices>\n", f'    <cells size="{len(t)}">\n']
    out += [f'      <tetrahedron index="{i}" v0="{a}" v1="{b}" v2="{c}" v3="{d}" />\n' for i, (a, b, c, d) in enumerate(t.tolist())]
    out += ["    </cells>\n", "  </mesh>\n", "</dolfin>\n"]
    with atomic_path(path) as tmp:
        tmp.write_text("".join(out))

    cpath = path.with_name(path.stem + "_cell_markers.xml")
    out = ['<?xml version="1.0" encoding="UTF-8"?>\n', '<dolfin xmlns:dolfin="http://fenicsproject.org">\n',
           f'  <mesh_function type="uint" dim="3" size="{len(t)}">\n']
    out += [f'    <entity index="{i}" value="{int(r)}" />\n' for i, r in enumerate(mesh.regions.tolist())]
    out += ["  </mesh_function>\n", "</dolfin>\n"]
    with atomic_path(cpath) as tmp:
        tmp.write_text("".join(out))

    facets, local_ids, first_tet = all_facets(mesh.tets)
    vals = _facet_values(mesh, facets)
    # (tet, local facet) of each marked facet: the first tet holding it
    marked = np.flatnonzero(vals != 0)
    flat = local_ids.ravel()
    order = np.argsort(flat, kind="stable")
    firsts = order[np.searchsorted(flat[order], marked)]
    fpath = path.with_name(path.stem + "_facet_markers.xml")
    out = ['<?xml version="1.0" encoding="UTF-8"?>\n', '<dolfin xmlns:dolfin="http://fenicsproject.org">\n',
           f'  <mesh_value_collection name="facet_markers" type="uint" dim="2" size="{len(marked)}">\n']
    out += [f'    <value cell_index="{int(k // 4)}" local_entity="{int(k % 4)}" value="{int(vals[f])}" />\n'
            for f, k in zip(marked.tolist(), firsts.tolist())]
    out += ["  </mesh_value_collection>\n", "</dolfin>\n"]
    with atomic_path(fpath) as tmp:
        tmp.write_text("".join(out))
    return [path, cpath, fpath]


def write_h5(mesh: TetMesh, path: Path, provenance: str | None = None) -> list[Path]:
    import h5py

    _check_unsigned(mesh)
    facets, _, _ = all_facets(mesh.tets)
    fvals = _facet_values(mesh, facets)
    t = np.sort(mesh.tets.astype(np.uint64), axis=1)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            if provenance is not None:
                f.attrs["provenance"] = provenance
            f.create_dataset("/mesh/coordinates", data=mesh.vertices.astype(np.float64))
            top = f.create_dataset("/mesh/topology", data=t)
            top.attrs["celltype"] = np.bytes_("tetrahedron")
            top.attrs["partition"] = np.array([0], np.uint64)
            f.create_dataset("/mesh/cell_indices", data=np.arange(len(t), dtype=np.uint64))
            for name, ents, vals, celltype in (("mf3", t, mesh.regions, "tetrahedron"),
                                               ("mf2", facets.astype(np.uint64), fvals, "triangle")):
                f.create_dataset(f"/{name}/coordinates", data=mesh.vertices.astype(np.float64))
                tp = f.create_dataset(f"/{name}/topology", data=ents)
                tp.attrs["celltype"] = np.bytes_(celltype)
                tp.attrs["partition"] = np.array([0], np.uint64)
                f.create_dataset(f"/{name}/values", data=np.asarray(vals).astype(np.uint64))
    return [path]
