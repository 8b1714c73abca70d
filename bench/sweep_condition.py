"""Sweep: the default `cellmesh condition` pipeline (repair → remesh → verify) on every surface mesh
in ../shared/data, judged by the independent ../shared/tools/judge.py.

For each mesh: condition it (timed), write the repaired input and the output, then run the judge twice:
against the repaired input (the acceptance bar: min angle ≥ 30°, angle std ≤ 6°, |ΔV| ≤ 1%, Hausdorff
≤ 0.5%, closed, no self-intersections, TetGen accepts it) and against the raw input (Hausdorff one way
for open inputs). Non-orientable inputs must be refused. Prints one row per mesh and writes the judge's
JSON to OUTDIR/judge.jsonl.

    python bench/sweep_condition.py [--out OUTDIR] [--only SUBSTRING] [--adaptive]
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import cellmesh

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
DATA = SHARED / "data"
JUDGE = SHARED / "tools" / "judge.py"
SURFACE_FORMATS = {"obj", "off", "ply", "stl"}
THRESHOLDS = ["--min-angle", "30", "--max-angle-std", "6", "--max-dvol", "1", "--max-hausdorff", "0.5",
              "--require-closed", "--require-no-selfint", "--tet"]


def surface_meshes() -> list[str]:
    rows = csv.DictReader(open(DATA / "MANIFEST.tsv"), delimiter="\t")
    out = [r["local_path"] for r in rows if r["format"] in SURFACE_FORMATS and r["category"] != "sidecar"]
    out += [str(p.relative_to(DATA)) for p in (DATA / "gamer-derived").glob("*.off")]
    return out


def judge(reference: Path, output: Path, extra: list[str]) -> dict:
    p = subprocess.run([sys.executable, str(JUDGE), str(reference), str(output), *extra, "--json"],
                       capture_output=True, text=True)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    r = json.loads(lines[-1]) if lines else {"fails": [p.stderr.strip()[-200:]]}
    r["exit"] = p.returncode
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="/tmp/cellmesh-sweep-condition")
    ap.add_argument("--only", default="", help="comma-separated substrings of the paths to run")
    ap.add_argument("--adaptive", action="store_true")
    a = ap.parse_args(argv)
    out_dir = Path(a.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = open(out_dir / "judge.jsonl", "w")
    print(f"{'mesh':34s} {'F in':>7s} {'F out':>7s} {'s':>6s} {'min°':>5s} {'std°':>5s} {'dV%':>6s} "
          f"{'haus%':>6s} {'raw haus%':>9s} {'SI':>3s} {'tet':>4s} {'betti':>14s}  verdict")
    n_ok = n_all = 0
    for rel in surface_meshes():
        if a.only and not any(s in rel for s in a.only.split(",")):
            continue
        n_all += 1
        src = DATA / rel
        name = Path(rel).stem[:34]
        mesh = cellmesh.read(src)
        t = time.perf_counter()
        try:
            result = cellmesh.condition(mesh, adaptive=a.adaptive)
        except cellmesh.CellmeshError as e:
            dt = time.perf_counter() - t
            refused = "moebius" in rel
            n_ok += refused
            print(f"{name:34s} {mesh.n_faces:7d} {'-':>7s} {dt:6.2f} refused: {str(e)[:90]}"
                  f"  {'ok (must be refused)' if refused else 'FAIL'}")
            continue
        dt = time.perf_counter() - t
        out, report = result
        rep_path = out_dir / f"{name}.repaired.ply"
        out_path = out_dir / f"{name}.out.ply"
        cellmesh.write(report.repaired, rep_path)
        cellmesh.write(out, out_path)
        j = judge(rep_path, out_path, THRESHOLDS)
        jr = judge(src, out_path, ["--max-hausdorff", "0.5"])
        log.write(json.dumps({"mesh": rel, "seconds": dt, "vs_repaired": j, "vs_raw": jr}) + "\n")
        after = j.get("after", {})
        tet = "ok" if "error" not in j.get("tet", {"error": 1}) else "FAIL"
        dv = j.get("dvol_pct")
        ok = j["exit"] == 0
        n_ok += ok
        betti = f"{j.get('topology_before', {}).get('betti')}->{j.get('topology_after', {}).get('betti')}"
        print(f"{name:34s} {mesh.n_faces:7d} {out.n_faces:7d} {dt:6.2f} {after.get('angle_min_deg', 0):5.1f} "
              f"{after.get('angle_std_deg', 0):5.2f} {'-' if dv is None else f'{dv:+.2f}':>6s} "
              f"{j.get('hausdorff_pct', float('nan')):6.3f} {jr.get('hausdorff_pct', float('nan')):9.3f} "
              f"{j.get('selfint_after', -1):3d} {tet:>4s} {betti:>14s}  "
              f"{'ok' if ok else 'FAIL: ' + '; '.join(j.get('fails', []))}")
        sys.stdout.flush()
    print(f"{n_ok}/{n_all} meshes meet the bar (judge, against the repaired input; moebius must be refused)")
    return 0 if n_ok == n_all else 1


if __name__ == "__main__":
    sys.exit(main())
