"""Acceptance run of `cellmesh mark` on the rat NMJ: mark its regions.json, condition (default
pipeline), tetrahedralize and export (dolfinx XDMF); print every region's faces, area and boundary
length at each stage and the relative area change. Uses ../shared/data; prints figures only.

With --keep-sheets the open lamina_layer sheet is kept (`cellmesh condition --keep-sheets`) and
embedded in the tet mesh as internal facets; without it the default pipeline drops it.

    python bench/bench_mark_rat_nmj.py [--out DIR] [--export-surface-only] [--keep-sheets [--sheet-gap G]]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "mcellteam_mcell_tests"


def cli(*args: str) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cellmesh.cli", *args], check=True)
    return time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="keep the outputs here (default: a temporary folder)")
    ap.add_argument("--export-surface-only", action="store_true", help="export the conditioned surface, no tetmesh")
    ap.add_argument("--keep-sheets", action="store_true", help="condition with --keep-sheets (keep the open lamina)")
    ap.add_argument("--sheet-gap", type=float, help="condition's --sheet-gap (with --keep-sheets)")
    a = ap.parse_args()
    import cellmesh

    obj, regions = DATA / "rat_nmj.obj", DATA / "rat_nmj.regions.json"
    if not obj.exists():
        print(f"{obj} is absent; nothing to do")
        return 0
    out = a.out or Path(tempfile.mkdtemp(prefix="mark_nmj_"))
    out.mkdir(parents=True, exist_ok=True)
    marked, cond = out / "nmj_marked.ply", out / "nmj_conditioned.ply"
    seconds = {"mark": cli("mark", str(obj), str(marked), "--faces", str(regions), "--id", "1", "--overwrite", "--quiet")}
    groups = json.loads(regions.read_text())
    m = cellmesh.read(marked)
    exact = all(sorted(groups[m.marker_table.name_of(i)]) == [int(x) for x in (m.markers == i).nonzero()[0]]
                for i in range(1, len(groups) + 1))
    print(f"--faces marks exactly the listed faces: {exact}")
    extra = (["--keep-sheets"] if a.keep_sheets else []) + (["--sheet-gap", str(a.sheet_gap)] if a.sheet_gap else [])
    seconds["condition"] = cli("condition", str(marked), str(cond), "--quiet", "--report", str(out / "condition.json"),
                               *extra)
    c = cellmesh.read(cond)
    stages = {"input": cellmesh.marker_regions(m), "conditioned": cellmesh.marker_regions(c)}
    if a.export_surface_only:
        files = cellmesh.export_surface(c, out / "nmj_surface.xdmf")
        table = json.loads(files[-1].read_text())["boundaries"]
    else:
        seconds["tetmesh+export"] = cli("tetmesh", str(cond), "-o", str(out / "nmj.xdmf"), "--quiet")
        table = json.loads((out / "nmj.markers.json").read_text())["boundaries"]
    print("seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in seconds.items()))
    rep = json.loads((out / "condition.json").read_text())
    v = rep["verification"]
    print(f"conditioned: {c.n_faces} faces; verification ok {v['ok']}; "
          + "; ".join(f"{k['name']} {'ok' if k['passed'] else 'FAIL'}" for k in v["checks"]))
    for k in v["checks"]:
        if k["name"] in ("closed", "open_sheets", "input_markers_kept"):
            print(f"  {k['name']}: {k['detail']}")
    if rep.get("sheets"):
        sp = rep["sheets"]
        print(f"sheets before remeshing: area {sp['area_before']:.4f} → {sp['area_after']:.4f} "
              f"(trimmed {sp['area_trimmed']:.4f} within {sp['gap']:.4g} of closed surfaces, "
              f"{sp['self_intersecting_pairs_removed']} self-intersecting pairs removed, "
              f"{sp['pairs_untangled_after_remesh']} after remeshing)")
    print(f"{'id':>3} {'name':28s} {'faces in':>9} {'cond':>7} {'export':>7} {'area in':>9} {'cond':>9} "
          f"{'export':>9} {'Δ area':>8} {'bnd in':>8} {'bnd out':>8}")
    for i, st in stages["input"].items():
        cd = stages["conditioned"].get(i)
        ex = table.get(str(i), {})
        name_ok = ex.get("name") == st.name == (cd.name if cd else None)
        d = (ex.get("area", 0.0) / st.area - 1) * 100 if st.area else float("nan")
        print(f"{i:>3} {st.name:28s} {st.faces:>9} {cd.faces if cd else 0:>7} {ex.get('n_faces', 0):>7} "
              f"{st.area:>9.4f} {cd.area if cd else 0:>9.4f} {ex.get('area', 0.0):>9.4f} {d:>+7.2f}% "
              f"{st.boundary_length:>8.3f} {ex.get('boundary_length', 0.0):>8.3f}{'' if name_ok else '  NAME LOST'}")
    print(f"outputs in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
