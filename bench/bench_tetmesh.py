"""cellmesh.tetmesh vs TetGen with GAMer's default switches, on the issue's acceptance inputs.

Every input is first conditioned by cellmesh's default pipeline (``cellmesh.condition``: repair →
remesh → verify), unless ``--raw`` (as read) or ``--gamer`` (``condition(recipe="gamer")``). Both
runs then use the same surfaces, region points and facet markers (cellmesh's): the baseline calls
TetGen with GAMer's usual switches ``pq1.3/10O8/7AYC`` (radius-edge 1.3, dihedral 10°, TetGen's own
flip/smooth optimization level 8/7, region attributes, surface kept) and nothing after it; cellmesh
uses its defaults (``pAq1.4/10YQ``, then its sliver optimizer in the Rust core). Printed per input:
min dihedral, % of tets with radius ratio 3r/R > 1/3 (1 for the regular tet), tets, the largest
relative error of region volumes vs the surfaces' enclosed volumes and of facet-tag areas vs
surface-marker areas, the total time, TetGen's time and the optimizer's time.

Run: ``.venv/bin/python bench/bench_tetmesh.py [--quick] [--raw | --gamer] [--only NAME]
[--cache DIR]`` (``--quick`` skips mito11; ``--only`` keeps the cases whose name contains NAME;
``--cache DIR`` keeps the conditioned surfaces in DIR as pickles and reuses them). When a required
check of the default pipeline fails (its remeshing leaves a few crossing faces and a flat one on the
mitochondria), its output goes through ``cellmesh.repair`` once more, saying so; a surface whose
conditioning raises is used as it is, saying so.
"""

from __future__ import annotations

import hashlib
import json
import pickle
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
    "2jho molsurf": (["gamer-derived/2jho_molsurf.off"], None),
    "1CID": (["mcellteam_gamer-v1/1CID_molecular_surface.off"], None),
}


def row(label, rep, seconds):
    opt = rep.optimization.get("seconds")
    return (f"  {label:<24} min dihedral {rep.min_dihedral_deg:6.2f}°  rr>1/3 {100 * rep.fraction_radius_ratio_above_third:7.3f}%  "
            f"tets {rep.n_tets:7d}  vol err {rep.max_relative_volume_error:.1e}  area err {rep.max_relative_area_error:.1e}  "
            f"total {seconds:6.1f} s  TetGen {rep.tetgen_seconds:6.1f} s"
            + (f"  optimizer {opt:5.2f} s" if opt is not None else ""))


def conditioned(path: Path, surface, how, cache: Path | None):
    """``surface`` conditioned ``how`` (None: as read), through the cache when one is given."""
    if how is None:
        return surface
    key = None
    if cache is not None:
        tag = hashlib.sha1(f"{path}|{sorted(how.items())}|{surface.n_faces}".encode()).hexdigest()[:12]
        key = cache / f"{path.stem}-{tag}.pkl"
        if key.exists():
            return pickle.loads(key.read_bytes())
    t = time.perf_counter()
    try:
        if how:
            out = cellmesh.condition(surface, **how)[0]
        else:
            out, rep = cellmesh.condition(surface, strict=False)
            failed = [c.name for c in rep.verification.checks if c.required and not c.passed]
            if failed:
                # the pipeline's remeshing left defects (on the mitochondria: a few crossing faces and
                # a flat one): a second repair pass removes them
                out = cellmesh.repair(out)[0]
                still = [c.name for c in cellmesh.verify(out).checks if c.required and not c.passed]
                print(f"  condition() failed {', '.join(failed)} on {path.name}; after a second cellmesh.repair: "
                      + (f"still {', '.join(still)}" if still else "all required checks pass"))
        print(f"  conditioned {path.name} in {time.perf_counter() - t:.1f} s: {surface.n_faces} -> {out.n_faces} faces")
    except Exception as e:  # report and go on with the input as it is
        print(f"  conditioning {path.name} failed ({type(e).__name__}: {e}); using it as it is")
        out = surface
    if key is not None:
        cache.mkdir(parents=True, exist_ok=True)
        key.write_bytes(pickle.dumps(out))
    return out


def main() -> int:
    args = sys.argv[1:]
    quick = "--quick" in args
    only = args[args.index("--only") + 1] if "--only" in args else None
    cache = Path(args[args.index("--cache") + 1]) if "--cache" in args else None
    how = None if "--raw" in args else {"recipe": "gamer"} if "--gamer" in args else {}
    if not DATA.exists():
        print(f"{DATA} is absent: nothing to benchmark")
        return 0
    print(f"inputs: {'as read' if how is None else 'condition(recipe=\"gamer\")' if how else 'condition() (repair -> remesh -> verify)'}")
    met_all = True
    for name, (files, groups) in CASES.items():
        if quick and name.startswith("mito11"):
            continue
        if only and only.lower() not in name.lower():
            continue
        surfaces = [cellmesh.read(DATA / f) for f in files]
        if groups:
            surfaces[0] = cellmesh.apply_face_groups(surfaces[0], json.loads((DATA / groups).read_text()))
        surfaces = [conditioned(DATA / f, s, how, cache) for f, s in zip(files, surfaces)]
        print(f"{name}: {sum(s.n_faces for s in surfaces)} input triangles")
        res = {}
        for label, kw in (("TetGen (GAMer switches)", {"switches": GAMER_SWITCHES, "optimize": False}),
                          ("cellmesh.tetmesh", {})):
            t = time.perf_counter()
            try:
                mesh, rep = cellmesh.tetmesh(surfaces, **kw)
            except cellmesh.CellmeshError as e:
                print(f"  {label:<24} FAILED: {e}")
                continue
            dt = time.perf_counter() - t
            print(row(label, rep, dt))
            res[label] = (rep, dt)
        if len(res) == 2:
            (b, tb), (c, tc) = res.values()
            met = c.min_dihedral_deg >= 10 and c.fraction_radius_ratio_above_third >= 0.99
            met_all &= met
            o = c.optimization
            print(f"  optimizer: {o.get('flips23', 0)} 2-3, {o.get('flips32', 0)} 3-2, {o.get('flips44', 0)} 4-4 flips, "
                  f"{o.get('vertex_moves', 0)} moves, {o.get('joint_moves', 0)} joint moves, {o.get('edge_splits', 0)} splits, {o.get('steiner_points', 0)} inserted points; "
                  f"{o.get('vertex_removals', 0)} vertices removed; {o.get('n_below_min_dihedral_after', '?')} tets below 10° left; "
                  f"the surface allows at most {o.get('surface_bound_deg', float('nan')):.2f}° (boundary edge {o.get('surface_bound_edge')})")
            print(f"  ratio cellmesh/baseline: min dihedral x{c.min_dihedral_deg / max(b.min_dihedral_deg, 1e-9):.1f}, "
                  f"time x{tc / tb:.1f}; optimizer/TetGen time x{o.get('seconds', 0.0) / max(c.tetgen_seconds, 1e-9):.2f}; "
                  f"meets the bar (>=10°, >=99%): {'yes' if met else 'no'}")
        else:
            met_all = False
    print(f"all cases meet the bar: {'yes' if met_all else 'no'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
