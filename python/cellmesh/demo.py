"""``make demo``: the main job on a segmentation the project makes itself.

:func:`cellmesh.datasets.spine` builds a label volume like a segmented electron tomogram of a
dendritic spine (8 nm voxels; labels 1 cytosol, 2 ER with a spine-apparatus-like swelling, 3 a PSD
layer under the head's membrane; jagged voxel surfaces, segmentation noise and floating debris).
The demo saves it as ``.npy`` with a TOML options file and runs

    cellmesh mesh spine_labels.npy --config spine.toml -o spine

which makes one closed surface per label by marching cubes, conditions them, marks the PSD on the
plasma membrane from label 3, tetrahedralizes (regions cytosol and ER, facet tags PM, ER membrane
and PSD), writes every export, report.html and provenance.json. It prints where they are.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from . import datasets
from .cli import main as cli_main

SPINE_TOML = """\
# cellmesh mesh options for the bundled spine (cellmesh mesh --print-config lists every option)
[input]
unit = "nm"                 # the label volume's voxel size is in nanometres

[labels]
voxel_size = [{vs}, {vs}, {vs}]
surfaces = {{1 = "cytosol", 2 = "ER"}}
markers = {{3 = "PSD"}}       # label 3 marks the plasma membrane (face marker 3 = PSD)

[tetmesh]
boundary_names = {{1 = "PM", 2 = "ER membrane"}}   # the automatic markers of the two surfaces

[output]
unit = "um"                 # every output in micrometres

[condition]
target_edge_length = 0.0    # automatic: 2.5 voxels ({edge:g} um here)
"""


def _dolfinx_check(xdmf: Path) -> None:
    """Read the tet mesh back with dolfinx (when installed) and say what it sees."""
    try:
        import numpy as np

        from .fenicsx import marker_names, read_xdmf

        mesh, cell_tags, facet_tags, table = read_xdmf(xdmf)
    except ImportError:
        print("   (dolfinx is not installed: skipped reading the mesh back)")
        return
    cells = {name: int((cell_tags.values == k).sum()) for name, k in marker_names(table, "regions").items()}
    facets = {name: int((facet_tags.values == k).sum()) for name, k in marker_names(table).items()}
    print(f"   dolfinx reads it: {mesh.topology.index_map(3).size_local} tets in regions {cells}; "
          f"facet tags {facets} (values {np.unique(facet_tags.values).tolist()})")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cellmesh.demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="demo-output", help="output folder (default: %(default)s)")
    p.add_argument("--voxel-size", type=float, default=8.0, help="voxel size in nm (default: %(default)s)")
    p.add_argument("--size", type=float, default=1.0, help="scale of the spine's geometry (default: %(default)s)")
    args = p.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)

    t = time.perf_counter()
    vol = datasets.spine(voxel_size=args.voxel_size, size=args.size)
    npy = vol.save(out / "spine_labels.npy")
    toml = out / "spine.toml"
    toml.write_text(SPINE_TOML.format(vs=float(args.voxel_size), edge=2.5 * args.voxel_size / 1000))
    counts = {name: int((vol.labels == k).sum()) for k, name in {**vol.names, **vol.markers}.items()}
    print(f"== made a spine label volume {vol.labels.shape} at {vol.voxel_size[0]:g} nm voxels in "
          f"{time.perf_counter() - t:.1f} s: {npy}")
    print("   voxels per label: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    print(f"   options: {toml}\n")

    mesh_dir = out / "spine"
    cmd = ["mesh", str(npy), "--config", str(toml), "-o", str(mesh_dir), "--overwrite"]
    print("$ cellmesh " + " ".join(cmd), flush=True)
    t = time.perf_counter()
    rc = cli_main(cmd)
    seconds = time.perf_counter() - t
    if rc:
        return rc
    print(f"\n== cellmesh mesh took {seconds:.1f} s")
    _dolfinx_check(mesh_dir / "dolfinx" / "mesh.xdmf")
    print(f"   tet mesh   {mesh_dir / 'dolfinx' / 'mesh.xdmf'}  (dolfinx: cellmesh.fenicsx.read_xdmf)")
    print(f"   report     {mesh_dir / 'report.html'}")
    print(f"   provenance {mesh_dir / 'provenance.json'}")
    print(f"   rerun it   cellmesh mesh --reproduce {mesh_dir / 'provenance.json'} -o {out / 'spine_again'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
