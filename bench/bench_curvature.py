"""Benchmark and acceptance sweep of curvature estimation.

1. Speed: a jittered torus of ``--vertices`` (default 1M) vertices; cellmesh's MDSB and jets
   (degree 2, 2 rings), wall-clock and process CPU seconds (median of ``--repeats``), against a
   vectorized numpy/scipy MDSB (cotangent Laplacian as a sparse matrix, mixed areas, angle
   defect; mean and Gaussian curvature only, no principal directions) in the same run, with the
   largest difference of the mean curvature as a check. The machine is shared: the load average
   is printed beside every figure (CPU seconds / threads is what an idle machine would take).
2. Sweep (``--sweep``): every native-format surface mesh of ``../shared/data`` (MANIFEST.tsv) up to
   ``--max-vertices``, conditioned with ``cellmesh.condition``; on each conditioned surface that is
   closed, both methods must give finite fields, and MDSB's ``sum(K·A)`` must equal ``2πχ`` to 1e-6.

    python bench/bench_curvature.py [--vertices 1000000] [--repeats 3] [--sweep] [--max-vertices 40000]
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def jittered_torus(n_vertices: int):
    import cellmesh

    n_minor = int(round((n_vertices / 3) ** 0.5))
    n_major = int(round(n_vertices / n_minor))
    m = cellmesh.datasets.torus(2.0, 0.6, n_major, n_minor)
    h = 2 * np.pi * 0.6 / n_minor
    v = m.vertices + np.random.default_rng(0).normal(scale=0.05 * h, size=m.vertices.shape)
    return cellmesh.SurfaceMesh(v, m.faces)


def numpy_mdsb(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean (against the angle-weighted normal) and Gaussian curvature, MDSB, numpy + scipy."""
    import scipy.sparse as sp

    f = f.astype(np.int64)
    n = len(v)
    p = [v[f[:, i]] for i in range(3)]
    e = [p[(i + 2) % 3] - p[(i + 1) % 3] for i in range(3)]  # edge opposite corner i
    cr = np.cross(p[1] - p[0], p[2] - p[0])
    twice = np.linalg.norm(cr, axis=1)
    cot, ang, l2 = [], [], []
    for i in range(3):
        a, b = p[(i + 1) % 3] - p[i], p[(i + 2) % 3] - p[i]
        d = np.einsum("ij,ij->i", a, b)
        cot.append(d / twice)
        ang.append(np.arctan2(twice, d))
        l2.append(np.einsum("ij,ij->i", e[i], e[i]))
    area = twice / 2
    obtuse = np.stack([c < 0 for c in cot], axis=1)
    mixed = np.zeros((len(f), 3))
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        vor = (l2[j] * cot[j] + l2[k] * cot[k]) / 8
        mixed[:, i] = np.where(~obtuse.any(axis=1), vor, np.where(obtuse[:, i], area / 2, area / 4))
    A = np.bincount(f.ravel(), weights=mixed.ravel(), minlength=n)
    theta = np.bincount(f.ravel(), weights=np.stack(ang, axis=1).ravel(), minlength=n)
    rows, cols, w = [], [], []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        rows += [f[:, j], f[:, k]]
        cols += [f[:, k], f[:, j]]
        w += [cot[i], cot[i]]
    W = sp.csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    L = sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W
    lap = L @ v
    unit = cr / twice[:, None]
    nrm = np.zeros((n, 3))
    for i in range(3):
        np.add.at(nrm, f[:, i], unit * ang[i][:, None])
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    H = np.einsum("ij,ij->i", lap, nrm) / (4 * A)
    K = (2 * np.pi - theta) / A
    return H, K


def timed(fn, repeats: int):
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), cpu_seconds()
        out = fn()
        walls.append(time.perf_counter() - t)
        cpus.append(cpu_seconds() - c)
    return statistics.median(walls), statistics.median(cpus), out


def speed(n_vertices: int, repeats: int) -> None:
    import cellmesh

    mesh = jittered_torus(n_vertices)
    threads = os.environ.get("RAYON_NUM_THREADS", str(os.cpu_count()))
    print(f"torus: {mesh.n_vertices} vertices, {mesh.n_faces} faces; {threads} threads, "
          f"{os.cpu_count()} CPUs; load average {load()}")
    w_np, c_np, (H_np, K_np) = timed(lambda: numpy_mdsb(mesh.vertices, mesh.faces), max(1, repeats - 1))
    print(f"  numpy/scipy MDSB (H, K only): wall {w_np:.2f} s, CPU {c_np:.2f} s   [load {load()}]")
    for method in ("mdsb", "jets"):
        w, c, res = timed(lambda: cellmesh.curvature(mesh, method=method, degree=2, rings=2), repeats)
        line = (f"  cellmesh {method:4s}: wall {w:.2f} s, CPU {c:.2f} s (CPU/threads {c / int(threads):.2f} s)"
                f"   [load {load()}]")
        if method == "mdsb":
            dH = np.abs(res.mean - H_np).max()
            dK = np.abs(res.gaussian - K_np).max() / np.abs(K_np).max()
            line += f"; vs numpy: {w_np / w:.1f}x faster, max |ΔH| {dH:.1e}, max |ΔK|/max|K| {dK:.1e}"
        print(line)


def sweep(max_vertices: int) -> int:
    import cellmesh

    manifest = SHARED / "MANIFEST.tsv"
    if not manifest.exists():
        print(f"{SHARED} is absent: sweep skipped")
        return 0
    rows = [r for r in csv.DictReader(manifest.open(), delimiter="\t")
            if r["format"] in {"obj", "off", "ply", "stl"} and r["category"] != "sidecar"
            and r["vertices"].isdigit() and int(r["vertices"]) <= max_vertices]
    rows.sort(key=lambda r: int(r["vertices"]))
    print(f"\nsweep: {len(rows)} meshes of <= {max_vertices} vertices from {SHARED}")
    print(f"{'mesh':58s} {'V':>7s} {'chi':>4s} {'cond s':>7s} {'|ΣKA-2πχ|':>10s} {'finite':>6s} "
          f"{'H p5..p95 (mdsb)':>22s} {'mdsb-jets med':>13s}")
    failures = 0
    n_checked = 0
    for r in rows:
        name = r["local_path"]
        try:
            mesh = cellmesh.read(SHARED / name)
            t = time.perf_counter()
            surface, _ = cellmesh.condition(mesh)
            tc = time.perf_counter() - t
        except cellmesh.CellmeshError as e:
            print(f"{name:58s} not conditioned: {str(e).splitlines()[0][:70]}")
            continue
        info = cellmesh.info(surface, self_intersections=False)
        if not info.is_closed_oriented_manifold:
            print(f"{name:58s} conditioned surface is not closed: skipped")
            continue
        n_checked += 1
        a = cellmesh.curvature(surface, method="mdsb")
        b = cellmesh.curvature(surface, method="jets")
        finite = all(np.isfinite(x).all() for c in (a, b) for x in (c.k1, c.k2, c.mean, c.gaussian, c.dir1, c.dir2))
        gb = abs(float(np.sum(a.gaussian * a.area)) - 2 * np.pi * info.euler_characteristic)
        ok = finite and gb < 1e-6
        failures += not ok
        p5, p95 = np.percentile(a.mean, [5, 95])
        print(f"{name:58s} {surface.n_vertices:7d} {info.euler_characteristic:4d} {tc:7.1f} {gb:10.1e} "
              f"{str(finite):>6s} {p5:10.3g}..{p95:<10.3g} {np.median(a.mean - b.mean):13.3g}"
              + ("" if ok else "   FAIL"))
    print(f"{n_checked} closed conditioned meshes checked, {failures} failed")
    return 1 if failures else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vertices", type=int, default=1_000_000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sweep", action="store_true", help="also run the real-mesh acceptance sweep")
    p.add_argument("--no-speed", action="store_true", help="skip the speed part")
    p.add_argument("--max-vertices", type=int, default=40_000, help="largest input of the sweep")
    a = p.parse_args(argv)
    if not a.no_speed:
        speed(a.vertices, a.repeats)
    return sweep(a.max_vertices) if a.sweep else 0


if __name__ == "__main__":
    sys.exit(main())
