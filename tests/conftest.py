"""Shared fixtures: the real meshes of ../shared/data (skipped, with a reason, when it is absent)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"
SURFACE_FORMATS = {"obj", "off", "ply", "stl"}


def shared_surface_meshes() -> list[dict]:
    """Rows of MANIFEST.tsv that are surface meshes in a native format."""
    manifest = SHARED_DATA / "MANIFEST.tsv"
    if not manifest.exists():
        return []
    with manifest.open() as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    return [r for r in rows if r["format"] in SURFACE_FORMATS and r["category"] != "sidecar"]


def shared_params():
    rows = shared_surface_meshes()
    if not rows:
        return [pytest.param(None, marks=pytest.mark.skip(reason=f"{SHARED_DATA} is absent: real-mesh tests skipped"))]
    return [pytest.param(r, id=r["local_path"]) for r in rows]


def shared_path(rel: str) -> Path:
    p = SHARED_DATA / rel
    if not p.exists():
        pytest.skip(f"{p} is absent (../shared/data not laid out beside the repo)")
    return p
