"""Dependency-free RGB rendering of line plots (numpy only), for ``render_mode="rgb_array"``.

Deliberately minimal: framed panels, polylines, no text. Figures with labels and units are
the evaluation script's job (matplotlib); this only needs to show the motion at a glance.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Panel", "render_panels"]

WHITE = (255, 255, 255)
FRAME = (90, 90, 90)
GRID = (225, 225, 225)


class Panel:
    """A panel of polylines ``(xs, ys, rgb)`` with autoscaled, equal or free axes."""

    def __init__(self, lines: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]], equal_axes: bool = False):
        self.lines = lines
        self.equal_axes = equal_axes


def _draw_polyline(img: np.ndarray, px: np.ndarray, py: np.ndarray, color: tuple[int, int, int]) -> None:
    if px.size == 0:
        return
    if px.size == 1:
        px, py = np.repeat(px, 2), np.repeat(py, 2)
    seg = np.maximum(np.abs(np.diff(px)), np.abs(np.diff(py)))
    n = np.maximum(seg.astype(int) + 1, 1)
    # Dense sampling of every segment: enough points to leave no gap between pixels.
    starts = np.repeat(np.arange(px.size - 1), n)
    frac = np.concatenate([np.arange(m) / m for m in n])
    xs = np.rint(px[starts] + frac * (px[starts + 1] - px[starts])).astype(int)
    ys = np.rint(py[starts] + frac * (py[starts + 1] - py[starts])).astype(int)
    xs = np.append(xs, int(round(px[-1])))
    ys = np.append(ys, int(round(py[-1])))
    h, w = img.shape[:2]
    for dx, dy in ((0, 0), (1, 0), (0, 1)):  # 2-pixel-wide lines
        xx, yy = xs + dx, ys + dy
        ok = (xx >= 0) & (xx < w) & (yy >= 0) & (yy < h)
        img[yy[ok], xx[ok]] = color


def render_panels(panels: list[Panel], width: int = 600, height: int = 300, margin: int = 12) -> np.ndarray:
    """Render panels side by side into a ``(height, width, 3)`` uint8 image."""
    img = np.full((height, width, 3), WHITE, dtype=np.uint8)
    pw = width // max(len(panels), 1)
    for i, panel in enumerate(panels):
        x0, x1 = i * pw + margin, (i + 1) * pw - margin
        y0, y1 = margin, height - margin
        img[y0:y1, x0] = FRAME
        img[y0:y1, x1 - 1] = FRAME
        img[y0, x0:x1] = FRAME
        img[y1 - 1, x0:x1] = FRAME
        pts = [(np.asarray(x, float), np.asarray(y, float)) for x, y, _ in panel.lines if np.size(x)]
        if not pts:
            continue
        allx = np.concatenate([p[0] for p in pts])
        ally = np.concatenate([p[1] for p in pts])
        finite = np.isfinite(allx) & np.isfinite(ally)
        if not finite.any():
            continue
        lo_x, hi_x = allx[finite].min(), allx[finite].max()
        lo_y, hi_y = ally[finite].min(), ally[finite].max()
        span_x, span_y = max(hi_x - lo_x, 1e-9), max(hi_y - lo_y, 1e-9)
        inner_w, inner_h = (x1 - x0 - 8), (y1 - y0 - 8)
        sx, sy = inner_w / span_x, inner_h / span_y
        if panel.equal_axes:
            sx = sy = min(sx, sy)
        cx, cy = (lo_x + hi_x) / 2, (lo_y + hi_y) / 2
        if lo_y < 0 < hi_y:  # zero line
            zy = int(round((y0 + y1) / 2 + (cy - 0.0) * sy))
            if y0 < zy < y1:
                img[zy, x0 + 1 : x1 - 1] = GRID
        for x, y, color in panel.lines:
            x, y = np.asarray(x, float), np.asarray(y, float)
            ok = np.isfinite(x) & np.isfinite(y)
            px = (x0 + x1) / 2 + (x[ok] - cx) * sx
            py = (y0 + y1) / 2 - (y[ok] - cy) * sy  # image rows grow downwards
            _draw_polyline(img, px, py, color)
    return img
