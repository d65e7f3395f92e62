"""How much a dataset's labels say about the grasp angle (no torch).

A grasp-map network learns the angle at a pixel from the positive labels there. Where positives at
many angles share a centre, the labels do not say which one to take (the drawn targets keep the
last; :func:`graspbench.learning.nets.base.nearest_label_targets` fits the nearest).
:func:`angle_agreement` measures it: for every positive label, every other label of its scene whose
centre lies within ``radius_px`` of it, binned by the difference of their grasp angles (0-90 deg,
angles modulo 180), counted as positive or negative. ``positive_fraction`` per bin is the fraction
of those neighbours that succeeded: flat means the angle does not matter at a successful centre,
falling with the difference means it does.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.learning.dataset import Dataset
from graspbench.learning.rectangles import angle_difference


def angle_agreement(data_dir: str | os.PathLike, radius_px: float = 8.0, bins: int = 9,
                    split: str | None = None) -> dict[str, Any]:
    """Labels near each positive label, by angle difference (module docstring). ``radius_px``
    (> 0) the centre distance in image pixels; ``bins`` (>= 1) equal bins over 0-90 deg;
    ``split`` one split's scenes only (None: all). Returns ``scenes`` (those with a positive),
    ``pairs`` (positive-neighbour pairs; two positives near each other count twice, once from
    each), ``bin_edges_deg``, ``positive`` and ``negative`` (neighbour counts per bin) and
    ``positive_fraction`` (None for an empty bin)."""
    if not radius_px > 0:
        raise GraspbenchError(f"radius must be > 0 px, got {radius_px}")
    if bins < 1:
        raise GraspbenchError(f"bins must be >= 1, got {bins}")
    edges = np.linspace(0.0, 90.0, bins + 1)
    pos_counts, neg_counts = np.zeros(bins, np.int64), np.zeros(bins, np.int64)
    scenes = 0
    for sc in Dataset(data_dir).scenes(split, images=False):
        g = sc.grasps
        p = np.flatnonzero(g[:, 5] == 1) if len(g) else np.zeros(0, int)
        if not len(p):
            continue
        scenes += 1
        dist = np.hypot(g[p, None, 0] - g[None, :, 0], g[p, None, 1] - g[None, :, 1])
        near = dist <= radius_px
        near[np.arange(len(p)), p] = False  # a label is not its own neighbour
        rows, cols = np.nonzero(near)
        d = np.round(np.degrees(angle_difference(g[p[rows], 2], g[cols, 2])), 9)  # a bin edge stays an edge
        k = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, bins - 1)
        good = g[cols, 5] == 1
        pos_counts += np.bincount(k[good], minlength=bins)
        neg_counts += np.bincount(k[~good], minlength=bins)
    total = pos_counts + neg_counts
    frac = [round(float(a / t), 4) if t else None for a, t in zip(pos_counts, total)]
    return {"data": str(data_dir), "split": split, "radius_px": float(radius_px), "scenes": scenes,
            "pairs": int(total.sum()), "bin_edges_deg": [round(float(e), 6) for e in edges],
            "positive": pos_counts.tolist(), "negative": neg_counts.tolist(), "positive_fraction": frac}
