"""``report.html``: a self-contained quality report that a biologist can read and mail.

One HTML file, PNG figures embedded as ``data:`` URIs, no scripts and no external files:

- renders of every surface before and after conditioning, faces coloured by marker (legend), and
  after conditioning coloured by each triangle's smallest angle (colour bar);
- histograms of triangle angles before and after (GAMer 2, Fig. 7) and of the tets' radius ratios
  and dihedral angles;
- a table of vertex and face counts, areas and volumes at each stage (GAMer 2, Table 1), and one of
  Betti numbers at each stage (GAMer 2, Table 2), with units;
- every check, passed or failed, in plain words.

Figures are drawn with Pillow (:mod:`cellmesh.figures`): orthographic renders with faces sorted
far to near and shaded by a head light (back faces darker), so no display, no OpenGL and no
plotting library are needed.
Table cells carry ``data-surface``, ``data-stage`` and ``data-key`` attributes so that programs can
read the numbers back.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .mesh import SurfaceMesh, TetMesh

__all__ = ["SurfaceStages", "report_html", "job_report_html"]

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em} h2{font-size:1.25em;margin-top:1.8em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.6em 0 1em 0;font-size:.92em} th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f2f2f2} td.l,th.l{text-align:left} .ok{color:#17762b;font-weight:600} .fail{color:#b3261e;font-weight:600}
.warn{color:#a15c00;font-weight:600} .note{color:#555;font-size:.9em} figure{margin:1em 0} figcaption{font-size:.9em;color:#444}
img{max-width:100%} .banner{padding:.6em 1em;border-radius:6px;margin:1em 0} .banner.ok{background:#e6f4ea} .banner.fail{background:#fce8e6}
"""


@dataclass
class SurfaceStages:
    """A surface at successive stages, e.g. ``[("input", raw), ("repaired", r), ("conditioned", c)]``."""

    name: str
    stages: list[tuple[str, SurfaceMesh]]


def _marker_colors(markers: np.ndarray, table) -> tuple[np.ndarray, list[tuple[str, tuple]]]:
    """RGB 0..255 per face and legend entries (label, colour) for the marker ids present."""
    from .figures import PALETTE, UNMARKED

    ids = sorted(set(np.unique(markers).tolist()))
    colors, legend = {}, []
    for i in ids:
        m = table[i] if i in table else None
        if m is not None and m.color is not None:
            c = tuple(int(round(255 * x)) for x in m.color[:3])
        elif i == 0:
            c = UNMARKED
        else:
            c = PALETTE[(i - 1) % len(PALETTE)]  # by id, so one marker has one colour in every figure
        colors[i] = c
        name = table.name_of(i) if i in table else None
        legend.append((("unmarked" if i == 0 else f"marker {i}") + (f": {name}" if name else ""), c))
    if not len(markers):
        return np.zeros((0, 3)), legend
    lut = np.array([colors[i] for i in ids], float)
    return lut[np.searchsorted(np.array(ids), markers)], legend


def _min_angles(mesh: SurfaceMesh) -> np.ndarray:
    from .algorithms import face_angles

    a = np.degrees(np.asarray(face_angles(mesh)))  # radians, NaN for degenerate faces
    return np.min(np.where(np.isnan(a), 0.0, a), axis=1)


def _ascii(s: str) -> str:
    return s.replace("µ", "u").replace("²", "^2").replace("³", "^3").replace("°", " deg").encode("ascii", "replace").decode()


def _renders(s: SurfaceStages, unit: str) -> str:
    """One figure: first and last stage coloured by marker, last stage by smallest angle (colour bar)."""
    from .figures import Figure, rgb255

    panels = [s.stages[0], s.stages[-1]] if len(s.stages) > 1 else [s.stages[0]]
    W, H = 330, 330
    fig = Figure(W * (len(panels) + 1) + 70, H + 120)
    allv = np.concatenate([m.vertices for _st, m in panels if m.n_vertices]) if any(m.n_vertices for _st, m in panels) else np.zeros((1, 3))
    bounds = np.stack([allv.min(0), allv.max(0)])
    legend = {}
    for k, (stage, m) in enumerate(panels):
        rgb, leg = _marker_colors(m.markers, m.marker_table)
        fig.render((k * W, 30, W, H), m.vertices, m.faces, rgb, bounds=bounds)
        fig.text((k * W + W / 2, 26), _ascii(f"{stage}: {m.n_faces:,} triangles"), size=12, anchor="md")
        legend.update(dict(leg))
    fig.legend((8, H + 40), list(legend.items()))
    stage, m = panels[-1]
    x = len(panels) * W
    fig.render((x, 30, W, H), m.vertices, m.faces, rgb255(_min_angles(m) / 60.0), bounds=bounds)
    fig.text((x + W / 2, 26), _ascii(f"{stage}: smallest angle per triangle"), size=12, anchor="md")
    fig.colorbar((x + W + 6, 60, 14, H - 80), 0, 60, "deg")
    ext = bounds[1] - bounds[0]
    fig.text((8, H + 40 + 17 * len(legend) + 4),
             _ascii(f"{s.name}: {ext[0]:.3g} x {ext[1]:.3g} x {ext[2]:.3g} {unit} (x, y, z extent)"), size=11)
    return fig.png()


def _angle_histogram(surfaces: Sequence[SurfaceStages]) -> str:
    from .figures import Figure
    from .algorithms import face_angles

    def degrees(m):
        a = np.degrees(np.asarray(face_angles(m)).ravel())
        return a[np.isfinite(a)]

    fig = Figure(860, 330)
    series = []
    for k, color, filled in ((0, (150, 150, 150), True), (-1, (78, 121, 167), False)):
        a = np.concatenate([degrees(st.stages[k][1]) for st in surfaces]) if surfaces else np.zeros(0)
        label = surfaces[0].stages[k][0]
        series.append((a, color, f"{label}: {a.size // 3:,} triangles, smallest {a.min() if a.size else float('nan'):.1f} deg",
                       filled))
    fig.histogram((0, 0, 860, 330), series, np.linspace(0, 180, 91),
                  xlabel="triangle angle (degrees); an equilateral triangle has three 60 degree angles",
                  ylabel="share of angles (density)", title="Triangle angles before and after conditioning (all surfaces)",
                  vlines=[(30.0, (179, 38, 30), "30: quality bar"), (60.0, (60, 60, 60), "60")])
    return fig.png()


def _tet_histograms(tet: TetMesh) -> str:
    from .figures import Figure
    from .algorithms import tet_quality

    q = tet_quality(tet)
    rr = q.radius_ratios[np.isfinite(q.radius_ratios)]
    d = q.dihedral_angles_deg.ravel()
    d = d[np.isfinite(d)]
    fig = Figure(960, 320)
    fig.histogram((0, 0, 480, 320), [(rr, (89, 161, 79), f"{rr.size:,} tets, smallest {rr.min() if rr.size else float('nan'):.3f}", True)],
                  np.linspace(0, 1, 51), xlabel="radius ratio 3r/R (1 = regular tetrahedron, 0 = flat)",
                  ylabel="share of tets (density)", title="Tet radius ratios",
                  vlines=[(1 / 3, (179, 38, 30), "1/3")])
    fig.histogram((480, 0, 480, 320), [(d, (242, 142, 43), f"smallest {d.min() if d.size else float('nan'):.1f} deg", True)],
                  np.linspace(0, 180, 91), xlabel="dihedral angle (degrees)", ylabel="share of angles (density)",
                  title="Tet dihedral angles")
    return fig.png()


def _tet_render(tet: TetMesh, unit: str) -> str:
    """The boundary triangles coloured by boundary marker, and a cut through the middle by region."""
    from .figures import PALETTE, Figure
    W, H = 430, 360
    fig = Figure(2 * W, H + 110)
    rgb, legend = _marker_colors(tet.boundary_markers, tet.boundary_table)
    bounds = np.stack([tet.vertices.min(0), tet.vertices.max(0)]) if tet.n_vertices else None
    fig.render((0, 30, W, H), tet.vertices, tet.boundary_faces, rgb, bounds=bounds)
    fig.text((W / 2, 26), "boundary and interface triangles by marker", anchor="md")
    fig.legend((8, H + 40), legend)
    # the tets behind the plane y = median, seen from -y: the regions inside
    t = tet.tets.astype(np.int64)
    cent = tet.vertices[t].mean(axis=1)
    keep = cent[:, 1] >= float(np.median(cent[:, 1])) if len(t) else np.zeros(0, bool)
    sub = t[keep]
    faces = np.zeros((0, 3), np.int64)
    reg = np.zeros(0, np.int64)
    if len(sub):
        # local facet i is opposite vertex i; these orders face away from it for positive tets
        loc = np.stack([sub[:, [1, 2, 3]], sub[:, [0, 3, 2]], sub[:, [0, 1, 3]], sub[:, [0, 2, 1]]], axis=1)
        _u, inv, counts = np.unique(np.sort(loc.reshape(-1, 3), axis=1), axis=0, return_inverse=True, return_counts=True)
        on = (counts[inv.ravel()] == 1).reshape(-1, 4)
        faces = loc[on]
        reg = np.repeat(tet.regions[keep][:, None], 4, axis=1)[on]
    ids = sorted(np.unique(tet.regions).tolist())
    lut = {r: PALETTE[(k + 3) % len(PALETTE)] for k, r in enumerate(ids)}
    col = np.array([lut[int(r)] for r in reg], float) if len(reg) else np.zeros((0, 3))
    fig.render((W, 30, W, H), tet.vertices, faces, col, elev=0.0, azim=-90.0)
    fig.text((W + W / 2, 26), "cut through the middle (seen from -y): tets by region", anchor="md")
    fig.legend((W + 8, H + 40), [(_ascii(f"region {r}: {tet.region_table.name_of(r) or ''}"), lut[r]) for r in ids])
    return fig.png()


# --------------------------------------------------------------------------------------------
def _fmt(x, digits: int = 5) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float):
        if not math.isfinite(x):
            return "n/a"
        return f"{x:.{digits}g}"
    return f"{x:,}" if isinstance(x, int) else html.escape(str(x))


def _td(value, surface: str, stage: str, key: str, raw=None, cls: str = "") -> str:
    raw = value if raw is None else raw
    attr = f' data-surface="{html.escape(surface)}" data-stage="{html.escape(stage)}" data-key="{key}"'
    if raw is not None and not isinstance(raw, (list, tuple)):
        attr += f' data-value="{html.escape(repr(raw) if isinstance(raw, float) else str(raw))}"'
    elif isinstance(raw, (list, tuple)):
        attr += f' data-value="{html.escape(",".join(map(str, raw)))}"'
    c = f' class="{cls}"' if cls else ""
    return f"<td{c}{attr}>{value if isinstance(value, str) else _fmt(value)}</td>"


def _table1(surfaces: Sequence[SurfaceStages], infos, u: str) -> str:
    rows = ['<table><tr><th class="l">surface</th><th class="l">stage</th><th>vertices</th><th>triangles</th>'
            f"<th>area ({u}²)</th><th>enclosed volume ({u}³)</th><th>smallest angle (°)</th><th>angle spread (std, °)</th></tr>"]
    for s, inf in zip(surfaces, infos):
        for (stage, _m), i in zip(s.stages, inf):
            vol = i.volume if i.volume is not None else None
            rows.append(
                f'<tr><td class="l">{html.escape(s.name)}</td><td class="l">{html.escape(stage)}</td>'
                + _td(i.n_vertices, s.name, stage, "n_vertices") + _td(i.n_faces, s.name, stage, "n_faces")
                + _td(i.area, s.name, stage, "area")
                + _td(vol if vol is not None else "n/a (not closed)", s.name, stage, "volume", raw=vol)
                + _td(i.angle_min_deg, s.name, stage, "angle_min_deg", cls="") + _td(i.angle_std_deg, s.name, stage, "angle_std_deg")
                + "</tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _table2(surfaces: Sequence[SurfaceStages], infos) -> str:
    rows = ['<table><tr><th class="l">surface</th><th class="l">stage</th><th>b0 (pieces)</th><th>b1 (2 × handles)</th>'
            '<th>b2 (enclosed voids)</th><th>genus</th><th class="l">note</th></tr>']
    for s, inf in zip(surfaces, infos):
        for (stage, _m), i in zip(s.stages, inf):
            b = i.betti
            if b is None:
                cells = "".join(_td("–", s.name, stage, k, raw="") for k in ("b0", "b1", "b2")) + _td("–", s.name, stage, "genus", raw="")
                note = html.escape(i.betti_reason or "undefined")
            else:
                g = b[1] // 2 if b[0] == b[2] else None
                cells = "".join(_td(v, s.name, stage, k) for v, k in zip(b, ("b0", "b1", "b2")))
                cells += _td(g if g is not None else "n/a", s.name, stage, "genus", raw=g)
                note = f"{b[0]} closed piece(s)" if b[0] == b[2] else "some pieces are open"
            rows.append(f'<tr><td class="l">{html.escape(s.name)}</td><td class="l">{html.escape(stage)}</td>{cells}'
                        f'<td class="l">{note}</td></tr>')
    rows.append("</table>")
    return "\n".join(rows)


def _tet_table(tet: TetMesh, u: str, expected: dict | None = None) -> str:
    from .export import marker_table

    t = marker_table(tet)
    rows = [f"<p>{tet.n_vertices:,} vertices, {tet.n_tets:,} tetrahedra, {len(tet.boundary_faces):,} boundary and interface "
            "triangles.</p>",
            f'<table><tr><th>region</th><th class="l">name</th><th>tets</th><th>volume ({u}³)</th>'
            + ("<th>enclosed by its surfaces</th>" if expected else "") + "</tr>"]
    for k, r in t["regions"].items():
        exp = f"<td>{_fmt(expected.get(int(k)))}</td>" if expected else ""
        rows.append(f'<tr><td>{k}</td><td class="l">{html.escape(r["name"] or "")}</td>'
                    + _td(r["n_tets"], "tet", f"region {k}", "n_tets") + _td(r["volume"], "tet", f"region {k}", "volume")
                    + exp + "</tr>")
    rows.append("</table>")
    rows.append(f'<table><tr><th>boundary marker</th><th class="l">name</th><th>triangles</th><th>area ({u}²)</th></tr>')
    for k, b in t["boundaries"].items():
        rows.append(f'<tr><td>{k}</td><td class="l">{html.escape(b["name"] or "")}</td>'
                    + _td(b["n_faces"], "tet", f"boundary {k}", "n_faces") + _td(b["area"], "tet", f"boundary {k}", "area")
                    + "</tr>")
    rows.append("</table>")
    return "\n".join(rows)


def _checks_table(checks: Sequence[dict[str, Any]]) -> str:
    rows = ['<table><tr><th class="l">where</th><th class="l">check</th><th class="l">result</th><th class="l">what was measured</th></tr>']
    for c in checks:
        if c["passed"]:
            res = '<span class="ok">passed</span>'
        elif c["required"]:
            res = '<span class="fail">FAILED (required)</span>'
        else:
            res = '<span class="warn">below the quality bar</span>'
        rows.append(f'<tr><td class="l">{html.escape(c["stage"])}</td><td class="l">{html.escape(c["name"].replace("_", " "))}</td>'
                    f'<td class="l" data-check="{html.escape(c["stage"])}/{html.escape(c["name"])}" data-passed="{str(bool(c["passed"])).lower()}">'
                    f'{res}</td><td class="l">{html.escape(c["detail"])}</td></tr>')
    rows.append("</table>")
    return "\n".join(rows)


def report_html(
    *,
    title: str,
    surfaces: Sequence[SurfaceStages],
    unit: str = "",
    tet: TetMesh | None = None,
    checks: Sequence[dict[str, Any]] = (),
    intro: str = "",
    expected_region_volumes: dict | None = None,
    details: Sequence[tuple[str, str]] = (),
    outputs: Sequence[tuple[str, Sequence[str], str]] = (),
) -> str:
    """The report as one HTML string (see the module documentation).

    ``unit`` is the length unit label shown with every size (``"µm"``); ``checks`` are dicts with
    ``stage``, ``name``, ``passed``, ``required`` and ``detail``; ``details`` are extra
    (label, value) rows for the "how this was made" table; ``outputs`` are (folder, relative paths,
    what it is for) rows of a table of links to the files beside the report.
    """
    from .algorithms import info

    u = unit or "units"
    infos = [[info(m) for _stage, m in s.stages] for s in surfaces]
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">', f"<title>{html.escape(title)}</title>",
             f"<style>{_CSS}</style></head><body>", f"<h1>{html.escape(title)}</h1>"]
    if intro:
        parts.append(f"<p>{intro}</p>")
    if checks:
        failed_req = [c for c in checks if c["required"] and not c["passed"]]
        failed_q = [c for c in checks if not c["required"] and not c["passed"]]
        if failed_req:
            parts.append(f'<div class="banner fail"><b>Not ready for simulation:</b> {len(failed_req)} required check(s) failed '
                         "(see Checks).</div>")
        else:
            extra = (f" {len(failed_q)} quality check(s) are below the bar; the mesh is still valid." if failed_q else "")
            parts.append(f'<div class="banner ok"><b>Ready for simulation:</b> every required check passed.{extra}</div>')
    parts.append(f'<p class="note">All lengths are in {html.escape(u)}, areas in {html.escape(u)}², volumes in '
                 f"{html.escape(u)}³.</p>")
    if outputs:
        parts.append('<h2>Files</h2><table><tr><th class="l">folder</th><th class="l">files</th><th class="l">for</th></tr>')
        for folder, paths, use in outputs:
            links = "<br>".join(f'<a href="{html.escape(q)}">{html.escape(q)}</a>' for q in paths)
            parts.append(f'<tr><td class="l">{html.escape(folder)}/</td><td class="l">{links}</td><td class="l">{html.escape(use)}</td></tr>')
        parts.append('</table><p class="note">Each folder also holds a JSON marker table (names, ids, counts, volumes, '
                     "areas) and provenance.json.</p>")
    if surfaces:
        parts.append("<h2>Surfaces</h2>")
        for s in surfaces:
            parts.append(f'<figure><img alt="renders of {html.escape(s.name)}" src="{_renders(s, u)}">'
                         f"<figcaption>{html.escape(s.name)}: left, {html.escape(s.stages[0][0])}; "
                         + (f"middle, {html.escape(s.stages[-1][0])} (colours: face markers); " if len(s.stages) > 1 else "")
                         + "right, each triangle coloured by its smallest angle (yellow is good, dark blue is a sliver)."
                         "</figcaption></figure>")
        parts.append("<h2>Triangle quality</h2>")
        parts.append(f'<figure><img alt="triangle angle histogram" src="{_angle_histogram(surfaces)}">'
                     "<figcaption>Well-shaped triangles have angles near 60°; slivers have angles near 0° and 180°, which "
                     "make simulations inaccurate or unstable. Conditioning should move the distribution toward 60°."
                     "</figcaption></figure>")
        parts.append("<h2>Size at each stage (GAMer 2, Table 1)</h2>")
        parts.append(_table1(surfaces, infos, u))
        parts.append("<h2>Topology at each stage (GAMer 2, Table 2)</h2>")
        parts.append('<p class="note">Betti numbers count pieces (b0), tunnels (b1 = twice the number of handles on '
                     "closed surfaces) and enclosed voids (b2). A cell membrane is one piece without handles: 1, 0, 1. "
                     "Conditioning must not change them after repair.</p>")
        parts.append(_table2(surfaces, infos))
    if tet is not None:
        parts.append("<h2>Tetrahedral mesh</h2>")
        parts.append(f'<figure><img alt="tet mesh" src="{_tet_render(tet, u)}"></figure>')
        parts.append(_tet_table(tet, u, expected_region_volumes))
        parts.append(f'<figure><img alt="tet quality histograms" src="{_tet_histograms(tet)}">'
                     "<figcaption>Radius ratio 3r/R is 1 for a regular tetrahedron and 0 for a flat one; tets above the red "
                     "line (1/3) are fine for most solvers. Dihedral angles near 0° or 180° are slivers.</figcaption></figure>")
    if checks:
        parts.append("<h2>Checks</h2>")
        parts.append('<p class="note">Required checks must pass for the mesh to be used; quality checks measure how good '
                     "it is.</p>")
        parts.append(_checks_table(checks))
    if details:
        parts.append("<h2>How this was made</h2><table>")
        for k, v in details:
            parts.append(f'<tr><th class="l">{html.escape(k)}</th><td class="l">{html.escape(str(v))}</td></tr>')
        parts.append("</table>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


#: what each export folder of ``cellmesh mesh`` is for
_FOLDER_USE = {
    "dolfinx": "FEniCSx / dolfinx: cellmesh.fenicsx.read_xdmf(path) gives the mesh, cell tags (regions) and facet tags",
    "gmsh": "Gmsh 4.1 with named physical groups (also dolfinx.io.gmsh)",
    "vtk": "ParaView / VTK: threshold on the region and boundary arrays",
    "dolfin": "legacy FEniCS (DOLFIN 2019) XML mesh with cell and facet marker files",
    "smart": "SMART: legacy DOLFIN HDF5 with /mesh, /mf3 (regions) and /mf2 (facet markers)",
    "surfaces": "the conditioned surfaces with their face markers",
}


def job_report_html(surfaces, tet: TetMesh, tet_report, checks, record: dict, files: dict | None = None) -> str:
    """The report of :func:`cellmesh.mesh_job` (surfaces at input, repaired and conditioned stages);
    ``files`` ({folder: [relative paths]}) adds a table of the outputs with links."""
    from .units import unit_label

    p = record["parameters"]
    u = unit_label(p["output"]["unit"])
    stages = [SurfaceStages(s.name, [("input", s.before), ("repaired", s.repaired), ("conditioned", s.after)])
              for s in surfaces]
    inputs = ", ".join(f"{i['path']} (sha256 {i['sha256'][:12]}…)" for i in record["inputs"])
    unit_in = unit_label(p["input"]["unit"])
    scale = p["input"]["scale"]
    intro = (f"Inputs: {html.escape(inputs)}. Input coordinates were in {html.escape(unit_in)}"
             + (f", multiplied by {scale:g}" if scale != 1 else "")
             + (f" (label volume with voxels of {' × '.join(f'{x:g}' for x in p['labels']['voxel_size'])} {html.escape(unit_in)})"
                if any(s.label is not None for s in surfaces) else "")
             + f"; every output is in <b>{html.escape(u)}</b>.")
    details = [("cellmesh", f"{record['cellmesh']['version']} (commit {record['cellmesh']['git_commit'] or 'unknown'})"),
               ("created", record.get("created", "")),
               ("output unit", u)]
    for s in surfaces:
        details.append((f"{s.name}: conditioning", f"target edge length {s.report.target_edge_length:.4g} {u}, tolerance "
                        f"{s.report.tolerance:.4g} {u}" + (f" ({s.note})" if getattr(s, "note", "") else "")))
    details.append(("tetmesh", f"TetGen switches {tet_report.switches}, target minimum dihedral {p['tetmesh']['min_dihedral']}°"))
    details.append(("parameters", "see provenance.json beside this file"))
    outputs = []
    for folder, paths in (files or {}).items():
        shown = [str(q) for q in paths if not str(q).endswith(".markers.json")
                 and (not str(q).endswith(".h5") or folder == "smart")]
        if shown and folder in _FOLDER_USE:
            outputs.append((folder, shown, _FOLDER_USE[folder]))
    return report_html(title="cellmesh mesh report", surfaces=stages, unit=u, tet=tet, checks=checks, intro=intro,
                       expected_region_volumes=tet_report.expected_region_volumes, details=details, outputs=outputs)
