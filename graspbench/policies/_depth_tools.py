"""Depth-image helpers shared by the classical baselines: point maps, height masks, blobs.

Units and frames as ``graspbench.observation``: world z up (m), depth in metres along the
optical axis (0 = hole), pixels (u = column, v = row). Only the fields a real cell has are read
(depth, K, T_world_camera, table_height, workspace bounds), never ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from graspbench.observation import Observation


def valid_depth(depth: np.ndarray) -> np.ndarray:
    """Boolean H x W mask of measured pixels (finite and > 0)."""
    return np.isfinite(depth) & (depth > 0)


def fill_holes(depth: np.ndarray, iterations: int = 2) -> np.ndarray:
    """Copy of ``depth`` (m) with holes next to measured pixels filled by the farthest neighbour.

    Each iteration fills every hole (0 or non-finite) that has a valid 8-neighbour with the
    largest neighbouring depth: real sensors lose returns mostly on the shadowed background
    side of a silhouette, so the farther surface is the better guess. Larger holes keep their
    core as 0. ``iterations`` = 0 only maps non-finite values to 0. Returns float32.
    """
    d = np.where(valid_depth(depth), depth, 0.0).astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    for _ in range(iterations):
        holes = d <= 0
        if not holes.any():
            break
        d = np.where(holes, cv2.dilate(d, k), d)
    return d


def world_points(obs: Observation, depth: np.ndarray | None = None) -> np.ndarray:
    """H x W x 3 world points (m) of every pixel of ``depth`` (default ``obs.depth``); NaN at holes."""
    depth = obs.depth if depth is None else depth
    h, w = depth.shape
    Kinv = np.linalg.inv(obs.K)
    u = np.arange(w, dtype=np.float64)
    v = np.arange(h, dtype=np.float64)
    # camera-frame ray with z = 1: (Kinv @ [u, v, 1]); K is upper triangular so this separates
    rx = Kinv[0, 0] * u[None, :] + Kinv[0, 1] * v[:, None] + Kinv[0, 2]
    ry = np.broadcast_to(Kinv[1, 1] * v[:, None] + Kinv[1, 2], (h, w))
    d = np.where(valid_depth(depth), depth, np.nan).astype(np.float64)
    R, t = obs.T_world_camera[:3, :3], obs.T_world_camera[:3, 3]
    pts = np.empty((h, w, 3))
    for i in range(3):
        pts[:, :, i] = d * (R[i, 0] * rx + R[i, 1] * ry + R[i, 2]) + t[i]
    return pts


@dataclass(frozen=True)
class Segmentation:
    """What the baselines know about the scene from depth alone.

    ``depth`` H x W depth (m along the optical axis) after hole filling, 0 at remaining holes;
    ``points`` H x W x 3 world points (m, NaN at holes); ``height`` H x W height above the table
    (m, NaN at holes); ``in_ws`` pixels whose point lies inside the workspace's x-y bounds;
    ``mask`` cleaned object mask (height > threshold, inside the workspace).
    """

    depth: np.ndarray
    points: np.ndarray
    height: np.ndarray
    in_ws: np.ndarray
    mask: np.ndarray


def table_offset(height: np.ndarray, in_ws: np.ndarray, search_m: float = 0.05, bin_m: float = 0.0025) -> float:
    """Apparent height (m) of the table in ``height`` (nominally 0), estimated from the depth.

    A depth scale error (e.g. the "dex" noise model's multiplicative draw, about 3 % of the
    range) lifts or sinks the whole table plane by centimetres, which a fixed height threshold
    would mistake for objects. The estimate is the most populated ``bin_m`` bin of the
    in-workspace heights within +- ``search_m``, refined to the median of the heights within
    one bin of it; 0 when no pixel qualifies.
    """
    h = height[in_ws]
    h = h[np.isfinite(h) & (np.abs(h) <= search_m)]
    if h.size < 50:
        return 0.0
    nb = int(round(2 * search_m / bin_m))
    counts, edges = np.histogram(h, bins=nb, range=(-search_m, search_m))
    counts = np.convolve(counts, [1, 2, 1], mode="same")
    k = int(np.argmax(counts))
    mode = 0.5 * (edges[k] + edges[k + 1])
    near = h[np.abs(h - mode) <= bin_m]
    return float(np.median(near)) if near.size else float(mode)


def segment(
    obs: Observation,
    min_height_m: float = 0.01,
    open_px: int = 3,
    estimate_table: bool = True,
    fill_iterations: int = 2,
) -> Segmentation:
    """Object pixels: height above the table > ``min_height_m`` inside the workspace x-y.

    Holes are first filled ``fill_iterations`` pixels deep (:func:`fill_holes`). Heights are
    measured from ``obs.table_height`` shifted by :func:`table_offset` when ``estimate_table``
    (robust to a depth scale error). The mask is cleaned by a morphological opening
    (``open_px`` square kernel) that removes speckle, then a 3x3 closing that fills pinholes.
    """
    depth = fill_holes(obs.depth, fill_iterations)
    pts = world_points(obs, depth)
    height = pts[:, :, 2] - float(obs.table_height)
    lo, hi = obs.workspace_min, obs.workspace_max
    with np.errstate(invalid="ignore"):
        in_ws = (pts[:, :, 0] >= lo[0]) & (pts[:, :, 0] <= hi[0]) & (pts[:, :, 1] >= lo[1]) & (pts[:, :, 1] <= hi[1])
        if estimate_table:
            height -= table_offset(height, in_ws)
        raw = in_ws & (height > min_height_m)
    m = raw.astype(np.uint8)
    if open_px > 1:
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((open_px, open_px), np.uint8))
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    return Segmentation(depth=depth, points=pts, height=height, in_ws=in_ws, mask=m.astype(bool))


@dataclass(frozen=True)
class Blob:
    """One connected object region: ``label`` in ``labels``, ``area_px``, centroid (u, v) px."""

    label: int
    area_px: int
    u: float
    v: float


def blobs(mask: np.ndarray, min_area_px: int = 40) -> tuple[np.ndarray, list[Blob]]:
    """8-connected components of ``mask`` with at least ``min_area_px`` pixels, largest first.

    Returns the H x W int32 label image and the blobs.
    """
    n, labels, stats, cents = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    out = [
        Blob(label=i, area_px=int(stats[i, cv2.CC_STAT_AREA]), u=float(cents[i, 0]), v=float(cents[i, 1]))
        for i in range(1, n)
        if stats[i, cv2.CC_STAT_AREA] >= min_area_px
    ]
    out.sort(key=lambda b: -b.area_px)
    return labels, out


def mean_focal(K: np.ndarray) -> float:
    """Mean of fx and fy (px), the focal length ``to_world`` uses for widths."""
    return 0.5 * (float(K[0, 0]) + float(K[1, 1]))
