"""Benchmark: read a ~1M-face binary PLY and compute the full `info` report.

cellmesh (native PLY reader + the Rust report, which also finds self-intersections) against the
baseline of trimesh loading the same file plus the same metrics in numpy/scipy (exact weld, edge
table, boundary/non-manifold edges, vertex-connected components, Euler characteristic, area,
volume, angle statistics, radius ratios, edge lengths; numpy has no self-intersection test, so the
baseline does less work). Each measurement runs in a fresh subprocess so that peak memory (max RSS)
is per side; the timed region is read + report only. Prints medians of 5 and the ratio.

    python bench/bench_info.py [--faces 1000000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def make_mesh(path: Path, n_faces: int) -> None:
    import numpy as np

    import cellmesh

    # a torus grid with 2·a·b faces, jittered so that angles are not all equal
    b = int(round((n_faces / 2 / 2) ** 0.5))
    a = int(round(n_faces / 2 / b))
    m = cellmesh.datasets.torus(2.0, 0.6, a, b)
    rng = np.random.default_rng(0)
    v = m.vertices + rng.normal(scale=0.1 * 0.6 * 2 * np.pi / b, size=m.vertices.shape)
    markers = (np.arange(m.n_faces) % 7 == 0).astype(np.int32) * 11
    cellmesh.write(cellmesh.SurfaceMesh(v, m.faces, markers, {11: "PSD"}), path)


def work_cellmesh(path: str) -> dict:
    import cellmesh

    t = time.perf_counter()
    mesh = cellmesh.read(path)
    i = cellmesh.info(mesh)
    dt = time.perf_counter() - t
    return {"seconds": dt, "n_faces": i.n_faces, "euler": i.euler_characteristic,
            "angle_min": i.angle_min_deg, "self_intersecting": i.n_self_intersecting_faces}


def work_baseline(path: str) -> dict:
    import numpy as np
    import scipy.sparse as sp
    import trimesh
    from scipy.sparse.csgraph import connected_components

    t = time.perf_counter()
    tm = trimesh.load(path, process=False, force="mesh")
    v = np.asarray(tm.vertices, dtype=np.float64)
    f = np.asarray(tm.faces, dtype=np.int64)
    uniq, inv = np.unique(v, axis=0, return_inverse=True)
    f = inv.ravel()[f]
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    n_boundary = int((counts == 1).sum())
    n_nonmanifold = int((counts > 2).sum())
    g = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(len(uniq), len(uniq)))
    n_comp, _ = connected_components(g, directed=False)
    euler = len(uniq) - len(edges) + len(f)
    p = uniq[f]
    e0, e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]
    l0, l1, l2 = (np.linalg.norm(x, axis=1) for x in (e0, e1, e2))
    cr = np.cross(e0, -e2)
    area2 = np.linalg.norm(cr, axis=1)
    area = area2.sum() / 2
    volume = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6
    a0 = np.arctan2(area2, np.einsum("ij,ij->i", e0, -e2))
    a1 = np.arctan2(area2, np.einsum("ij,ij->i", e1, -e0))
    ang = np.degrees(np.stack([a0, a1, np.pi - a0 - a1], axis=1))
    hist, _ = np.histogram(ang, bins=18, range=(0, 180))
    rr = 4 * area2**2 / ((l0 + l1 + l2) * l0 * l1 * l2)
    el = np.linalg.norm(uniq[edges[:, 0]] - uniq[edges[:, 1]], axis=1)
    summary = (ang.min(), ang.max(), ang.std(), rr.min(), rr.mean(), el.min(), el.mean(), el.max(),
               n_boundary, n_nonmanifold, n_comp, euler, area, volume, hist.sum())
    dt = time.perf_counter() - t
    return {"seconds": dt, "n_faces": len(f), "euler": euler, "angle_min": float(ang.min()), "_": len(summary)}


def worker(kind: str, path: str) -> None:
    out = (work_cellmesh if kind == "cellmesh" else work_baseline)(path)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--worker", nargs=2, metavar=("KIND", "PATH"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(*args.worker)
        return
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench_1M.ply"
        make_mesh(path, args.faces)
        runs: dict[str, list[dict]] = {"cellmesh": [], "baseline": []}
        for _ in range(args.repeats):
            for kind in runs:  # alternate so drift hits both sides alike
                r = subprocess.run([sys.executable, __file__, "--worker", kind, str(path)],
                                   capture_output=True, text=True, check=True)
                runs[kind].append(json.loads(r.stdout.strip().splitlines()[-1]))
        c, b = runs["cellmesh"], runs["baseline"]
        assert c[0]["n_faces"] == b[0]["n_faces"], "both sides must read the same mesh"
        assert c[0]["euler"] == b[0]["euler"], (c[0]["euler"], b[0]["euler"])
        mc = statistics.median(r["seconds"] for r in c)
        mb = statistics.median(r["seconds"] for r in b)
        print(f"mesh: {c[0]['n_faces']} faces, binary PLY ({path.stat().st_size / 2**20:.0f} MiB)")
        print(f"{'':24s}{'median s':>10s}{'runs':>40s}{'peak RSS MiB':>14s}")
        for name, rs, med in (("cellmesh read+info", c, mc), ("trimesh+numpy", b, mb)):
            print(f"{name:24s}{med:10.3f}{' '.join(f'{r['seconds']:.3f}' for r in rs):>40s}"
                  f"{max(r['peak_rss_mb'] for r in rs):14.0f}")
        print(f"speed-up: {mb / mc:.1f}x (cellmesh also finds self-intersections: "
              f"{c[0]['self_intersecting']} faces)")


if __name__ == "__main__":
    main()
