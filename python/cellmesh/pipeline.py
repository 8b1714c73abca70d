"""The default one-shot pipeline: repair → remesh → verify.

:func:`condition` (without ``recipe``) turns a raw segmentation mesh into a simulation-ready surface:

1. :func:`~cellmesh.repair` welds, stitches, removes degenerate and duplicate faces, splits
   non-manifold edges and vertices, orients outward, drops tiny components, fills holes and removes
   self-intersections. Its output is *the repaired input*, the reference for everything after.
2. :func:`~cellmesh.remesh` remeshes it isotropically (or curvature-adaptively) within a distance
   tolerance of the repaired input, keeping marker boundaries, and raises the minimum angle.
3. :func:`~cellmesh.verify` checks the result: closed 2-manifold, consistently oriented, no
   self-intersections, Betti numbers and markers of the repaired input kept (required), and the
   quality bar (minimum angle, angle spread, volume, distance; reported).

A non-orientable input (a Möbius strip) cannot become a closed oriented surface and is refused by the
repair step with one clear message.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .algorithms import bounding_box_diagonal
from .exceptions import InvalidArgumentError, InvalidMeshError
from .mesh import SurfaceMesh
from .verification import Check, Verification, verify

__all__ = ["PipelineReport", "run_pipeline", "resolve_tolerance", "STAGES"]

STAGES = ("repair", "remesh", "verify")


@dataclass(frozen=True)
class PipelineReport:
    """What :func:`cellmesh.condition` did (default pipeline).

    Attributes
    ----------
    repaired : SurfaceMesh
        The repaired input: the reference the remeshed surface is verified against.
    repair, remesh : RepairReport, RemeshReport
        The reports of the two stages.
    verification : Verification
        Every check, passed or failed, in plain words.
    target_edge_length, tolerance : float
        The values used (mesh length units).
    seconds : dict[str, float]
        Wall time per stage.
    """

    repaired: SurfaceMesh
    repair: Any
    remesh: Any
    verification: Verification
    target_edge_length: float
    tolerance: float
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def repaired_betti(self):
        """Betti numbers of the repaired input (``None`` when undefined)."""
        b = self.repair.after.get("betti")
        return None if b is None else list(b)

    @property
    def marker_regions_before(self) -> dict:
        """``{id: RegionStats}`` of the input (before repair): faces, area, boundary length."""
        return self.repair.marker_regions_before

    @property
    def marker_regions_after(self) -> dict:
        """``{id: RegionStats}`` of the conditioned surface."""
        return self.remesh.marker_regions_after

    @property
    def total_seconds(self) -> float:
        return sum(self.seconds.values())


def resolve_tolerance(tolerance: float | str | None, mesh: SurfaceMesh) -> float:
    """An absolute tolerance from ``tolerance``: a length, a string ``"0.5%"`` (percent of the
    bounding-box diagonal of ``mesh``), or ``None`` (0.5% of the diagonal)."""
    if tolerance is None:
        return 0.005 * bounding_box_diagonal(mesh)
    if isinstance(tolerance, str):
        s = tolerance.strip()
        try:
            if s.endswith("%"):
                value = float(s[:-1]) / 100.0 * bounding_box_diagonal(mesh)
            else:
                value = float(s)
        except ValueError:
            raise InvalidArgumentError(
                f"tolerance {tolerance!r} is neither a length nor a percentage like '0.5%'") from None
    else:
        value = float(tolerance)
    if not np.isfinite(value) or value <= 0:
        raise InvalidArgumentError(f"tolerance must be positive, got {tolerance!r}")
    return value


def run_pipeline(
    mesh: SurfaceMesh,
    *,
    target_edge_length: float | None = None,
    adaptive: bool = False,
    tolerance: float | str | None = None,
    repair_options: dict[str, Any] | None = None,
    remesh_options: dict[str, Any] | None = None,
    strict: bool = True,
    on_stage: Callable[[int, int, str], None] | None = None,
):
    """The default pipeline behind :func:`cellmesh.condition`; see the module documentation."""
    from .conditioning import Conditioned
    from .remeshing import remesh
    from .repairing import repair

    seconds: dict[str, float] = {}

    def stage(i: int, name: str) -> float:
        if on_stage:
            on_stage(i, len(STAGES), name)
        return time.perf_counter()

    t = stage(0, "repair")
    repaired, repair_report = repair(mesh, **{"open_sheets": "drop", **(repair_options or {})})
    seconds["repair"] = time.perf_counter() - t
    sheets = [s for s in repair_report.open_sheets if not s["dropped"]]
    if sheets:
        big = max(sheets, key=lambda s: s["area"])
        raise InvalidMeshError(
            f"{len(sheets)} open sheet(s) enclose no volume (the largest: {big['n_faces']} faces, area "
            f"{big['area']:.4g}), so no closed surface can be made from them without inventing a volume; "
            "leave open_sheets='drop' (the default) to drop them and condition the rest")
    if repaired.n_faces == 0:
        raise InvalidMeshError("nothing is left after repair: the input has no closed surface (only open sheets "
                               "that enclose no volume, or components too small to keep)")

    t = stage(1, "remesh")
    tol = resolve_tolerance(tolerance, repaired)
    out, remesh_report = remesh(repaired, target_edge_length=target_edge_length, adaptive=adaptive,
                                tolerance=tol, **(remesh_options or {}))
    seconds["remesh"] = time.perf_counter() - t

    t = stage(2, "verify")
    diag = bounding_box_diagonal(repaired)
    verification = verify(
        out, repaired,
        max_angle_std_deg=None if adaptive else 6.0,
        max_hausdorff_pct=100.0 * tol / diag if diag > 0 else None,
        exempt_vertices=getattr(remesh_report, "exempt_vertices", None),
    )
    # markers of the input that repair removed with the open sheets or tiny pieces it dropped:
    # the required `markers` check compares with the repaired input, so say so here (not required:
    # dropping what encloses no volume is the documented default)
    lost = sorted(set(np.unique(mesh.markers).tolist()) - set(np.unique(repaired.markers).tolist()) - {0})
    if lost:
        names = {m.id: m.name for m in mesh.marker_table}
        verification.checks.append(Check(
            "input_markers_kept", False,
            "repair dropped every face of marker(s) " + ", ".join(
                f"{k} ({names[k]})" if k in names else str(k) for k in lost)
            + " (open sheets enclosing no volume, or pieces below min_component_area); "
              "repair_options={'open_sheets': 'keep'} keeps open sheets, but the output is then not closed",
            required=False))
    seconds["verify"] = time.perf_counter() - t
    report = PipelineReport(repaired, repair_report, remesh_report, verification,
                            float(getattr(remesh_report, "target_edge_length", target_edge_length or 0.0)),
                            tol, seconds)
    if strict:
        verification.raise_if_failed()
    return Conditioned(out, report)
