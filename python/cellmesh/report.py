"""Human-readable reports of meshes (the text of ``cellmesh info``)."""

from __future__ import annotations

import math

from .algorithms import MeshInfo

__all__ = ["format_info", "angle_histogram_text"]


def _f(x, digits=4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def angle_histogram_text(histogram: list[int], width: int = 40) -> list[str]:
    """One line per bin: ``  40– 50° ██████ 1234``."""
    n = len(histogram)
    top = max(histogram) if histogram and max(histogram) > 0 else 1
    step = 180 / max(n, 1)
    lines = []
    for i, c in enumerate(histogram):
        bar = "█" * int(round(width * c / top))
        if c and not bar:
            bar = "▏"
        lines.append(f"  {i * step:5.0f}–{(i + 1) * step:4.0f}° {bar:<{width}} {c}")
    return lines


def format_info(i: MeshInfo, name: str = "") -> str:
    """A compact plain-text report: counts, defects, topology, quality and an angle histogram."""
    out = []
    head = f"{name}: " if name else ""
    welded = (
        f" ({i.n_vertices_before_weld} before welding identical positions)"
        if i.n_vertices_before_weld != i.n_vertices
        else ""
    )
    out.append(f"{head}{i.n_vertices} vertices{welded}, {i.n_faces} faces, {i.n_edges} edges")
    closed = "closed" if i.n_boundary_edges == 0 else f"open ({i.n_boundary_edges} boundary edges in {i.n_boundary_loops} loops)"
    out.append(f"  surface      {closed}, {i.n_components} component(s), Euler characteristic {i.euler_characteristic}")
    if i.betti is not None:
        b0, b1, b2 = i.betti
        out.append(f"  topology     Betti numbers b0={b0} b1={b1} b2={b2} (genus {b1 // 2 if b0 == b2 == 1 else 'n/a'})")
    else:
        out.append(f"  topology     Betti numbers {i.betti_reason}")
    out.append(f"  size         area {_f(i.area)}, enclosed volume {_f(i.volume)}"
               + (f" over {i.n_closed_components} closed component(s)" if i.volume is not None else ""))
    defects = [
        (i.n_nonmanifold_edges, "non-manifold edges"),
        (i.n_nonmanifold_vertices, "non-manifold vertices"),
        (i.n_self_intersecting_faces, "self-intersecting faces"),
        (i.n_degenerate_faces, "faces repeating a vertex"),
        (i.n_zero_area_faces, "zero-area faces"),
        (i.n_duplicate_faces, "duplicate faces"),
        (i.n_inconsistently_oriented_edges, "inconsistently oriented edges"),
        (i.n_unreferenced_vertices, "unused vertices"),
        (i.n_nonfinite_vertices, "NaN/inf vertices"),
    ]
    found = [f"{n} {w}" for n, w in defects if n]
    if not i.is_orientable:
        found.append("non-orientable")
    out.append("  defects      " + (", ".join(found) if found else "none found"))
    out.append(
        f"  angles       min {_f(i.angle_min_deg, 3)}°, max {_f(i.angle_max_deg, 4)}°, "
        f"mean {_f(i.angle_mean_deg, 3)}°, std {_f(i.angle_std_deg, 3)}°"
    )
    el = i.edge_length
    out.append(
        f"  quality      radius ratio 2r/R min {_f(i.radius_ratio_min, 3)}, mean {_f(i.radius_ratio_mean, 3)}; "
        f"edge length min {_f(el.get('min'))}, mean {_f(el.get('mean'))}, max {_f(el.get('max'))}"
    )
    if i.markers:
        parts = []
        for k, n in sorted(i.markers.items()):
            nm = i.marker_names.get(k)
            parts.append(f"{k}{f' ({nm})' if nm else ''}: {n}")
        out.append("  markers      " + ", ".join(parts) + " faces")
    out.append("  triangle angles:")
    out.extend(angle_histogram_text(i.angle_histogram))
    return "\n".join(out)
