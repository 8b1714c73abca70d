"""Benchmark: BlendGAMer's recipe (`condition --recipe gamer`) and smoothing throughput.

1. The recipe on ../shared/data/gamer-derived/2jho_molsurf.off (43k vertices), median of N runs,
   against PyGAMer's time for the same recipe on the same file measured on this kind of 2-core
   machine: 130 s. (PyGAMer cannot be installed from the package index here — sdist only, its
   build downloads sources — so that measured figure is the baseline; the target is ≥ 50×.)
2. Smoothing throughput on a ~1M-face mesh: vertex updates per second per iteration
   (target ≥ 2M/s), median of N runs of 5 iterations without flips, and with flips.

    python bench/bench_gamer_recipe.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import cellmesh

PYGAMER_SECONDS = 130.0
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def timed(fn, repeats):
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), ts, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    path = SHARED / "gamer-derived" / "2jho_molsurf.off"
    if path.exists():
        mesh = cellmesh.read(path)
        med, ts, (out, report) = timed(lambda: cellmesh.condition(mesh, recipe="gamer"), args.repeats)
        i0, i1 = cellmesh.info(mesh), cellmesh.info(out)
        print(f"recipe gamer on {path.name}: {mesh.n_vertices} → {out.n_vertices} vertices")
        print(f"  median {med:.2f} s over {args.repeats} runs ({', '.join(f'{t:.2f}' for t in ts)})")
        print(f"  PyGAMer 130 s (measured baseline) → speed-up {PYGAMER_SECONDS / med:.0f}x (target ≥ 50x)")
        for s in report.steps:
            print(f"    {s.operation:15s} {s.seconds:6.2f} s")
        print(f"  angles min {i0.angle_min_deg:.1f}° → {i1.angle_min_deg:.1f}°, std {i0.angle_std_deg:.1f}° → "
              f"{i1.angle_std_deg:.1f}°, Betti {i0.betti} → {i1.betti}, self-intersecting faces "
              f"{i1.n_self_intersecting_faces}, volume change {100 * (i1.volume - i0.volume) / i0.volume:+.2f}%")
    else:
        print(f"{path} is absent: recipe benchmark skipped")

    m = cellmesh.datasets.torus(2.0, 0.6, 1000, 500)
    rng = np.random.default_rng(0)
    m = cellmesh.SurfaceMesh(m.vertices + rng.normal(scale=0.05 * 0.6 * 2 * np.pi / 500, size=m.vertices.shape), m.faces)
    iters = 5
    for flips in (False, True):
        med, ts, _ = timed(lambda: cellmesh.smooth(m, iterations=iters, flips=flips), max(1, args.repeats // 2))
        rate = m.n_vertices * iters / med
        print(f"smooth {iters} iterations on {m.n_faces} faces (flips={flips}): median {med:.2f} s → "
              f"{rate / 1e6:.2f}M vertex updates/s (target ≥ 2M/s)")


if __name__ == "__main__":
    main()
