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

Open sheets (open components that enclose no volume, such as a membrane traced as one layer) are
dropped by default (``open_sheets="drop"``: the output is closed) and refused with
``open_sheets="refuse"``. ``open_sheets="keep"`` keeps them through the whole path: after repair,
:func:`cellmesh.sheets.prepare_sheets` removes their own self-intersections and trims them back to
a small clearance where they reach a closed surface; remesh remeshes them with their open
boundary as a constrained curve; verify checks the closed part as usual and the sheets for being
manifold, oriented and free of intersections, and says that the output is not closed because of
them. :func:`cellmesh.tetmesh` embeds such a sheet as internal facets.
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
    open_sheets : str
        The mode used: ``"drop"``, ``"keep"`` or ``"refuse"``.
    sheets : SheetPreparation or None
        With ``open_sheets="keep"`` and sheets present: what :func:`~cellmesh.sheets.prepare_sheets`
        did to them after repair (self-intersections removed, area trimmed at closed surfaces).
    """

    repaired: SurfaceMesh
    repair: Any
    remesh: Any
    verification: Verification
    target_edge_length: float
    tolerance: float
    seconds: dict[str, float] = field(default_factory=dict)
    open_sheets: str = "drop"
    sheets: Any = None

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
    open_sheets: str = "drop",
    sheet_gap: float = 0.02,
):
    """The default pipeline behind :func:`cellmesh.condition`; see the module documentation.

    ``open_sheets`` is ``"drop"`` (default), ``"keep"`` or ``"refuse"``; ``sheet_gap`` the clearance
    (mean edge lengths of the sheets) kept sheets keep from closed surfaces. For compatibility,
    ``repair_options={"open_sheets": "keep"}`` with the default mode means ``"refuse"``.
    """
    from .conditioning import Conditioned
    from .remeshing import remesh
    from .repairing import repair

    seconds: dict[str, float] = {}

    def stage(i: int, name: str) -> float:
        if on_stage:
            on_stage(i, len(STAGES), name)
        return time.perf_counter()

    if open_sheets not in ("drop", "keep", "refuse"):
        raise InvalidArgumentError(f"open_sheets must be 'drop', 'keep' or 'refuse', not {open_sheets!r}")
    repair_options = dict(repair_options or {})
    if open_sheets == "drop" and repair_options.get("open_sheets") == "keep":
        open_sheets = "refuse"  # the older spelling of --refuse-open-sheets
    repair_options["open_sheets"] = "drop" if open_sheets == "drop" else "keep"

    t = stage(0, "repair")
    repaired, repair_report = repair(mesh, **repair_options)
    sheets = [s for s in repair_report.open_sheets if not s["dropped"]]
    if sheets and open_sheets == "refuse":
        big = max(sheets, key=lambda s: s["area"])
        raise InvalidMeshError(
            f"{len(sheets)} open sheet(s) enclose no volume (the largest: {big['n_faces']} faces, area "
            f"{big['area']:.4g}), so no closed surface can be made from them without inventing a volume; "
            "open_sheets='drop' (the default) drops them and conditions the rest, open_sheets='keep' "
            "(--keep-sheets) keeps them open")
    sheet_report = None
    if sheets:
        from .sheets import prepare_sheets

        faces = np.concatenate([np.asarray(s["faces"], dtype=np.int64) for s in sheets])
        repaired, sheet_report = prepare_sheets(repaired, faces, gap=sheet_gap)
    seconds["repair"] = time.perf_counter() - t
    if repaired.n_faces == 0:
        raise InvalidMeshError("nothing is left after repair: the input has no closed surface (only open sheets "
                               "that enclose no volume, or components too small to keep); open_sheets='keep' "
                               "(--keep-sheets) keeps open sheets")

    t = stage(1, "remesh")
    tol = resolve_tolerance(tolerance, repaired)
    out, remesh_report = remesh(repaired, target_edge_length=target_edge_length, adaptive=adaptive,
                                tolerance=tol, **(remesh_options or {}))
    if sheet_report is not None:
        # folds of a sheet the remesh left: cut out and refilled within the sheet
        from dataclasses import replace

        from .sheets import untangle_sheets

        out, n_untangled = untangle_sheets(out)
        sheet_report = replace(sheet_report, pairs_untangled_after_remesh=n_untangled)
    seconds["remesh"] = time.perf_counter() - t

    t = stage(2, "verify")
    diag = bounding_box_diagonal(repaired)
    verification = verify(
        out, repaired,
        max_angle_std_deg=None if adaptive else 6.0,
        max_hausdorff_pct=100.0 * tol / diag if diag > 0 else None,
        exempt_vertices=getattr(remesh_report, "exempt_vertices", None),
        allow_open_sheets=open_sheets == "keep",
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
              "open_sheets='keep' (cellmesh condition --keep-sheets) keeps open sheets, but the output is "
              "then not closed",
            required=False))
    seconds["verify"] = time.perf_counter() - t
    report = PipelineReport(repaired, repair_report, remesh_report, verification,
                            float(getattr(remesh_report, "target_edge_length", target_edge_length or 0.0)),
                            tol, seconds, open_sheets, sheet_report)
    if strict:
        verification.raise_if_failed()
    return Conditioned(out, report)
