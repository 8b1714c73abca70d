"""Benchmark: cellmesh.remesh against pymeshlab's meshing_isotropic_explicit_remeshing, same inputs,
same target edge length, in the same run.

For each input the target edge length is the input's mean edge length (cellmesh's default), given to
both. pymeshlab runs its defaults otherwise (10 iterations, feature angle 30°, surface-distance check at
1% of the diagonal, reprojection), and cellmesh its own (deviation bounded by 0.5% of the diagonal).
With --tolerance-pct P both get the same distance bound: cellmesh's tolerance and pymeshlab's
maxsurfdist are P% of the diagonal. Prints wall times (median of --repeat runs), the speed ratio,
both results' minimum angle and angle standard deviation, measured the same way (cellmesh.info),
and both results' Hausdorff distance to the input (cellmesh.hausdorff_distance, % of the diagonal).

    python bench/bench_remesh.py [--repeat 3] [--only SUBSTRING] [--tolerance-pct P]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import cellmesh
from cellmesh.algorithms import bounding_box_diagonal

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
MESHES = [
    "rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl",
    "mcellteam_gamer-v1/1CID_molecular_surface.off",
    "mcellteam_gamer-v1/complex_myocardial_surface.off",
    "rangamani_spatial_mito_model/mito5_IMM_OMM.obj",
    "rangamani_spatial_mito_model/mito11_IMM_OMM.obj",
    "libigl-tutorial-data/fertility.off",
    "libigl-tutorial-data/3holes.off",
    "mcellteam_mesh_tools/a001_axon_healed.obj",
    "gamer-derived/2jho_molsurf.off",
]


def mean_edge_length(m: cellmesh.SurfaceMesh) -> float:
    f = m.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    return float(np.linalg.norm(m.vertices[e[:, 0]] - m.vertices[e[:, 1]], axis=1).mean())


def run_pymeshlab(m: cellmesh.SurfaceMesh, target: float,
                  maxsurfdist_pct: float | None = None) -> tuple[float, cellmesh.SurfaceMesh]:
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=m.vertices, face_matrix=m.faces.astype(np.int32)))
    kw = {} if maxsurfdist_pct is None else {"maxsurfdist": pymeshlab.PercentageValue(maxsurfdist_pct)}
    t = time.perf_counter()
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(target), **kw)
    dt = time.perf_counter() - t
    c = ms.current_mesh()
    return dt, cellmesh.SurfaceMesh(c.vertex_matrix(), c.face_matrix())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", default="")
    ap.add_argument("--tolerance-pct", type=float, default=None,
                    help="the same distance bound for both, in %% of the diagonal (default: each tool's own)")
    a = ap.parse_args(argv)
    print(f"{'mesh':30s} {'faces':>7s} {'L':>9s} | {'cellmesh s':>10s} {'min°':>5s} {'std°':>5s} {'haus%':>6s} | "
          f"{'pymeshlab s':>11s} {'min°':>5s} {'std°':>5s} {'haus%':>6s} | {'speed-up':>8s}")
    ratios, faster, angle_ok = [], 0, 0
    for rel in MESHES:
        if a.only not in rel or not (DATA / rel).exists():
            continue
        m, _ = cellmesh.orient(cellmesh.read(DATA / rel))
        target = mean_edge_length(m)
        diag = bounding_box_diagonal(m)
        tolerance = None if a.tolerance_pct is None else a.tolerance_pct / 100 * diag
        ours, theirs = [], []
        for _ in range(a.repeat):
            t = time.perf_counter()
            out, _rep = cellmesh.remesh(m, target_edge_length=target, tolerance=tolerance)
            ours.append(time.perf_counter() - t)
            dt, pm = run_pymeshlab(m, target, a.tolerance_pct)
            theirs.append(dt)
        io, ip = cellmesh.info(out, self_intersections=False), cellmesh.info(pm, self_intersections=False)
        ho, hp = (100 * max(cellmesh.hausdorff_distance(m, x)) / diag for x in (out, pm))
        t0, t1 = statistics.median(ours), statistics.median(theirs)
        ratios.append(t1 / t0)
        faster += t0 < t1
        angle_ok += io.angle_min_deg >= ip.angle_min_deg
        print(f"{Path(rel).stem[:30]:30s} {m.n_faces:7d} {target:9.4g} | {t0:10.3f} {io.angle_min_deg:5.1f} "
              f"{io.angle_std_deg:5.2f} {ho:6.3f} | {t1:11.3f} {ip.angle_min_deg:5.1f} {ip.angle_std_deg:5.2f} "
              f"{hp:6.3f} | {t1 / t0:7.2f}x")
    if ratios:
        print(f"median speed-up over pymeshlab: {statistics.median(ratios):.2f}x (medians of {a.repeat} runs each)")
        print(f"cellmesh faster on {faster} of {len(ratios)} inputs; minimum angle at least pymeshlab's on "
              f"{angle_ok} of {len(ratios)}")


if __name__ == "__main__":
    main()
