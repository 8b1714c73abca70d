"""Named conditioning recipes: fixed sequences of conditioning steps.

``gamer`` is BlendGAMer's usual recipe (as the GAMer 2 tutorials run it): smooth 15 iterations;
decimate by edge length (rate 1.5, 5 iterations); smooth 15; decimate by edge length (rate 1.0,
5 iterations); smooth 20; normal smoothing with K = 1. cellmesh first orients the faces
consistently (outward), which GAMer leaves to the user; on a consistently oriented outward mesh
that step changes nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

from . import conditioning
from .conditioning import Conditioned
from .exceptions import InvalidArgumentError
from .mesh import SurfaceMesh

__all__ = ["RECIPES", "Step", "StepRecord", "ConditionReport", "run_recipe"]


@dataclass(frozen=True)
class Step:
    """One step of a recipe: a conditioning function name and its keyword options."""

    operation: str
    options: dict[str, Any] = field(default_factory=dict)


RECIPES: dict[str, tuple[Step, ...]] = {
    "gamer": (
        Step("orient", {}),
        Step("smooth", {"iterations": 15}),
        Step("decimate", {"edge_length_ratio": 1.5, "iterations": 5}),
        Step("smooth", {"iterations": 15}),
        Step("decimate", {"edge_length_ratio": 1.0, "iterations": 5}),
        Step("smooth", {"iterations": 20}),
        Step("smooth_normals", {"k": 1.0}),
    ),
}


@dataclass(frozen=True)
class StepRecord:
    """What one step did: its name, options, report and wall time in seconds."""

    operation: str
    options: dict[str, Any]
    report: Any
    seconds: float


@dataclass(frozen=True)
class ConditionReport:
    """What a recipe did, step by step."""

    recipe: str
    steps: list[StepRecord]
    marker_regions_before: dict = field(default_factory=dict)  #: {id: RegionStats} of the input
    marker_regions_after: dict = field(default_factory=dict)  #: {id: RegionStats} of the output

    @property
    def seconds(self) -> float:
        return sum(s.seconds for s in self.steps)


def run_recipe(
    mesh: SurfaceMesh,
    recipe: str,
    *,
    on_step: Callable[[int, int, Step], None] | None = None,
) -> Conditioned:
    """Run the named recipe (see :data:`RECIPES`). ``on_step(i, n, step)`` is called before each step."""
    try:
        steps = RECIPES[recipe]
    except KeyError:
        raise InvalidArgumentError(f"unknown recipe {recipe!r}; known: {', '.join(RECIPES)}") from None
    records = []
    start = mesh
    for i, step in enumerate(steps):
        if on_step:
            on_step(i, len(steps), step)
        t = time.perf_counter()
        mesh, report = getattr(conditioning, step.operation)(mesh, **step.options)
        records.append(StepRecord(step.operation, dict(step.options), report, time.perf_counter() - t))
    from .marking import marker_regions

    return Conditioned(mesh, ConditionReport(recipe, records, marker_regions(start), marker_regions(mesh)))
