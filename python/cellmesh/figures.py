"""PNG figures of per-vertex fields on surface meshes, drawn headless with Pillow only.

:func:`render_field` draws a mesh coloured by a vertex field (flat-shaded triangles, painter's
order, back faces culled, 2× supersampled) with a colour bar that names the field and its units.
The colour range is clipped to percentiles of the values (5–95 by default, as in the GAMer 2
paper's curvature figures); values beyond are drawn in the end colours and the bar says so.
:func:`curvature_comparison` is the paper's Fig. S1: MDSB and jets on the same mesh in one colour
scale, and a histogram of their per-vertex difference.

The view looks along the mesh's direction of least extent (its thinnest principal axis), so a
flat cell is seen face-on; pass ``view`` to choose another direction.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .exceptions import InvalidArgumentError, MissingDependencyError
from .io.atomic import atomic_path
from .mesh import SurfaceMesh

__all__ = ["render_field", "curvature_comparison", "colormap", "clip_range"]

# viridis, sampled at 9 points (perceptually uniform, readable in grey)
_VIRIDIS = np.array([
    [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], dtype=np.float64) / 255.0
# blue–white–red for signed differences
_DIVERGING = np.array([[59, 76, 192], [141, 176, 254], [221, 221, 221], [244, 154, 123], [180, 4, 38]],
                      dtype=np.float64) / 255.0


def _pil():
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError:
        raise MissingDependencyError("PNG figures need Pillow: pip install pillow") from None
    return Image, ImageDraw, ImageFont


def colormap(t: np.ndarray, name: str = "viridis") -> np.ndarray:
    """RGB in [0, 1] for ``t`` in [0, 1] (clipped): ``"viridis"`` or ``"diverging"``."""
    table = {"viridis": _VIRIDIS, "diverging": _DIVERGING}.get(name)
    if table is None:
        raise InvalidArgumentError(f"unknown colormap {name!r}: 'viridis' or 'diverging'")
    t = np.clip(np.nan_to_num(np.asarray(t, dtype=np.float64), nan=0.5), 0.0, 1.0) * (len(table) - 1)
    i = np.minimum(t.astype(np.int64), len(table) - 2)
    f = (t - i)[..., None]
    return table[i] * (1 - f) + table[i + 1] * f


def clip_range(values: np.ndarray, clip: tuple[float, float] = (5.0, 95.0)) -> tuple[float, float]:
    """The ``clip`` percentiles of the finite values (a tiny symmetric range if they coincide)."""
    lo_p, hi_p = clip
    if not (0 <= lo_p < hi_p <= 100):
        raise InvalidArgumentError(f"clip percentiles must satisfy 0 <= low < high <= 100, got {clip}")
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return -1.0, 1.0
    lo, hi = np.percentile(v, [lo_p, hi_p])
    if hi - lo <= 1e-12 * max(abs(lo), abs(hi), 1e-300):
        d = max(abs(lo) * 1e-3, 1e-12)
        lo, hi = lo - d, hi + d
    return float(lo), float(hi)


def _font(ImageFont, size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: fixed bitmap font
        return ImageFont.load_default()


def _view_basis(vertices: np.ndarray, view) -> np.ndarray:
    """Rows: screen x, screen y (up), towards the viewer."""
    if view is None:
        c = vertices - vertices.mean(axis=0)
        _, vecs = np.linalg.eigh(c.T @ c if len(c) else np.eye(3))
        d = vecs[:, 0]  # least extent
        # look from the side with more positive coordinates for a stable choice
        d = d * (1 if d[np.argmax(np.abs(d))] > 0 else -1)
        up_hint = vecs[:, 1]
    else:
        d = np.asarray(view, dtype=np.float64)
        if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
            raise InvalidArgumentError(f"view must be a non-zero 3-vector, got {view!r}")
        d = d / np.linalg.norm(d)
        up_hint = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(up_hint, d)
    x /= np.linalg.norm(x)
    y = np.cross(d, x)
    return np.stack([x, y, d])


def _draw_mesh(draw, vertices, faces, face_rgb, basis, box, scale_px, center):
    """Painter's algorithm into ``box`` = (x0, y0, x1, y1) of the (supersampled) image."""
    p = (vertices - center) @ basis.T
    f = faces.astype(np.int64)
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    n = np.cross(b - a, c - a)
    ln = np.linalg.norm(n, axis=1)
    front = n[:, 2] > 0
    shade = np.where(ln > 0, np.abs(n[:, 2]) / np.where(ln > 0, ln, 1), 1.0)
    light = 0.3 + 0.7 * shade
    depth = (a[:, 2] + b[:, 2] + c[:, 2]) / 3
    order = np.flatnonzero(front)
    order = order[np.argsort(depth[order], kind="stable")]
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    sx = cx + p[:, 0] * scale_px
    sy = cy - p[:, 1] * scale_px
    rgb = np.clip(face_rgb * light[:, None] * 255, 0, 255).astype(np.uint8)
    for k in order.tolist():
        i, j, m = f[k]
        col = tuple(rgb[k].tolist())
        draw.polygon([(sx[i], sy[i]), (sx[j], sy[j]), (sx[m], sy[m])], fill=col, outline=col)


def _colorbar(draw, font, box, lo, hi, cmap, label, clipped):
    x0, y0, x1, y1 = box
    h = y1 - y0
    t = np.linspace(1, 0, int(h))
    cols = (colormap(t, cmap) * 255).astype(np.uint8)
    for r, col in enumerate(cols):
        draw.line([(x0, y0 + r), (x1, y0 + r)], fill=tuple(col.tolist()))
    draw.rectangle([x0, y0, x1, y1], outline=(0, 0, 0))
    for q in np.linspace(0, 1, 5):
        y = y1 - q * h
        v = lo + q * (hi - lo)
        draw.line([(x1, y), (x1 + 8, y)], fill=(0, 0, 0), width=2)
        txt = f"{v:.3g}"
        if clipped and q == 1:
            txt = ">= " + txt
        if clipped and q == 0:
            txt = "<= " + txt
        draw.text((x1 + 12, y - 12), txt, fill=(0, 0, 0), font=font)
    width = draw.textlength(label, font=font) if hasattr(draw, "textlength") else 10 * len(label)
    draw.text((max(10, min(x0 - 10, draw.im.size[0] - width - 10)), y0 - 44), label, fill=(0, 0, 0), font=font)


def _face_colors(faces, values, lo, hi, cmap):
    t = (np.asarray(values, dtype=np.float64) - lo) / (hi - lo)
    return colormap(t[faces.astype(np.int64)].mean(axis=1), cmap)


def _save(img, path: Path, size) -> Path:
    img = img.resize(size, resample=1)  # LANCZOS = 1: anti-aliasing from the 2x supersampling
    path = Path(path)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")
    return path


def _check_field(mesh: SurfaceMesh, values) -> np.ndarray:
    if not isinstance(mesh, SurfaceMesh):
        raise InvalidArgumentError(f"figures draw a SurfaceMesh, got {type(mesh).__name__}")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (mesh.n_vertices,):
        raise InvalidArgumentError(f"values must have shape ({mesh.n_vertices},), got {v.shape}")
    return v


def render_field(
    mesh: SurfaceMesh,
    values,
    path: str | os.PathLike,
    *,
    label: str = "mean curvature",
    units: str = "1/length",
    clip: tuple[float, float] = (5.0, 95.0),
    cmap: str = "viridis",
    view=None,
    size: tuple[int, int] = (900, 700),
    title: str | None = None,
) -> Path:
    """Write a PNG of ``mesh`` coloured by the per-vertex ``values`` with a colour bar.

    ``values`` has shape (n_vertices,); the colour range is the ``clip`` percentiles; ``label``
    and ``units`` are written on the colour bar (``"mean curvature [1/µm]"``). Returns the path.
    """
    Image, ImageDraw, ImageFont = _pil()
    v = _check_field(mesh, values)
    lo, hi = clip_range(v, clip)
    W, H = size[0] * 2, size[1] * 2
    img = Image.new("RGB", (W, H), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    font = _font(ImageFont, 26)
    basis = _view_basis(mesh.vertices, view)
    box = (20, 90 if title else 30, int(W * 0.78), H - 30)
    _draw_panel(draw, mesh, v, basis, box, lo, hi, cmap)
    clipped = bool((v < lo).any() or (v > hi).any())
    _colorbar(draw, font, (int(W * 0.82), int(H * 0.18), int(W * 0.86), int(H * 0.88)), lo, hi, cmap,
              f"{label} [{units}]", clipped)
    if title:
        draw.text((30, 24), title, fill=(0, 0, 0), font=_font(ImageFont, 32))
    draw.text((30, H - 40), f"colour range: {clip[0]:g} to {clip[1]:g} percentiles", fill=(90, 90, 90), font=font)
    return _save(img, Path(path), size)


def _draw_panel(draw, mesh, v, basis, box, lo, hi, cmap):
    if mesh.n_faces == 0:
        return
    used = np.unique(mesh.faces)
    pts = mesh.vertices[used]
    center = (pts.min(axis=0) + pts.max(axis=0)) / 2
    q = (pts - center) @ basis.T
    ext = np.maximum(np.abs(q[:, :2]).max(axis=0), 1e-300)
    scale_px = 0.95 * min((box[2] - box[0]) / 2 / ext[0], (box[3] - box[1]) / 2 / ext[1])
    _draw_mesh(draw, mesh.vertices, mesh.faces, _face_colors(mesh.faces, v, lo, hi, cmap), basis, box,
               scale_px, center)


def curvature_comparison(
    mesh: SurfaceMesh,
    path: str | os.PathLike,
    *,
    field: str = "mean",
    clip: tuple[float, float] = (5.0, 95.0),
    length_unit: str = "length",
    jets_options: dict | None = None,
    mdsb_options: dict | None = None,
    bins: int = 60,
    view=None,
    size: tuple[int, int] = (1500, 560),
) -> dict:
    """GAMer 2's Fig. S1 for ``mesh``: MDSB and jets side by side (one colour scale, clipped to
    the ``clip`` percentiles of both) and a histogram of ``MDSB − jets`` per vertex.

    ``length_unit`` names the mesh's length unit on the colour bar and the histogram axis
    (``"µm"`` gives ``1/µm``, ``1/µm^2`` for Gaussian curvature). Writes the PNG and returns the
    difference statistics: ``{"median", "mean", "std", "p5", "p95", "max_abs", "correlation"}``
    of ``MDSB − jets`` (in the field's unit).
    """
    from .curvature import FIELDS, curvature

    if field not in FIELDS:
        raise InvalidArgumentError(f"unknown curvature field {field!r}; choose one of {', '.join(FIELDS)}")
    Image, ImageDraw, ImageFont = _pil()
    a = curvature(mesh, method="mdsb", **(mdsb_options or {})).field(field)
    b = curvature(mesh, method="jets", **(jets_options or {})).field(field)
    diff = a - b
    lo, hi = clip_range(np.concatenate([a, b]), clip)
    W, H = size[0] * 2, size[1] * 2
    img = Image.new("RGB", (W, H), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    font = _font(ImageFont, 26)
    big = _font(ImageFont, 32)
    basis = _view_basis(mesh.vertices, view)
    pw = int(W * 0.30)
    unit = FIELDS[field].replace("L", length_unit)
    for k, (name, vals) in enumerate((("MDSB", a), ("JETS", b))):
        x0 = 10 + k * pw
        _draw_panel(draw, mesh, vals, basis, (x0, 80, x0 + pw - 20, H - 40), lo, hi, "viridis")
        draw.text((x0 + 20, 20), f"{name}: {field}", fill=(0, 0, 0), font=big)
    clipped = bool(((a < lo) | (a > hi) | (b < lo) | (b > hi)).any())
    _colorbar(draw, font, (2 * pw + 20, int(H * 0.2), 2 * pw + 50, int(H * 0.85)), lo, hi, "viridis",
              f"[{unit}]", clipped)
    # histogram of the difference
    hx0, hy0, hx1, hy1 = 2 * pw + 230, 100, W - 40, H - 110
    finite = diff[np.isfinite(diff)]
    d_lo, d_hi = np.percentile(finite, [0.5, 99.5]) if finite.size else (-1.0, 1.0)
    if d_hi <= d_lo:
        d_lo, d_hi = d_lo - 1e-12, d_hi + 1e-12
    counts, edges = np.histogram(np.clip(finite, d_lo, d_hi), bins=bins, range=(d_lo, d_hi))
    top = max(int(counts.max()), 1)
    bw = (hx1 - hx0) / bins
    for i, cnt in enumerate(counts.tolist()):
        h = (hy1 - hy0) * cnt / top
        mid = (edges[i] + edges[i + 1]) / 2
        col = tuple((colormap(np.array([0.5 + 0.5 * mid / max(abs(d_lo), abs(d_hi))]), "diverging")[0] * 255)
                    .astype(int).tolist())
        draw.rectangle([hx0 + i * bw, hy1 - h, hx0 + (i + 1) * bw - 1, hy1], fill=col, outline=(60, 60, 60))
    draw.line([(hx0, hy1), (hx1, hy1)], fill=(0, 0, 0), width=2)
    draw.line([(hx0, hy0), (hx0, hy1)], fill=(0, 0, 0), width=2)
    for q in np.linspace(0, 1, 5):
        x = hx0 + q * (hx1 - hx0)
        draw.line([(x, hy1), (x, hy1 + 8)], fill=(0, 0, 0), width=2)
        draw.text((x - 30, hy1 + 12), f"{d_lo + q * (d_hi - d_lo):.2g}", fill=(0, 0, 0), font=font)
    draw.text((hx0 - 60, hy0 - 10), f"{top}", fill=(0, 0, 0), font=font)
    draw.text((hx0, 20), f"MDSB - JETS ({field}) [{unit}]", fill=(0, 0, 0), font=big)
    stats = {
        "median": float(np.median(finite)) if finite.size else 0.0,
        "mean": float(finite.mean()) if finite.size else 0.0,
        "std": float(finite.std()) if finite.size else 0.0,
        "p5": float(np.percentile(finite, 5)) if finite.size else 0.0,
        "p95": float(np.percentile(finite, 95)) if finite.size else 0.0,
        "max_abs": float(np.abs(finite).max()) if finite.size else 0.0,
        "correlation": float(np.corrcoef(a, b)[0, 1]) if len(a) > 1 and a.std() > 0 and b.std() > 0 else 1.0,
    }
    draw.text((hx0 + 10, hy0 + 10), f"median {stats['median']:.3g}, std {stats['std']:.3g}\n"
              f"correlation {stats['correlation']:.3f}", fill=(0, 0, 0), font=font)
    draw.text((hx0, H - 50), f"{len(diff)} vertices; range 0.5 to 99.5 percentiles", fill=(90, 90, 90), font=font)
    _save(img, Path(path), size)
    return stats
