"""Verification of a conditioned surface: is it ready for FEM, and how close is it to its input?

:func:`verify` runs two kinds of checks and says in plain words which failed and why:

*Required* (a surface failing one of these is not usable for tetrahedral meshing):

- ``closed``: a closed 2-manifold (no boundary edges, no non-manifold edges or vertices);
- ``oriented``: every edge traversed once in each direction, closed components outward;
- ``self_intersections``: no two faces intersect (exact predicates);
- ``topology``: the Betti numbers equal the reference's (when a reference is given);
- ``markers``: every marker id with faces in the reference still has faces.

*Quality* (the acceptance bar of the default pipeline; measured and reported):

- ``min_angle``: smallest triangle angle ≥ ``min_angle_deg`` (angles at ``exempt_vertices``,
  e.g. corners of constrained curves that were sharper in the input, are left out);
- ``angle_std``: standard deviation of all angles ≤ ``max_angle_std_deg`` (``None`` skips it);
- ``volume``: |enclosed volume change| ≤ ``max_volume_change_pct`` % of the reference's;
- ``hausdorff``: two-sided sampled distance ≤ ``max_hausdorff_pct`` % of the reference's
  bounding-box diagonal.

*Open sheets* (``allow_open_sheets=True``, the pipeline's ``open_sheets="keep"``): the open
components (:func:`cellmesh.sheets.find_open_sheets`) are set apart. ``closed`` then checks the
rest and says that the output is not closed because of the kept sheets; the required check
``open_sheets`` lists each sheet (component, faces, area, boundary loops) and checks that it is
edge- and vertex-manifold, consistently oriented and intersects nothing (exact predicates);
``topology`` compares the Betti numbers of the closed parts and ``volume`` the closed parts'
volumes (a sheet encloses none).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .algorithms import bounding_box_diagonal, face_angles, hausdorff_distance, info
from .exceptions import VerificationError
from .mesh import SurfaceMesh

__all__ = ["Check", "Verification", "verify"]


@dataclass(frozen=True)
class Check:
    """One check: its name, whether it passed, a plain-words detail, and whether it is required."""

    name: str
    passed: bool
    detail: str
    required: bool

    def __str__(self) -> str:
        return f"{'ok  ' if self.passed else 'FAIL'} {self.name}: {self.detail}"


@dataclass(frozen=True)
class Verification:
    """The result of :func:`verify`. ``ok`` is true when every *required* check passed."""

    checks: list[Check]
    figures: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(c.passed for c in self.checks if c.required)

    @property
    def quality_ok(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    def __bool__(self) -> bool:
        return self.ok

    def raise_if_failed(self) -> None:
        """Raise :class:`~cellmesh.VerificationError` naming every failed required check."""
        bad = [c for c in self.failed if c.required]
        if bad:
            raise VerificationError("verification failed: " + "; ".join(f"{c.name}: {c.detail}" for c in bad), self)


def _marker_ids(mesh: SurfaceMesh) -> set[int]:
    return set(np.unique(mesh.markers).tolist()) if mesh.n_faces else set()


def verify(
    mesh: SurfaceMesh,
    reference: SurfaceMesh | None = None,
    *,
    min_angle_deg: float | None = 30.0,
    max_angle_std_deg: float | None = 6.0,
    max_volume_change_pct: float | None = 1.0,
    max_hausdorff_pct: float | None = 0.5,
    exempt_vertices=None,
    allow_open_sheets: bool = False,
) -> Verification:
    """Check ``mesh`` for FEM readiness, and against ``reference`` (its input) when given.

    Parameters
    ----------
    mesh : SurfaceMesh
        The surface to check.
    reference : SurfaceMesh, optional
        What ``mesh`` was made from (for the pipeline: the repaired input). Enables the topology,
        markers, volume and distance checks.
    min_angle_deg, max_angle_std_deg, max_volume_change_pct, max_hausdorff_pct : float or None
        Quality thresholds; ``None`` skips that check.
    exempt_vertices : array of int, optional
        Vertices whose angles are left out of the ``min_angle`` check (reported corners).
    allow_open_sheets : bool
        Accept open components as kept open sheets and check them as such (see the module
        documentation); default ``False``: any boundary edge fails ``closed``.
    """
    if allow_open_sheets:
        return _verify_with_sheets(mesh, reference, min_angle_deg=min_angle_deg, max_angle_std_deg=max_angle_std_deg,
                                   max_volume_change_pct=max_volume_change_pct, max_hausdorff_pct=max_hausdorff_pct,
                                   exempt_vertices=exempt_vertices)
    i = info(mesh)
    checks: list[Check] = []
    figures: dict[str, Any] = {
        "n_vertices": i.n_vertices, "n_faces": i.n_faces, "betti": i.betti, "volume": i.volume,
        "angle_min_deg": i.angle_min_deg, "angle_std_deg": i.angle_std_deg,
        "n_self_intersecting_faces": i.n_self_intersecting_faces,
    }

    defects = []
    if i.n_boundary_edges:
        defects.append(f"{i.n_boundary_edges} boundary edges in {i.n_boundary_loops} holes")
    if i.n_nonmanifold_edges:
        defects.append(f"{i.n_nonmanifold_edges} non-manifold edges")
    if i.n_nonmanifold_vertices:
        defects.append(f"{i.n_nonmanifold_vertices} non-manifold vertices")
    if i.n_degenerate_faces or i.n_zero_area_faces:
        defects.append(f"{i.n_degenerate_faces + i.n_zero_area_faces} degenerate faces")
    if i.n_faces == 0:
        defects.append("no faces")
    checks.append(Check("closed", not defects, "; ".join(defects) or "closed 2-manifold", True))

    oriented = i.is_orientable and i.n_inconsistently_oriented_edges == 0
    outward = i.volume is None or i.volume >= 0
    detail = ("consistently oriented, outward" if oriented else
              f"{i.n_inconsistently_oriented_edges} edges with inconsistently oriented faces"
              if i.is_orientable else "the surface is not orientable")
    checks.append(Check("oriented", oriented and outward, detail, True))

    n_si = i.n_self_intersecting_faces or 0
    checks.append(Check("self_intersections", n_si == 0,
                        "none (exact check)" if n_si == 0 else f"{n_si} faces intersect another face", True))

    if reference is not None:
        r = info(reference, self_intersections=False)
        figures["betti_reference"] = r.betti
        same = r.betti is not None and i.betti == r.betti
        checks.append(Check("topology", same,
                            f"Betti numbers {r.betti} → {i.betti}" if not same else f"Betti numbers {i.betti} kept",
                            True))
        lost = sorted(_marker_ids(reference) - _marker_ids(mesh))
        names = {m.id: m.name for m in reference.marker_table}
        checks.append(Check("markers", not lost,
                            "every marker kept" if not lost else
                            "lost markers " + ", ".join(f"{k} ({names[k]})" if k in names else str(k) for k in lost),
                            True))

    checks += _angle_checks(mesh, i, figures, min_angle_deg, max_angle_std_deg, exempt_vertices)
    if reference is not None:
        if max_volume_change_pct is not None:
            if r.volume and i.volume is not None:
                dv = 100.0 * (i.volume - r.volume) / r.volume
                figures["volume_change_pct"] = dv
                checks.append(Check("volume", abs(dv) <= max_volume_change_pct,
                                    f"enclosed volume changed by {dv:+.3f}% (bar ±{max_volume_change_pct:g}%)", False))
            else:
                figures["volume_change_pct"] = None
                checks.append(Check("volume", True, "not applicable: the reference encloses no volume", False))
        if max_hausdorff_pct is not None and mesh.n_faces and reference.n_faces:
            h = _hausdorff_pct(reference, mesh)
            figures["hausdorff_pct"] = h
            checks.append(Check("hausdorff", h <= max_hausdorff_pct,
                                f"largest distance to the reference {h:.3f}% of its bounding-box diagonal "
                                f"(bar {max_hausdorff_pct:g}%)", False))
    return Verification(checks, figures)


def _hausdorff_pct(reference: SurfaceMesh, mesh: SurfaceMesh) -> float:
    """The Hausdorff distance between ``reference`` and ``mesh`` (sampled as
    :func:`cellmesh.surface_distance` samples), in % of the reference's bounding-box diagonal."""
    diag = bounding_box_diagonal(reference)
    return 100.0 * max(hausdorff_distance(reference, mesh)) / diag if diag > 0 else 0.0


def _angle_checks(mesh, i, figures, min_angle_deg, max_angle_std_deg, exempt_vertices) -> list[Check]:
    """The ``min_angle`` and ``angle_std`` quality checks (``i``: the mesh's info)."""
    checks = []
    if min_angle_deg is not None and mesh.n_faces:
        ang = np.degrees(face_angles(mesh))
        ang = np.where(np.isfinite(ang), ang, 0.0)  # degenerate faces count as 0°
        if exempt_vertices is not None and len(exempt_vertices):
            ex = np.zeros(mesh.n_vertices, dtype=bool)
            ex[np.asarray(exempt_vertices, dtype=np.int64)] = True
            ang = np.where(ex[mesh.faces], np.inf, ang)
        worst = float(ang.min())
        figures["angle_min_checked_deg"] = worst
        checks.append(Check("min_angle", worst >= min_angle_deg,
                            f"smallest angle {worst:.1f}° (bar {min_angle_deg:g}°)", False))
    if max_angle_std_deg is not None and mesh.n_faces:
        checks.append(Check("angle_std", i.angle_std_deg <= max_angle_std_deg,
                            f"angle standard deviation {i.angle_std_deg:.2f}° (bar {max_angle_std_deg:g}°)", False))
    return checks


def _part(mesh: SurfaceMesh, select: np.ndarray) -> SurfaceMesh:
    f = mesh.faces[select]
    used, inv = np.unique(f, return_inverse=True)
    return SurfaceMesh._trusted(mesh.vertices[used], inv.reshape(-1, 3).astype(np.uint32), mesh.markers[select].copy(),
                                mesh.marker_table.copy())


def _closed_part(mesh: SurfaceMesh):
    """(closed part, open sheets) of ``mesh``."""
    from .sheets import find_open_sheets

    sheets = find_open_sheets(mesh)
    in_sheet = np.zeros(mesh.n_faces, dtype=bool)
    for sh in sheets:
        in_sheet[sh.faces] = True
    return _part(mesh, ~in_sheet), sheets, in_sheet


def _verify_with_sheets(mesh, reference, *, min_angle_deg, max_angle_std_deg, max_volume_change_pct,
                        max_hausdorff_pct, exempt_vertices) -> Verification:
    """:func:`verify` with open sheets allowed: the closed part as usual, each sheet on its own."""
    closed, sheets, in_sheet = _closed_part(mesh)
    i = info(mesh)  # whole mesh: non-manifold spots, orientation, every intersection
    ic = info(closed, self_intersections=False) if closed.n_faces else None
    checks: list[Check] = []
    figures: dict[str, Any] = {
        "n_vertices": i.n_vertices, "n_faces": i.n_faces, "betti": i.betti,
        "angle_min_deg": i.angle_min_deg, "angle_std_deg": i.angle_std_deg,
        "n_self_intersecting_faces": i.n_self_intersecting_faces,
    }
    figures["open_sheets"] = [sh.to_dict() for sh in sheets]
    figures["betti_closed"] = ic.betti if ic else None
    figures["volume"] = ic.volume if ic else None

    defects = []
    if i.n_nonmanifold_edges:
        defects.append(f"{i.n_nonmanifold_edges} non-manifold edges")
    if i.n_nonmanifold_vertices:
        defects.append(f"{i.n_nonmanifold_vertices} non-manifold vertices")
    if i.n_degenerate_faces or i.n_zero_area_faces:
        defects.append(f"{i.n_degenerate_faces + i.n_zero_area_faces} degenerate faces")
    if i.n_faces == 0:
        defects.append("no faces")
    n_sf = int(in_sheet.sum())
    if sheets:
        loops = sum(sh.n_boundary_loops for sh in sheets)
        what = (f"the output is not closed because of {len(sheets)} kept open sheet(s) ({n_sf} faces, "
                f"{loops} boundary loop(s)); " + (f"the other {closed.n_faces} faces form closed 2-manifolds"
                                                  if closed.n_faces else "there is no closed part"))
    else:
        what = "closed 2-manifold (no open sheet left)"
    checks.append(Check("closed", not defects, "; ".join(defects) or what, True))

    outward = ic is None or ic.volume is None or ic.volume >= 0
    oriented = i.is_orientable and i.n_inconsistently_oriented_edges == 0
    detail = ("consistently oriented, closed components outward" if oriented and outward else
              "a closed component points inward" if oriented else
              f"{i.n_inconsistently_oriented_edges} edges with inconsistently oriented faces"
              if i.is_orientable else "the surface is not orientable")
    checks.append(Check("oriented", oriented and outward, detail, True))
    n_si = i.n_self_intersecting_faces or 0
    checks.append(Check("self_intersections", n_si == 0,
                        "none (exact check)" if n_si == 0 else f"{n_si} faces intersect another face", True))

    # each sheet: manifold, oriented, intersecting nothing
    bad_faces = np.zeros(mesh.n_faces, dtype=bool)
    if n_si:
        bad_faces[np.asarray(i.self_intersecting_faces, dtype=np.int64)] = True
    words, ok = [], True
    for sh in sheets:
        si = info(_part(mesh, sh.faces), self_intersections=False)
        problems = []
        if si.n_nonmanifold_edges or si.n_nonmanifold_vertices:
            problems.append(f"{si.n_nonmanifold_edges} non-manifold edges, {si.n_nonmanifold_vertices} non-manifold "
                            "vertices")
        if not si.is_orientable or si.n_inconsistently_oriented_edges:
            problems.append("not consistently oriented")
        hit = int(bad_faces[sh.faces].sum())
        if hit:
            problems.append(f"{hit} faces intersect another face")
        ok &= not problems
        words.append(f"component {sh.component}: {sh.n_faces} faces, area {sh.area:.6g}, {sh.n_boundary_loops} "
                     f"boundary loop(s), markers {sh.markers}: "
                     + ("; ".join(problems) if problems else "manifold, oriented, no intersections"))
    checks.append(Check("open_sheets", ok, (f"{len(sheets)} kept open sheet(s): " + " | ".join(words)) if sheets
                        else "no open sheet", True))

    if reference is not None:
        rc, rsheets, _ = _closed_part(reference)
        r = info(rc, self_intersections=False) if rc.n_faces else None
        rb = r.betti if r else None
        got = ic.betti if ic else None
        figures["betti_reference"] = rb
        same = (rb == got) if (rb is not None or got is not None) else True
        checks.append(Check("topology", same,
                            (f"Betti numbers of the closed part {rb} → {got}" if not same else
                             f"Betti numbers of the closed part {got} kept" if got is not None else
                             "no closed part") + f" ({len(rsheets)} → {len(sheets)} open sheets, not counted)", True))
        lost = sorted(_marker_ids(reference) - _marker_ids(mesh))
        names = {m.id: m.name for m in reference.marker_table}
        checks.append(Check("markers", not lost,
                            "every marker kept" if not lost else
                            "lost markers " + ", ".join(f"{k} ({names[k]})" if k in names else str(k) for k in lost),
                            True))
    checks += _angle_checks(mesh, i, figures, min_angle_deg, max_angle_std_deg, exempt_vertices)
    if reference is not None:
        if max_volume_change_pct is not None:
            if r is not None and r.volume and ic is not None and ic.volume is not None:
                dv = 100.0 * (ic.volume - r.volume) / r.volume
                figures["volume_change_pct"] = dv
                checks.append(Check("volume", abs(dv) <= max_volume_change_pct,
                                    f"volume enclosed by the closed part changed by {dv:+.3f}% "
                                    f"(bar ±{max_volume_change_pct:g}%; open sheets enclose none)", False))
            else:
                figures["volume_change_pct"] = None
                checks.append(Check("volume", True, "not applicable: the reference's closed part encloses no volume",
                                    False))
        if max_hausdorff_pct is not None and mesh.n_faces and reference.n_faces:
            h = _hausdorff_pct(reference, mesh)
            figures["hausdorff_pct"] = h
            checks.append(Check("hausdorff", h <= max_hausdorff_pct,
                                f"largest distance to the reference {h:.3f}% of its bounding-box diagonal "
                                f"(bar {max_hausdorff_pct:g}%; sheets included)", False))
    return Verification(checks, figures)
