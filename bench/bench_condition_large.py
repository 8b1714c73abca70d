"""Benchmark: the default `condition` pipeline on a large (≈1M-face) raw segmentation mesh: wall time
and peak memory, in a fresh process so the peak is the pipeline's own, with the time of every stage and
of the phases of repair and remesh (their reports' ``seconds``) and the CPU time (the machine may be
shared: CPU time / 2 bounds the wall time on 2 idle cores from below). Target: under 60 s on 2 cores
and under 2 GB peak resident memory.

Inputs (``--input``):
- ``golgi`` (default): the marching-cubes surface (scikit-image, level 0.5, unsmoothed) of label 2 of
  ../shared/data/pycurv/golgi_filled.mrc.tar.gz, a FIB-SEM Golgi segmentation: 1,051,054 faces, 43
  pieces, non-manifold edges and duplicate faces as marching cubes leaves them. Skipped with a message
  when ../shared is absent.
- ``noisy``: a synthetic worst case, the marching-cubes surface of a voxelised ball whose boundary
  voxels flip with probability 0.25 (cellmesh.datasets.noisy_sphere) at a voxel size that gives about
  --faces faces: every flipped voxel makes a dent or a voxel-sized handle (genus ≈ faces / 85).

    python bench/bench_condition_large.py [--input golgi|noisy] [--faces 1000000] [--repeat 1] [--save DIR]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

GOLGI = Path(__file__).resolve().parents[2] / "shared" / "data" / "pycurv" / "golgi_filled.mrc.tar.gz"

CHILD = r"""
import json, resource, sys, time
import cellmesh
from cellmesh import datasets
source, arg = sys.argv[1], sys.argv[2]
save = sys.argv[3] if len(sys.argv) > 3 else ""
if source == "noisy":
    m = datasets.noisy_sphere(1.0, voxel_size=float(arg), noise=0.25, seed=1)
else:
    m = cellmesh.read(arg)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
r0 = resource.getrusage(resource.RUSAGE_SELF)
t = time.perf_counter()
out, report = cellmesh.condition(m, strict=False)
dt = time.perf_counter() - t
r1 = resource.getrusage(resource.RUSAGE_SELF)
cpu = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
if save:
    cellmesh.write(report.repaired, save + "/repaired.ply")
    cellmesh.write(out, save + "/out.ply")
phases = lambda r: {k: round(v, 2) for k, v in (getattr(r, "seconds", None) or {}).items()}
print(json.dumps({"faces_in": int(m.n_faces), "faces_out": int(out.n_faces), "seconds": dt, "cpu_seconds": cpu,
                  "peak_rss_mb": r1.ru_maxrss / 1024, "rss_before_mb": base / 1024,
                  "ok": report.verification.ok,
                  "failed": [str(c) for c in report.verification.failed if c.required],
                  "steps": {k: round(v, 3) for k, v in report.seconds.items()},
                  "repair_steps": phases(report.repair), "remesh_phases": phases(report.remesh)}))
"""


def golgi_surface(tmp: str) -> str:
    """Write the marching-cubes surface of the Golgi label (2) to a PLY file in `tmp` (in this
    process, so the volume's memory is not the benchmarked process's); returns its path."""
    import mrcfile
    import numpy as np
    from skimage.measure import marching_cubes

    import cellmesh

    with tarfile.open(GOLGI) as tar:
        member = next(x for x in tar.getmembers() if x.name.endswith(".mrc"))
        tar.extract(member, tmp, filter="data")
    with mrcfile.open(f"{tmp}/{member.name}", permissive=True) as mrc:
        volume = np.pad(np.asarray(mrc.data) == 2, 1).astype(np.float32)
    verts, faces, _n, _v = marching_cubes(volume, level=0.5)
    del volume
    path = f"{tmp}/golgi_label2_mc.ply"
    # marching_cubes orients normals toward increasing values (inward here): flip to outward
    cellmesh.write(cellmesh.SurfaceMesh(verts, faces[:, ::-1]), path)
    return path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--input", choices=["golgi", "noisy"], default="golgi")
    ap.add_argument("--faces", type=int, default=1_000_000, help="faces of the noisy input")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--save", default="", help="directory to write repaired.ply and out.ply into (for the judge)")
    a = ap.parse_args(argv)
    if a.save:
        a.save = str(Path(a.save).resolve())
        Path(a.save).mkdir(parents=True, exist_ok=True)
    tmp = tempfile.TemporaryDirectory()
    if a.input == "golgi":
        if not GOLGI.exists():
            print(f"skipped: {GOLGI} is absent (the bench needs ../shared/data)")
            return
        arg = golgi_surface(tmp.name)
    else:
        # marching cubes of a ball of radius 1 gives about 6.0 · 4πr²/voxel² faces (measured)
        arg = str((6.0 * 4 * 3.14159 / a.faces) ** 0.5)
    runs = []
    for _ in range(a.repeat):
        p = subprocess.run([sys.executable, "-c", CHILD, a.input, arg, a.save], capture_output=True, text=True)
        if p.returncode:
            print(p.stderr[-2000:])
            raise SystemExit(1)
        runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
        print(json.dumps(runs[-1]))
    med = statistics.median(r["seconds"] for r in runs)
    cpu = statistics.median(r["cpu_seconds"] for r in runs)
    peak = max(r["peak_rss_mb"] for r in runs)
    print(f"condition on {runs[0]['faces_in']} faces → {runs[0]['faces_out']}: median {med:.1f} s "
          f"(target < 60 s; CPU {cpu:.1f} s, i.e. ≥ {cpu / 2:.1f} s on 2 idle cores), "
          f"peak RSS {peak:.0f} MB including the input (target < 2048 MB), "
          f"verification {'passed' if all(r['ok'] for r in runs) else 'FAILED: ' + '; '.join(runs[0]['failed'])}")
    for stage, secs in runs[0]["steps"].items():
        inner = runs[0]["repair_steps"] if stage == "repair" else runs[0]["remesh_phases"] if stage == "remesh" else {}
        detail = ", ".join(f"{k} {v:.1f}" for k, v in inner.items() if v >= 0.05)
        print(f"  {stage:8s} {secs:7.1f} s" + (f"  ({detail})" if detail else ""))


if __name__ == "__main__":
    main()
