"""``make demo``: run the main job that exists on a mesh the project makes itself.

The main job so far: ``cellmesh condition`` (repair → remesh → verify) turns a noisy marching-cubes
sphere with a PSD cap (a stand-in for a raw segmentation mesh: staircases, floating voxel islands and a
tunnel through the shell) into a simulation-ready surface; ``cellmesh info`` reports before and after, and
``cellmesh convert`` shows the markers travelling through the formats. Later stages (tetrahedral meshes,
exports, the report) join as they land.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from . import datasets, info, write
from .mesh import SurfaceMesh
from .cli import main as cli_main


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cellmesh.demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="demo-output", help="output folder (default: %(default)s)")
    args = p.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)

    raw = datasets.noisy_sphere(radius=1.0, voxel_size=0.08, noise=0.02, seed=0)
    # a "PSD" cap on top, so that the outputs show markers travelling through every format
    cap = raw.vertices[raw.faces].mean(axis=1)[:, 2] > 0.75
    raw = SurfaceMesh(raw.vertices, raw.faces, np.where(cap, 11, 0), {11: "PSD"})
    raw_path = out / "noisy_sphere.ply"
    write(raw, raw_path)
    print(f"== made a noisy marching-cubes sphere with a PSD cap (marker 11): {raw_path}\n")

    print("$ cellmesh info", raw_path.name)
    cli_main(["info", str(raw_path)])
    json_path = out / "noisy_sphere.info.json"
    json_path.write_text(json.dumps(info(raw).to_dict(), indent=1, allow_nan=False))

    conditioned = out / "noisy_sphere.conditioned.ply"
    report_path = out / "noisy_sphere.condition.json"
    print(f"\n$ cellmesh condition {raw_path.name} {conditioned.name} --report {report_path.name}")
    rc = cli_main(["condition", str(raw_path), str(conditioned), "--report", str(report_path)])
    if rc:
        return rc
    print(f"\n$ cellmesh info {conditioned.name}")
    cli_main(["info", str(conditioned)])

    conv = []
    for ext in ("obj", "off", "stl", "vtu"):
        target = out / f"noisy_sphere.conditioned.{ext}"
        print(f"\n$ cellmesh convert {conditioned.name} {target.name}")
        rc = cli_main(["convert", str(conditioned), str(target)])
        if rc:
            return rc
        conv.append(target)
    print(f"\n$ cellmesh info {conv[0].name}   # the markers survived the conversion")
    cli_main(["info", str(conv[0])])
    print("\n== outputs")
    for p_ in [raw_path, json_path, conditioned, report_path, *conv]:
        print(f"   {p_}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
