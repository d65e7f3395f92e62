"""The support plane of a depth image and what stands on it: the RGB-D fusion paper's object regions from depth alone.

A plane seen by a pinhole camera has an inverse depth linear in the pixel: a world plane
n . X = c with X = d K^-1 [u v 1]^T gives 1 / d = (n . K^-1 [u v 1]^T) / c = a u + b v + e. So
the table is fitted as the plane of 1 / d over (u, v), with no intrinsics and no camera pose
(an imported Cornell image works like a simulated one), robustly: a least-squares fit on every
valid pixel, then refitted ``iterations`` times on the pixels that do not stand above the
current plane by more than ``min_height_m`` (the objects pull the first fit up; the refits drop
them; a background below the plane is not trimmed, so the table should fill most of the
image). A pixel "stands on the plane" when its depth is at least ``min_height_m`` less than the
plane's at that pixel (for a camera looking straight down that is its height above the table;
for a tilted one, the difference in depth along the optical axis), and the mask of such pixels is opened by an
``OPENING_PX`` square to drop the specks of depth noise.

Units: depth in metres along the optical axis (0, NaN or inf = no reading), pixels (u = column,
v = row).
"""

from __future__ import annotations

import numpy as np

#: A pixel this much nearer than the support plane (m) belongs to an object.
MIN_HEIGHT_M = 0.008
#: The mask is opened (eroded, then dilated) with a square of this side (px): depth noise makes
#: specks above the plane that are not objects.
OPENING_PX = 3


def fit_support_plane(depth: np.ndarray, min_height_m: float = MIN_HEIGHT_M, iterations: int = 4) -> np.ndarray | None:
    """(a, b, e) of the support plane 1 / d = a u + b v + e of an H x W depth image (m), or None
    when fewer than 3 pixels have a reading."""
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    if valid.sum() < 3:
        return None
    v, u = np.nonzero(valid)
    inv = 1.0 / d[valid]
    A = np.stack([u, v, np.ones_like(u)], axis=1).astype(np.float64)
    keep = np.ones(len(inv), bool)
    coef = None
    for _ in range(iterations + 1):
        if keep.sum() < 3:
            break
        coef = np.linalg.lstsq(A[keep], inv[keep], rcond=None)[0]
        plane_inv = A @ coef
        with np.errstate(divide="ignore", invalid="ignore"):
            above = 1.0 / plane_inv - d[valid]  # > 0: nearer than the plane (m)
        keep = np.isfinite(above) & (above < min_height_m)
    return coef


def plane_depth(coef: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """H x W depth (m) of the plane ``coef`` (:func:`fit_support_plane`); inf where the plane is behind
    the camera or at infinity."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    inv = coef[0] * u + coef[1] * v + coef[2]
    with np.errstate(divide="ignore"):
        return np.where(inv > 0, 1.0 / inv, np.inf)


def object_mask(depth: np.ndarray, min_height_m: float = MIN_HEIGHT_M) -> np.ndarray:
    """H x W bool: the pixels with a reading that stand at least ``min_height_m`` (m) above the
    image's support plane, opened by an ``OPENING_PX`` square (all False when no plane can be fitted)."""
    d = np.asarray(depth, dtype=np.float64)
    coef = fit_support_plane(d, min_height_m)
    if coef is None:
        return np.zeros(d.shape, bool)
    import cv2

    valid = np.isfinite(d) & (d > 0)
    with np.errstate(invalid="ignore"):
        plane = plane_depth(coef, d.shape)
        above = valid & np.isfinite(plane) & (plane - np.where(valid, d, np.inf) >= min_height_m)
    kernel = np.ones((OPENING_PX, OPENING_PX), np.uint8)
    return cv2.morphologyEx(above.astype(np.uint8), cv2.MORPH_OPEN, kernel) > 0
