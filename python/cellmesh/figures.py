"""PNG figures drawn headless with Pillow alone (no matplotlib, no OpenGL, no display).

One renderer serves every figure of the package: :class:`Figure` is a white canvas drawn at twice
its size and downsampled (which smooths the edges), with shaded renders of triangle meshes,
histograms, legends and colour bars; ``report.html`` (:mod:`cellmesh.htmlreport`) embeds its PNGs
as ``data:`` URIs, and the curvature figures below write them to files.

Renders are orthographic: faces are drawn far to near (painter's algorithm) and shaded by a head
light (Lambert). Faces seen from behind (through a hole, or flipped) are drawn darker, or left out
(``back="hidden"``, for figures whose colours carry values). Text is ASCII (Pillow's built-in font
has no µ).

:func:`render_field` draws a mesh coloured by a vertex field with a colour bar that names the field
and its units. The colour range is clipped to percentiles of the values (5–95 by default, as in the
GAMer 2 paper's curvature figures); values beyond are drawn in the end colours and the bar ends in
arrow heads. :func:`curvature_comparison` is the paper's Fig. S1: MDSB and jets on the same mesh in
one colour scale, and a histogram of their per-vertex difference. These look along the mesh's
direction of least extent (its thinnest principal axis), so a flat cell is seen face-on; pass
``view`` to choose another direction.
"""

from __future__ import annotations

import base64
import functools
import io
import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from .exceptions import InvalidArgumentError, MissingDependencyError
from .io.atomic import atomic_path
from .mesh import SurfaceMesh

__all__ = ["render_field", "curvature_comparison", "colormap", "clip_range"]

PALETTE = [(78, 121, 167), (242, 142, 43), (225, 87, 89), (118, 183, 178), (89, 161, 79), (237, 201, 72),
           (176, 122, 161), (255, 157, 167), (156, 117, 95)]
UNMARKED = (200, 200, 200)
# viridis sampled at 10 points (perceptually uniform, readable in grey), and blue–white–red for
# signed differences; RGB 0..255
_COLORMAPS = {
    "viridis": np.array([[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142],
                         [31, 158, 137], [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37]], float),
    "diverging": np.array([[59, 76, 192], [141, 176, 254], [221, 221, 221], [244, 154, 123], [180, 4, 38]], float),
}
SS = 2  # supersampling


def _pil():
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError:
        raise MissingDependencyError("PNG figures need Pillow: pip install pillow") from None
    return Image, ImageDraw, ImageFont


def rgb255(t: np.ndarray, name: str = "viridis") -> np.ndarray:
    """:func:`colormap` in RGB 0..255 (what :meth:`Figure.render` takes)."""
    table = _COLORMAPS.get(name)
    if table is None:
        raise InvalidArgumentError(f"unknown colormap {name!r}: 'viridis' or 'diverging'")
    t = np.clip(np.nan_to_num(np.asarray(t, dtype=np.float64), nan=0.5), 0.0, 1.0) * (len(table) - 1)
    i = np.minimum(t.astype(np.int64), len(table) - 2)
    f = (t - i)[..., None]
    return table[i] * (1 - f) + table[i + 1] * f


def colormap(t: np.ndarray, name: str = "viridis") -> np.ndarray:
    """RGB in [0, 1] for ``t`` in [0, 1] (clipped; NaN is the middle): ``"viridis"`` or ``"diverging"``."""
    return rgb255(t, name) / 255.0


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


@functools.lru_cache(maxsize=None)
def _font(size: int):
    """Pillow's built-in font at ``size`` pixels of the (supersampled) canvas."""
    ImageFont = _pil()[2]
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: fixed bitmap font
        return ImageFont.load_default()


def _basis(toward: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    """Rows: screen right, screen up, toward the viewer (unit ``toward``; ``up_hint`` not parallel)."""
    right = np.cross(up_hint, toward)
    if np.linalg.norm(right) < 1e-9:
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(toward, right), toward])


def look(elev: float, azim: float) -> np.ndarray:
    """The view basis (rows: screen right, screen up, toward the viewer) of a camera at (elev, azim) degrees."""
    e, a = math.radians(elev), math.radians(azim)
    toward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    return _basis(toward, np.array([0.0, 0.0, 1.0]))


def view_basis(vertices: np.ndarray, view=None) -> np.ndarray:
    """The view basis looking along ``view`` (a 3-vector), or by default along the direction of
    least extent of ``vertices`` (their thinnest principal axis), from its positive side."""
    if view is None:
        c = vertices - vertices.mean(axis=0)
        _, vecs = np.linalg.eigh(c.T @ c if len(c) else np.eye(3))
        d = vecs[:, 0]  # least extent
        # look from the side with more positive coordinates for a stable choice
        d = d * (1 if d[np.argmax(np.abs(d))] > 0 else -1)
        return _basis(d, vecs[:, 1])
    d = np.asarray(view, dtype=np.float64)
    if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
        raise InvalidArgumentError(f"view must be a non-zero 3-vector, got {view!r}")
    d = d / np.linalg.norm(d)
    return _basis(d, np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([0.0, 1.0, 0.0]))


def png_data_uri(image) -> str:
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=True)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw), default=10 * mag)
    start = math.ceil(lo / step) * step
    return [start + k * step for k in range(int((hi - start) / step + 1e-9) + 1)]


def _tick_label(x: float) -> str:
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-2:
        return f"{x:.0e}"
    return f"{x:g}" if abs(x - round(x)) > 1e-9 else str(int(round(x)))


class Figure:
    """A white canvas of ``width`` x ``height`` pixels with panels drawn into boxes (x, y, w, h)."""

    def __init__(self, width: int, height: int):
        Image, ImageDraw, _ = _pil()
        self.size = (width, height)
        self.image = Image.new("RGB", (width * SS, height * SS), "white")
        self.draw = ImageDraw.Draw(self.image)

    # -- primitives (coordinates in output pixels)
    def text(self, xy, s: str, size: int = 12, fill=(30, 30, 30), anchor: str = "la") -> None:
        self.draw.text((xy[0] * SS, xy[1] * SS), s, font=_font(size * SS), fill=fill, anchor=anchor)

    def text_width(self, s: str, size: int = 12) -> float:
        return self.draw.textlength(s, font=_font(size * SS)) / SS

    def line(self, pts, fill=(60, 60, 60), width: float = 1) -> None:
        self.draw.line([(x * SS, y * SS) for x, y in pts], fill=fill, width=max(1, int(round(width * SS))))

    def rect(self, box, fill=None, outline=None) -> None:
        x, y, w, h = box
        self.draw.rectangle([x * SS, y * SS, (x + w) * SS, (y + h) * SS], fill=fill, outline=outline)

    def polygon(self, pts, fill=None, outline=None) -> None:
        self.draw.polygon([(x * SS, y * SS) for x, y in pts], fill=fill, outline=outline)

    def legend(self, xy, entries: Sequence[tuple[str, tuple]], size: int = 11) -> None:
        x, y = xy
        for label, color in entries:
            self.rect((x, y, 12, 12), fill=tuple(int(c) for c in color), outline=(90, 90, 90))
            self.text((x + 17, y), label, size=size)
            y += 17

    # -- panels
    def render(self, box, vertices: np.ndarray, faces: np.ndarray, face_rgb: np.ndarray, *,
               elev: float = 22.0, azim: float = -60.0, basis: np.ndarray | None = None,
               bounds: np.ndarray | None = None, back: str = "dark") -> None:
        """A shaded render of a triangle mesh fitted into ``box``. ``face_rgb``: (m, 3) in 0..255.
        The camera is at (``elev``, ``azim``) degrees, or ``basis`` (rows: screen right, screen up,
        toward the viewer; see :func:`look`, :func:`view_basis`). ``bounds`` (2, 3) fixes the
        framing (so before/after renders line up). Faces seen from behind are drawn darker
        (``back="dark"``) or not at all (``"hidden"``)."""
        x0, y0, w, h = box
        f = np.asarray(faces, np.int64)
        if len(f) == 0:
            self.text((x0 + w / 2, y0 + h / 2), "(no faces)", anchor="mm")
            return
        R = look(elev, azim) if basis is None else basis
        p = np.asarray(vertices, float) @ R.T
        if bounds is not None:
            corners = np.array([[bounds[i][0], bounds[j][1], bounds[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) @ R.T
            lo, hi = corners[:, :2].min(0), corners[:, :2].max(0)
        else:
            lo, hi = p[f].reshape(-1, 3)[:, :2].min(0), p[f].reshape(-1, 3)[:, :2].max(0)
        span = np.maximum(hi - lo, 1e-300)
        scale = 0.96 * min(w / span[0], h / span[1])
        cx, cy = x0 + w / 2, y0 + h / 2
        mid = (lo + hi) / 2
        tri = p[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        ln = np.linalg.norm(n, axis=1)
        nz = np.divide(n[:, 2], ln, out=np.zeros(len(f)), where=ln > 0)
        # every face, far to near: back faces (seen through holes or flipped by a bad orientation)
        # are drawn darker rather than culled by default, so open raw meshes show their holes
        order = np.argsort(tri[:, :, 2].mean(axis=1), kind="stable")
        if back == "hidden":
            order = order[nz[order] > 0]
        elif back != "dark":
            raise InvalidArgumentError(f"back must be 'dark' or 'hidden', not {back!r}")
        shade = (0.3 + 0.7 * np.abs(nz[order])) * np.where(nz[order] > 0, 1.0, 0.55)
        col = np.clip(np.asarray(face_rgb, float)[order] * shade[:, None], 0, 255).astype(int)
        sx = (cx + (tri[order, :, 0] - mid[0]) * scale) * SS
        sy = (cy - (tri[order, :, 1] - mid[1]) * scale) * SS
        pts = np.stack([sx, sy], axis=-1).tolist()
        cols = [tuple(c) for c in col.tolist()]
        poly = self.draw.polygon
        for q, c in zip(pts, cols):
            poly([tuple(q[0]), tuple(q[1]), tuple(q[2])], fill=c, outline=c)

    def _axes(self, box, xlim, ylim, xlabel: str, ylabel: str, title: str):
        x0, y0, w, h = box
        ax0, ay0, aw, ah = x0 + 52, y0 + 22, w - 64, h - 62
        self.rect((ax0, ay0, aw, ah), outline=(120, 120, 120))
        X = lambda v: ax0 + (v - xlim[0]) / (xlim[1] - xlim[0]) * aw  # noqa: E731
        Y = lambda v: ay0 + ah - (v - ylim[0]) / (ylim[1] - ylim[0]) * ah  # noqa: E731
        for t in _nice_ticks(*xlim, n=6):
            self.line([(X(t), ay0 + ah), (X(t), ay0 + ah + 4)])
            self.text((X(t), ay0 + ah + 6), _tick_label(t), size=10, anchor="ma")
        for t in _nice_ticks(*ylim, n=4):
            self.line([(ax0 - 4, Y(t)), (ax0, Y(t))])
            self.text((ax0 - 6, Y(t)), _tick_label(t), size=10, anchor="rm")
        self.text((ax0 + aw / 2, ay0 + ah + 22), xlabel, size=11, anchor="ma")
        self.text((x0 + 2, ay0 - 16), ylabel, size=10)
        self.text((ax0 + aw / 2, y0 + 2), title, size=12, anchor="ma")
        return X, Y, (ax0, ay0, aw, ah)

    def histogram(self, box, series: Sequence[tuple[np.ndarray, tuple, str, bool]], bins: np.ndarray, *,
                  xlabel: str, ylabel: str = "share of values", title: str = "", density: bool = True,
                  vlines: Sequence[tuple[float, tuple, str]] = ()) -> None:
        """Histograms of several series (values, colour, label, filled) over shared ``bins``."""
        hs = []
        for vals, *_ in series:
            v = np.asarray(vals, float)
            v = v[np.isfinite(v)]
            c, _ = np.histogram(v, bins=bins)
            c = c.astype(float)
            if density and v.size:
                c /= v.size * np.diff(bins)
            hs.append(c)
        top = max((float(c.max()) for c in hs if c.size), default=1.0) or 1.0
        X, Y, (ax0, ay0, aw, ah) = self._axes(box, (float(bins[0]), float(bins[-1])), (0.0, top * 1.08),
                                              xlabel, ylabel, title)
        for c, (_v, color, _label, filled) in zip(hs, series):
            if filled:
                light = tuple(int(255 - 0.45 * (255 - k)) for k in color)
                for i, val in enumerate(c):
                    if val > 0:
                        self.rect((X(bins[i]), Y(val), X(bins[i + 1]) - X(bins[i]), Y(0) - Y(val)), fill=light)
            pts = []
            for i, val in enumerate(c):
                pts += [(X(bins[i]), Y(val)), (X(bins[i + 1]), Y(val))]
            self.line([(X(bins[0]), Y(0)), *pts, (X(bins[-1]), Y(0))], fill=color, width=1.5)
        for xv, color, label in vlines:
            if bins[0] <= xv <= bins[-1]:
                for k in range(0, int(ah), 8):
                    self.line([(X(xv), ay0 + k), (X(xv), ay0 + min(k + 4, ah))], fill=color, width=1)
                self.text((X(xv) + 3, ay0 + 3), label, size=10, fill=color)
        self.legend((ax0 + aw - 250, ay0 + 8), [(lab, col) for _v, col, lab, _f in series], size=10)

    def colorbar(self, box, vmin: float, vmax: float, label: str, *, cmap: str = "viridis",
                 extend: bool = False, size: int = 10) -> None:
        """A vertical colour bar in ``box`` (x, y, width, height) with ticks and, below it, a label;
        ``extend`` draws arrow heads at both ends (values beyond the range have the end colours)."""
        x0, y0, bw, h = box
        n = int(h)
        cols = rgb255(np.linspace(1, 0, n), cmap)
        for i in range(n):
            self.rect((x0, y0 + i, bw, 1), fill=tuple(int(c) for c in cols[i]))
        self.rect((x0, y0, bw, h), outline=(90, 90, 90))
        tip = 0.0
        if extend:
            tip = 0.8 * bw
            for yb, yt, c in ((y0 - 1, y0 - 1 - tip, cols[0]), (y0 + h + 1, y0 + h + 1 + tip, cols[-1])):
                self.polygon([(x0, yb), (x0 + bw, yb), (x0 + bw / 2, yt)], fill=tuple(int(k) for k in c),
                             outline=(90, 90, 90))
        for t in _nice_ticks(vmin, vmax, 4):
            yy = y0 + h - (t - vmin) / (vmax - vmin) * h
            self.line([(x0 + bw, yy), (x0 + bw + 4, yy)])
            self.text((x0 + bw + 6, yy), _tick_label(t), size=size, anchor="lm")
        x = max(2.0, min(x0 - 4, self.size[0] - self.text_width(label, size) - 4))
        self.text((x, y0 + h + 6 + tip), label, size=size)

    def _output(self):
        return self.image.resize(self.size, _pil()[0].Resampling.LANCZOS)

    def png(self) -> str:
        """The figure as a PNG ``data:`` URI."""
        return png_data_uri(self._output())

    def save(self, path: str | os.PathLike) -> Path:
        """Write the figure to the PNG file ``path`` (atomically)."""
        path = Path(path)
        with atomic_path(path) as tmp:
            self._output().save(tmp, format="PNG")
        return path


# -- curvature figures ----------------------------------------------------------------------------
def _check_field(mesh: SurfaceMesh, values) -> np.ndarray:
    if not isinstance(mesh, SurfaceMesh):
        raise InvalidArgumentError(f"figures draw a SurfaceMesh, got {type(mesh).__name__}")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (mesh.n_vertices,):
        raise InvalidArgumentError(f"values must have shape ({mesh.n_vertices},), got {v.shape}")
    return v


def _field_panel(fig: Figure, box, mesh: SurfaceMesh, v: np.ndarray, basis, lo: float, hi: float, cmap: str):
    """``mesh`` coloured by the vertex values ``v`` (face colour: mean of its corners' ``(v - lo) /
    (hi - lo)``), front faces only."""
    t = (v - lo) / (hi - lo)
    rgb = rgb255(t[mesh.faces.astype(np.int64)].mean(axis=1), cmap)
    fig.render(box, mesh.vertices, mesh.faces, rgb, basis=basis, back="hidden")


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
    v = _check_field(mesh, values)
    lo, hi = clip_range(v, clip)
    W, H = size
    fig = Figure(W, H)
    top = 45 if title else 15
    _field_panel(fig, (10, top, 0.78 * W - 10, H - 15 - top), mesh, v, view_basis(mesh.vertices, view), lo, hi,
                 cmap)
    clipped = bool((v < lo).any() or (v > hi).any())
    fig.colorbar((0.82 * W, 0.18 * H, 0.04 * W, 0.7 * H), lo, hi, f"{label} [{units}]", cmap=cmap,
                 extend=clipped, size=13)
    if title:
        fig.text((15, 12), title, size=16, fill=(0, 0, 0))
    fig.text((15, H - 20), f"colour range: {clip[0]:g} to {clip[1]:g} percentiles", size=13, fill=(90, 90, 90))
    return fig.save(path)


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
    _pil()
    a = curvature(mesh, method="mdsb", **(mdsb_options or {})).field(field)
    b = curvature(mesh, method="jets", **(jets_options or {})).field(field)
    diff = a - b
    lo, hi = clip_range(np.concatenate([a, b]), clip)
    W, H = size
    fig = Figure(W, H)
    basis = view_basis(mesh.vertices, view)
    pw = 0.30 * W
    unit = FIELDS[field].replace("L", length_unit)
    for k, (name, vals) in enumerate((("MDSB", a), ("JETS", b))):
        x0 = 5 + k * pw
        _field_panel(fig, (x0, 40, pw - 10, H - 60), mesh, vals, basis, lo, hi, "viridis")
        fig.text((x0 + 10, 10), f"{name}: {field}", size=16, fill=(0, 0, 0))
    clipped = bool(((a < lo) | (a > hi) | (b < lo) | (b > hi)).any())
    fig.colorbar((2 * pw + 10, 0.2 * H, 15, 0.65 * H), lo, hi, f"[{unit}]", extend=clipped, size=13)
    # histogram of the difference, bars coloured by their signed value
    hx0, hy0, hx1, hy1 = 2 * pw + 115, 50, W - 20, H - 55
    finite = diff[np.isfinite(diff)]
    d_lo, d_hi = np.percentile(finite, [0.5, 99.5]) if finite.size else (-1.0, 1.0)
    if d_hi <= d_lo:
        d_lo, d_hi = d_lo - 1e-12, d_hi + 1e-12
    counts, edges = np.histogram(np.clip(finite, d_lo, d_hi), bins=bins, range=(d_lo, d_hi))
    top = max(int(counts.max()), 1)
    bw = (hx1 - hx0) / bins
    mids = (edges[:-1] + edges[1:]) / 2
    cols = rgb255(0.5 + 0.5 * mids / max(abs(d_lo), abs(d_hi)), "diverging").astype(int)
    for i, cnt in enumerate(counts.tolist()):
        h = (hy1 - hy0) * cnt / top
        fig.rect((hx0 + i * bw, hy1 - h, bw - 0.5, h), fill=tuple(cols[i].tolist()), outline=(60, 60, 60))
    fig.line([(hx0, hy1), (hx1, hy1)], fill=(0, 0, 0))
    fig.line([(hx0, hy0), (hx0, hy1)], fill=(0, 0, 0))
    for q in np.linspace(0, 1, 5):
        x = hx0 + q * (hx1 - hx0)
        fig.line([(x, hy1), (x, hy1 + 4)], fill=(0, 0, 0))
        fig.text((x - 15, hy1 + 6), f"{d_lo + q * (d_hi - d_lo):.2g}", size=13, fill=(0, 0, 0))
    fig.text((hx0 - 30, hy0 - 5), f"{top}", size=13, fill=(0, 0, 0))
    fig.text((hx0, 10), f"MDSB - JETS ({field}) [{unit}]", size=16, fill=(0, 0, 0))
    stats = {
        "median": float(np.median(finite)) if finite.size else 0.0,
        "mean": float(finite.mean()) if finite.size else 0.0,
        "std": float(finite.std()) if finite.size else 0.0,
        "p5": float(np.percentile(finite, 5)) if finite.size else 0.0,
        "p95": float(np.percentile(finite, 95)) if finite.size else 0.0,
        "max_abs": float(np.abs(finite).max()) if finite.size else 0.0,
        "correlation": float(np.corrcoef(a, b)[0, 1]) if len(a) > 1 and a.std() > 0 and b.std() > 0 else 1.0,
    }
    fig.text((hx0 + 5, hy0 + 5), f"median {stats['median']:.3g}, std {stats['std']:.3g}\n"
             f"correlation {stats['correlation']:.3f}", size=13, fill=(0, 0, 0))
    fig.text((hx0, H - 25), f"{len(diff)} vertices; range 0.5 to 99.5 percentiles", size=13, fill=(90, 90, 90))
    fig.save(path)
    return stats
