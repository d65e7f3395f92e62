"""Object boxes in an image: the RGB-D fusion paper's detection targets and their decoding (numpy, no torch).

Targets (:func:`boxes_of_mask`, :func:`box_targets`). The objects of a training image are the
8-connected regions of its object mask (:func:`graspbench.learning.support_plane.object_mask`, in the
network frame) of at least ``MIN_AREA_PX`` pixels; objects that touch make one region (one box
around a touching pile in clutter). Each
region's box is its bounding box (x0, y0, x1, y1), pixel edges, so a region of one pixel at
(u, v) is (u - 0.5, v - 0.5, u + 0.5, v + 0.5). The targets are three S x S maps in the style of
a centre-point detector: ``heat``, a Gaussian of sigma = max(1, min(w, h) / 6) px about each
box's centre pixel (its centre rounded half up) (the maximum where two overlap; exactly 1 at each centre), and ``w``, ``h``,
the box's size / S, set at the centre pixels only (0 elsewhere).

Decoding (:func:`decode_boxes`): the pixels of the predicted heat map that are the maximum of
their 3 x 3 neighbourhood and above ``threshold``, highest first, at most ``max_boxes``; each a
box of the predicted size centred there, its score the heat value.

Units: pixels of the image the maps are of (u = column, v = row).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_AREA_PX = 30
BOX_THRESHOLD = 0.3
MAX_BOXES = 10


@dataclass(frozen=True)
class Box:
    """An axis-aligned box (pixel edges, x0 < x1, y0 < y1) with a score in [0, 1]."""

    x0: float
    y0: float
    x1: float
    y1: float
    score: float = 1.0

    @property
    def centre(self) -> tuple[float, float]:
        """(u, v) of the box's centre, pixel-centre coordinates."""
        return (self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2

    def contains(self, u: float, v: float) -> bool:
        """Whether pixel centre (u, v) lies in the box."""
        return self.x0 <= u <= self.x1 and self.y0 <= v <= self.y1


def boxes_of_mask(mask: np.ndarray, min_area_px: int = MIN_AREA_PX) -> list[Box]:
    """The bounding boxes of the 8-connected regions of ``mask`` with at least ``min_area_px`` pixels."""
    import cv2

    n, _, stats, _ = cv2.connectedComponentsWithStats(np.ascontiguousarray(mask, dtype=np.uint8), connectivity=8)
    out = []
    for k in range(1, n):
        x, y, w, h, area = (int(a) for a in stats[k])
        if area >= min_area_px:
            out.append(Box(float(x) - 0.5, float(y) - 0.5, float(x + w) - 0.5, float(y + h) - 0.5))
    return out


def box_targets(boxes: list[Box], size: int) -> np.ndarray:
    """3 x S x S float32 targets (heat, w / S, h / S) of ``boxes`` in an S x S image (module docstring)."""
    heat = np.zeros((size, size), np.float64)
    wh = np.zeros((2, size, size), np.float64)
    vv, uu = np.mgrid[0:size, 0:size]
    for b in boxes:
        cu, cv = (int(np.clip(np.floor(c + 0.5), 0, size - 1)) for c in b.centre)
        w, h = b.x1 - b.x0, b.y1 - b.y0
        sigma = max(1.0, min(w, h) / 6.0)
        heat = np.maximum(heat, np.exp(-((uu - cu) ** 2 + (vv - cv) ** 2) / (2 * sigma ** 2)))
        wh[:, cv, cu] = (w / size, h / size)
    return np.concatenate([heat[None], wh]).astype(np.float32)


def decode_boxes(heat: np.ndarray, wh: np.ndarray, threshold: float = BOX_THRESHOLD,
                 max_boxes: int = MAX_BOXES) -> list[Box]:
    """Boxes of a predicted S x S heat map (in [0, 1]) and its 2 x S x S size maps (/ S), best first."""
    from scipy import ndimage

    heat = np.asarray(heat, dtype=np.float64)
    size = heat.shape[-1]
    peak = (heat == ndimage.maximum_filter(heat, size=3, mode="nearest")) & (heat > threshold)
    vs, us = np.nonzero(peak)
    order = np.lexsort((us, vs, -heat[vs, us]))[:max_boxes]  # highest first, ties row-major
    out = []
    for i in order:
        v, u = int(vs[i]), int(us[i])
        w, h = (max(1.0, float(wh[k, v, u]) * size) for k in (0, 1))
        out.append(Box(u - w / 2, v - h / 2, u + w / 2, v + h / 2, float(heat[v, u])))
    return out
