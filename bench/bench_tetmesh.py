"""cellmesh.tetmesh vs TetGen with GAMer's default switches, on the issue's acceptance inputs.

Both runs use the same surfaces, region points and facet markers (cellmesh's); the baseline calls
TetGen with GAMer's usual switches ``pq1.3/10O8/7AYC`` (radius-edge 1.3, dihedral 10°, TetGen's
own flip/smooth optimization level 8/7, region attributes, surface kept) and nothing after it;
cellmesh uses its defaults (``pAq1.4/10YQ``, then its sliver removal). Printed per input: TetGen
success, min dihedral, % of tets with radius ratio 3r/R > 1/3, tets, the largest relative error of
region volumes vs the surfaces' enclosed volumes and of facet-tag areas vs surface-marker areas,
and the time. Run: ``.venv/bin/python bench/bench_tetmesh.py [--quick] [--condition | --gamer]``
(``--quick`` skips mito11; ``--condition`` conditions every surface with ``cellmesh.condition`` first,
``--gamer`` with ``cellmesh.condition(recipe="gamer")``; a surface whose conditioning fails is
used as it is, saying so).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import cellmesh

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
GAMER_SWITCHES = "pq1.3/10O8/7AYC"

CASES = {
    "mushroom PM+SA": (["rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl",
                        "rangamani_StochasticSpineSimulations/mushroom_SA_idealized.stl"], None),
    "mito5 IMM/OMM": (["rangamani_spatial_mito_model/mito5_IMM_OMM.obj"], "rangamani_spatial_mito_model/mito5_IMM_OMM.regions.json"),
    "mito11 IMM/OMM": (["rangamani_spatial_mito_model/mito11_IMM_OMM.obj"], "rangamani_spatial_mito_model/mito11_IMM_OMM.regions.json"),
    "fertility": (["libigl-tutorial-data/fertility.off"], None),
    "3holes": (["libigl-tutorial-data/3holes.off"], None),
}


def row(label, rep, seconds):
    return (f"  {label:<22} ok  min dihedral {rep.min_dihedral_deg:6.2f}°  rr>1/3 {100 * rep.fraction_radius_ratio_above_third:7.3f}%  "
            f"tets {rep.n_tets:7d}  vol err {rep.max_relative_volume_error:.1e}  area err {rep.max_relative_area_error:.1e}  "
            f"{seconds:6.1f} s")


def main() -> int:
    quick = "--quick" in sys.argv
    if not DATA.exists():
        print(f"{DATA} is absent: nothing to benchmark")
        return 0
    summary = {}
    for name, (files, groups) in CASES.items():
        if quick and name.startswith("mito11"):
            continue
        surfaces = [cellmesh.read(DATA / f) for f in files]
        if groups:
            surfaces[0] = cellmesh.apply_face_groups(surfaces[0], json.loads((DATA / groups).read_text()))
        how = {} if "--condition" in sys.argv else {"recipe": "gamer"} if "--gamer" in sys.argv else None
        if how is not None:
            for i, s in enumerate(surfaces):
                t = time.perf_counter()
                try:
                    surfaces[i] = cellmesh.condition(s, **how)[0]
                    print(f"  conditioned {files[i]} in {time.perf_counter() - t:.1f} s: {s.n_faces} -> {surfaces[i].n_faces} faces")
                except Exception as e:  # report and go on with the input as it is
                    print(f"  conditioning {files[i]} failed ({type(e).__name__}: {e}); using it as it is")
        print(f"{name}: {sum(s.n_faces for s in surfaces)} input triangles")
        res = {}
        for label, kw in (("TetGen (GAMer switches)", {"switches": GAMER_SWITCHES, "optimize": False}),
                          ("cellmesh.tetmesh", {})):
            t = time.perf_counter()
            try:
                mesh, rep = cellmesh.tetmesh(surfaces, **kw)
            except cellmesh.CellmeshError as e:
                print(f"  {label:<22} FAILED: {e}")
                continue
            dt = time.perf_counter() - t
            print(row(label, rep, dt))
            res[label] = (rep, dt)
        if len(res) == 2:
            (b, tb), (c, tc) = res.values()
            print(f"  ratio cellmesh/baseline: min dihedral x{c.min_dihedral_deg / max(b.min_dihedral_deg, 1e-9):.1f}, "
                  f"time x{tc / tb:.1f}; meets the bar (>=10°, >=99%): "
                  f"{'yes' if c.min_dihedral_deg >= 10 and c.fraction_radius_ratio_above_third >= 0.99 else 'no'}")
            summary[name] = {"baseline_min_dihedral": b.min_dihedral_deg, "cellmesh_min_dihedral": c.min_dihedral_deg,
                             "baseline_rr": b.fraction_radius_ratio_above_third, "cellmesh_rr": c.fraction_radius_ratio_above_third}
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
