"""Time ``cellmesh mesh`` on the bundled spine (what ``make demo`` runs) and on smaller spines.

Prints per run: voxels, surface faces in and out, tets, the time of each step of the job and the
total. The issue's bar: the full demo's ``cellmesh mesh`` step under 2 minutes on 2 cores.
Run: ``.venv/bin/python bench/bench_mesh_job.py [--quick]`` (``--quick``: the small spine only).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import cellmesh
from cellmesh import datasets

CASES = {"demo spine (8 nm)": dict(voxel_size=8.0), "small spine (12 nm, 0.8x)": dict(voxel_size=12.0, size=0.8)}


def run(name: str, kw: dict, tmp: Path) -> None:
    vol = datasets.spine(**kw)
    npy = vol.save(tmp / f"{len(list(tmp.iterdir()))}.npy")
    cfg = {"input": {"unit": "nm"}, "output": {"unit": "um"},
           "labels": {"voxel_size": list(vol.voxel_size), "surfaces": vol.names, "markers": vol.markers}}
    t = time.perf_counter()
    job = cellmesh.mesh_job(npy, tmp / f"out-{npy.stem}", config=cfg)
    total = time.perf_counter() - t
    s = job.summary()
    faces = ", ".join(f"{x['name']} {x['before']['n_faces']}→{x['after']['n_faces']}" for x in s["surfaces"])
    steps = ", ".join(f"{k} {v:.1f}" for k, v in job.seconds.items())
    print(f"{name:28s} {vol.labels.size:>9,} voxels; faces {faces}; {s['tet']['n_tets']:,} tets; "
          f"PSD {s['tet']['boundaries']['3']['n_faces']} triangles; {total:.1f} s ({steps})", flush=True)


def main() -> int:
    quick = "--quick" in sys.argv[1:]
    with tempfile.TemporaryDirectory() as d:
        for name, kw in CASES.items():
            if quick and "demo" in name:
                continue
            run(name, kw, Path(d))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
