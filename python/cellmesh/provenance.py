"""Provenance: what made an output, so that it can be checked and made again.

A provenance record (``provenance.json`` beside every output of ``cellmesh mesh``) holds

- ``cellmesh``: the version and the git commit of the source tree (``None`` outside a checkout);
- ``parameters``: every option of the job, defaults included;
- ``inputs``: path, size and sha256 of every input file;
- ``dependencies``: versions of the libraries that shape the result (numpy, scipy, scikit-image,
  tetgen, h5py, meshio, tifffile, mrcfile, pillow); ``platform``: Python, OS, machine;
- ``timings`` (seconds per step), ``created`` (UTC time) and ``command``.

Mesh files embed only the *stable* part (:func:`stable_part`: version, commit, parameters, input
names and hashes, dependencies), never timings or dates, so that rerunning a job gives
byte-identical meshes.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

__all__ = ["sha256_file", "git_commit", "dependency_versions", "platform_info", "stable_part", "to_json",
           "STABLE_KEYS", "DEPENDENCIES", "utc_now"]

#: distributions whose versions are recorded
DEPENDENCIES = ("numpy", "scipy", "scikit-image", "tetgen", "h5py", "meshio", "tifffile", "mrcfile", "pillow")

#: keys of a provenance record that do not change between identical runs
STABLE_KEYS = ("format", "cellmesh", "parameters", "inputs", "dependencies")


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def git_commit(start: str | os.PathLike | None = None) -> str | None:
    """The commit of the git checkout holding cellmesh's sources (with ``+dirty`` when it has
    uncommitted changes to tracked files), or ``None`` when cellmesh is not run from a checkout."""
    here = Path(start) if start else Path(__file__).resolve().parent
    try:
        top = subprocess.run(["git", "-C", str(here), "rev-parse", "--show-toplevel", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        if top.returncode != 0:
            return None
        root, commit = top.stdout.split()[:2]
        if not (Path(root) / "crates" / "cellmesh-core").is_dir():  # installed inside someone else's repository
            return None
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        if dirty.returncode == 0 and dirty.stdout.strip():
            commit += "+dirty"
        return commit
    except (OSError, subprocess.SubprocessError, ValueError):
        return None


def dependency_versions() -> dict[str, str | None]:
    from importlib import metadata

    out: dict[str, str | None] = {}
    for name in DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def platform_info() -> dict[str, Any]:
    return {"python": sys.version.split()[0], "implementation": platform.python_implementation(),
            "system": platform.system(), "release": platform.release(), "machine": platform.machine(),
            "cpu_count": os.cpu_count()}


def utc_now() -> str:
    return datetime.now(timezone.utc).replace(microsecond=0).isoformat()


def stable_part(record: dict[str, Any]) -> dict[str, Any]:
    """The part of a provenance record that identical runs share (what mesh files embed): input
    paths are reduced to their file names, so a rerun from elsewhere embeds the same bytes."""
    out = {k: record[k] for k in STABLE_KEYS if k in record}
    if "inputs" in out:
        out["inputs"] = [{"name": Path(i["path"]).name, "sha256": i["sha256"]} for i in out["inputs"]]
    return out


def to_json(record: dict[str, Any], *, indent: int | None = 1) -> str:
    """Deterministic JSON (sorted keys, no NaN)."""
    return json.dumps(record, indent=indent, sort_keys=True, allow_nan=False, ensure_ascii=False)
