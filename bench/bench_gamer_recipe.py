"""Benchmark: BlendGAMer's recipe (`condition --recipe gamer`) and smoothing throughput.

1. The recipe on ../shared/data/gamer-derived/2jho_molsurf.off (43k vertices), median of N runs,
   against PyGAMer's time for the same recipe on the same file measured on this kind of 2-core
   machine: 130 s. (PyGAMer cannot be installed from the package index here — sdist only, its
   build downloads sources — so that measured figure is the baseline; the target is ≥ 50×.)
2. Smoothing throughput on a ~1M-face mesh: vertex updates per second per iteration
   (target ≥ 2M/s), medians of N/2 runs of 5 and of 10 iterations (smooth's default), without
   flips and with flips, and the rate of iterations 6-10 alone (the difference of the two). Beside the
   wall-clock rate it prints the rate per second of process CPU time and, on Linux, the rate the
   busiest thread's CPU time allows (the wall time cannot be shorter than that thread's CPU
   time, so this bounds the wall rate of an otherwise idle machine; on a machine shared with
   other jobs the wall rate itself says little).

    python bench/bench_gamer_recipe.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import resource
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


def thread_cpu() -> dict[str, float]:
    """CPU seconds of every thread of this process (Linux); empty elsewhere."""
    out = {}
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return out
    for t in tasks:
        try:
            with open(f"/proc/self/task/{t}/schedstat") as f:
                out[t] = int(f.read().split()[0]) / 1e9
        except (OSError, ValueError, IndexError):
            pass
    return out


def timed_cpu(fn, repeats):
    """Medians of wall time, process CPU time and the busiest thread's CPU time over `repeats` runs."""
    def cpu():
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime
    walls, cpus, busiest = [], [], []
    for _ in range(repeats):
        t0, c0, th0 = time.perf_counter(), cpu(), thread_cpu()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(cpu() - c0)
        th1 = thread_cpu()
        if th1:
            busiest.append(max(v - th0.get(k, 0.0) for k, v in th1.items()))
    med = statistics.median
    return med(walls), walls, med(cpus), (med(busiest) if busiest else None)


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
    # 5 iterations, and cellmesh.smooth's default of 10; the difference of the two runs is the
    # cost of 5 iterations without the one-time set-up (incidences, frames, neighbourhoods,
    # halfedge mesh), i.e. the rate of the smoothing iterations themselves
    for flips in (False, True):
        walls = {}
        for iters in (5, 10):
            updates = m.n_vertices * iters
            med, ts, cpu, busiest = timed_cpu(lambda: cellmesh.smooth(m, iterations=iters, flips=flips),
                                              max(1, args.repeats // 2))
            walls[iters] = med
            print(f"smooth {iters} iterations on {m.n_faces} faces (flips={flips}): median {med:.2f} s → "
                  f"{updates / med / 1e6:.2f}M vertex updates/s (target ≥ 2M/s)")
            line = f"  process CPU median {cpu:.2f} s → {updates / cpu / 1e6:.2f}M updates per CPU-second"
            if busiest is not None:
                line += (f"; busiest thread {busiest:.2f} s CPU → at most {updates / busiest / 1e6:.2f}M/s "
                         f"wall on an otherwise idle machine")
            print(line)
        extra = walls[10] - walls[5]
        if extra > 0:
            print(f"  iterations 6-10 alone (10-iteration run minus 5-iteration run, flips={flips}): {extra:.2f} s → "
                  f"{m.n_vertices * 5 / extra / 1e6:.2f}M vertex updates/s; set-up and first 5 iterations {walls[5]:.2f} s")

if __name__ == "__main__":
    main()
