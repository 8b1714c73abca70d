"""Small figures drawn with Pillow alone (no matplotlib, no OpenGL, no display): shaded renders of
triangle meshes, histograms and colour bars, encoded as PNG ``data:`` URIs for ``report.html``.

Renders are orthographic: faces are drawn far to near (painter's algorithm) and shaded by a head
light (Lambert); faces seen from behind (through a hole, or flipped) are drawn darker. Images are drawn at twice their
size and downsampled, which smooths the edges. Text is ASCII (Pillow's built-in font has no µ).
"""

from __future__ import annotations

import base64
import io
import math
from typing import Sequence

import numpy as np

__all__ = ["Figure", "png_data_uri", "look", "viridis", "PALETTE", "UNMARKED"]

PALETTE = [(78, 121, 167), (242, 142, 43), (225, 87, 89), (118, 183, 178), (89, 161, 79), (237, 201, 72),
           (176, 122, 161), (255, 157, 167), (156, 117, 95)]
UNMARKED = (200, 200, 200)
_VIRIDIS = np.array([[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142], [31, 158, 137],
                     [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37]], float)
SS = 2  # supersampling


def viridis(t: np.ndarray) -> np.ndarray:
    """RGB 0..255 (n, 3) for values ``t`` in 0..1 (a 10-stop approximation of matplotlib's viridis)."""
    t = np.clip(np.nan_to_num(np.asarray(t, float)), 0, 1) * (len(_VIRIDIS) - 1)
    i = np.minimum(t.astype(int), len(_VIRIDIS) - 2)
    f = (t - i)[..., None]
    return _VIRIDIS[i] * (1 - f) + _VIRIDIS[i + 1] * f


def look(elev: float, azim: float) -> np.ndarray:
    """Rows: screen right, screen up, toward the viewer, for a camera at (elev, azim) degrees."""
    e, a = math.radians(elev), math.radians(azim)
    toward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    right = np.cross(np.array([0.0, 0.0, 1.0]), toward)
    if np.linalg.norm(right) < 1e-9:
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(toward, right)
    return np.stack([right, up, toward])


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size * SS)
    except TypeError:  # Pillow < 10.1: fixed bitmap font
        return ImageFont.load_default()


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
        from PIL import Image, ImageDraw

        self.size = (width, height)
        self.image = Image.new("RGB", (width * SS, height * SS), "white")
        self.draw = ImageDraw.Draw(self.image)

    # -- primitives (coordinates in output pixels)
    def text(self, xy, s: str, size: int = 12, fill=(30, 30, 30), anchor: str = "la") -> None:
        self.draw.text((xy[0] * SS, xy[1] * SS), s, font=_font(size), fill=fill, anchor=anchor)

    def line(self, pts, fill=(60, 60, 60), width: float = 1) -> None:
        self.draw.line([(x * SS, y * SS) for x, y in pts], fill=fill, width=max(1, int(round(width * SS))))

    def rect(self, box, fill=None, outline=None) -> None:
        x, y, w, h = box
        self.draw.rectangle([x * SS, y * SS, (x + w) * SS, (y + h) * SS], fill=fill, outline=outline)

    def legend(self, xy, entries: Sequence[tuple[str, tuple]], size: int = 11) -> None:
        x, y = xy
        for label, color in entries:
            self.rect((x, y, 12, 12), fill=tuple(int(c) for c in color), outline=(90, 90, 90))
            self.text((x + 17, y), label, size=size)
            y += 17

    # -- panels
    def render(self, box, vertices: np.ndarray, faces: np.ndarray, face_rgb: np.ndarray, *,
               elev: float = 22.0, azim: float = -60.0, bounds: np.ndarray | None = None) -> None:
        """A shaded render of a triangle mesh fitted into ``box``. ``face_rgb``: (m, 3) in 0..255.
        ``bounds`` (2, 3) fixes the framing (so before/after renders line up)."""
        x0, y0, w, h = box
        f = np.asarray(faces, np.int64)
        if len(f) == 0:
            self.text((x0 + w / 2, y0 + h / 2), "(no faces)", anchor="mm")
            return
        R = look(elev, azim)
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
        # are drawn darker instead of culled, so open raw meshes show their holes
        order = np.argsort(tri[:, :, 2].mean(axis=1), kind="stable")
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

    def colorbar(self, box, vmin: float, vmax: float, label: str) -> None:
        """A vertical viridis colour bar in ``box`` with ticks and a label."""
        x0, y0, w, h = box
        bw = 14
        n = int(h)
        cols = viridis(np.linspace(1, 0, n))
        for i in range(n):
            self.rect((x0, y0 + i, bw, 1), fill=tuple(int(c) for c in cols[i]))
        self.rect((x0, y0, bw, h), outline=(90, 90, 90))
        for t in _nice_ticks(vmin, vmax, 4):
            yy = y0 + h - (t - vmin) / (vmax - vmin) * h
            self.line([(x0 + bw, yy), (x0 + bw + 4, yy)])
            self.text((x0 + bw + 6, yy), _tick_label(t), size=10, anchor="lm")
        self.text((x0 - 4, y0 + h + 6), label, size=10)

    def png(self) -> str:
        from PIL import Image

        return png_data_uri(self.image.resize(self.size, Image.Resampling.LANCZOS))
