"""Sweep: `condition --recipe gamer` on the meshes of the conditioning issue's acceptance, against
PyGAMer's figures for the same recipe measured here (where known).

Prints one table row per mesh: min angle and angle std before/after, |volume change| (sum of the
closed components' volumes), Betti numbers kept, self-intersecting faces, time.

    python bench/sweep_gamer_recipe.py
"""

from __future__ import annotations

import time
from pathlib import Path

import cellmesh

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
# file → (PyGAMer min angle, PyGAMer angle std), measured with PyGAMer's BlendGAMer recipe
MESHES = {
    "rangamani_StochasticSpineSimulations/mushroom_PM_idealized.stl": (25.8, 14.5),
    "mcellteam_gamer-v1/1CID_molecular_surface.off": (8.5, 13.2),
    "mcellteam_gamer-v1/complex_myocardial_surface.off": (3.7, 17.5),
    "rangamani_spatial_mito_model/mito5_IMM_OMM.obj": (None, None),
    "rangamani_spatial_mito_model/mito11_IMM_OMM.obj": (None, None),
    "libigl-tutorial-data/fertility.off": (None, None),
    "libigl-tutorial-data/3holes.off": (None, None),
}


def main() -> None:
    print(f"{'mesh':34s} {'V in':>6s} {'V out':>6s} {'min°':>11s} {'std°':>11s} {'PyGAMer':>11s} "
          f"{'|dV|%':>6s} {'Betti kept':>10s} {'self-int':>8s} {'s':>5s}  pass")
    for rel, (pg_min, pg_std) in MESHES.items():
        path = SHARED / rel
        if not path.exists():
            print(f"{rel}: absent")
            continue
        m = cellmesh.read(path)
        t = time.perf_counter()
        try:
            out, _ = cellmesh.condition(m, recipe="gamer")
        except cellmesh.CellmeshError as e:
            print(f"{Path(rel).name[:34]:34s} FAILED: {e}")
            continue
        dt = time.perf_counter() - t
        a, b = cellmesh.info(m), cellmesh.info(out)
        dv = abs(b.volume - a.volume) / a.volume * 100 if a.volume and b.volume else float("nan")
        want_min = pg_min if pg_min is not None else 20.0
        want_std = pg_std if pg_std is not None else 12.0
        ok = (b.angle_min_deg >= want_min and b.angle_std_deg <= want_std and dv <= 2.0
              and b.betti == a.betti and b.n_self_intersecting_faces == 0)
        pg = f"{pg_min}/{pg_std}" if pg_min is not None else "-"
        print(f"{Path(rel).name[:34]:34s} {m.n_vertices:6d} {out.n_vertices:6d} "
              f"{a.angle_min_deg:5.1f}→{b.angle_min_deg:4.1f} {a.angle_std_deg:5.1f}→{b.angle_std_deg:4.1f} "
              f"{pg:>11s} {dv:6.2f} {str(b.betti == a.betti):>10s} {b.n_self_intersecting_faces:8d} {dt:5.2f}  "
              f"{'yes' if ok else 'NO'}")


if __name__ == "__main__":
    main()
