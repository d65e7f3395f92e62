"""Can a parallel-jaw gripper close on an object at all: the narrowest width the jaws meet.

:func:`narrowest_grasp_width` looks at the object as the gripper does from above: at a height
``h`` the pads can reach, closing along a horizontal direction ``theta``, the pads (each
``pad_width_m`` wide, perpendicular to the closing direction) sweep a strip of the object's
cross-section; the jaw must open wider than that strip's extent along ``theta``. The object is
graspable when some (h, theta, strip offset) gives an extent within the gripper's opening.
A banana or a pair of scissors is wider than the gripper across its bounding box in every
direction, yet narrow across its arm or blade: this test sees that, a footprint test does not.

Units: metres and radians; object frame z up with the table at the parts' lowest point.
"""

from __future__ import annotations

import numpy as np

from graspbench.gripper_spec import DEFAULT_GRIPPER
from graspbench.params import TABLE_CLEARANCE_M, TrialParams

N_ANGLES = 36  # closing directions tried in [0, pi): 5 degree steps
MAX_HEIGHTS = 16  # fingertip heights tried, from the lowest to the highest the grasp rule allows
STRIP_STEP_M = 0.002  # spacing of the lines sampled across a strip (m)


def _facet_planes(part: np.ndarray) -> np.ndarray:
    """Outward facet planes (n, c) of a convex part, n . x + c <= 0 inside: F x 4 (unit n)."""
    from scipy.spatial import ConvexHull

    eq = ConvexHull(part).equations
    return np.unique(np.round(eq, 9), axis=0)


def narrowest_grasp_width(
    parts,
    *,
    pad_width_m: float = DEFAULT_GRIPPER.pad_width_m,
    min_height_m: float = TABLE_CLEARANCE_M,
    grasp_depth_m: float = TrialParams.grasp_depth_m,
    fingertip_below_tcp_m: float = DEFAULT_GRIPPER.fingertip_below_tcp_m,
    n_angles: int = N_ANGLES,
    max_heights: int = MAX_HEIGHTS,
) -> tuple[float, float, float]:
    """The narrowest jaw opening (m) that encloses the object where the pads can close on it.

    ``parts``: convex parts, each N_i x 3 vertices (m, z up; the table is at the lowest vertex).
    Tried: fingertip heights h from ``min_height_m`` above the table (the lowest the fingertips
    go, :data:`graspbench.params.TABLE_CLEARANCE_M`, 2 mm) up to the highest the grasp rule
    puts them (TCP ``min(grasp_depth_m, half the height)`` below the top, fingertips
    ``fingertip_below_tcp_m`` below the TCP: :class:`graspbench.params.TrialParams`,
    :class:`graspbench.gripper_spec.GripperSpec`), at most ``max_heights`` of them; closing
    directions theta in [0, pi) (``n_angles`` steps); strips ``pad_width_m`` wide (the pad's
    width) perpendicular to theta. A strip's width is the extent along theta of every part's
    section within the strip at every height from h to the top (the open fingers come down
    past all of it). Only strips whose centre line meets the object and lies in the middle
    half of what the strip lines meet count: a strip grazing the object's side would close on a
    sliver and squeeze it out. Parts are convex, so each section is one chord interval per
    sampled line, found from the part's facet planes; lines are sampled every
    :data:`STRIP_STEP_M` (2 mm), so widths are exact to about a millimetre.

    Returns (width_m, height_m of the fingertips above the table, angle_rad of the closing
    direction) of the narrowest strip; width is ``inf`` when no strip qualifies. About 20 ms for
    12 parts of 64 vertices.
    """
    parts = [np.asarray(p, dtype=np.float64) for p in parts]
    allp = np.concatenate(parts)
    z0, z1 = float(allp[:, 2].min()), float(allp[:, 2].max())
    lo = z0 + min_height_m
    if z1 <= lo:
        return float("inf"), 0.0, 0.0
    # the highest fingertip: the TCP goes min(grasp_depth_m, half the height) below the top
    top_tip = z1 - min(grasp_depth_m, 0.5 * (z1 - z0)) - fingertip_below_tcp_m
    h_top = max(lo, top_tip)
    n_h = int(min(max_heights, 1 + np.ceil((h_top - lo) / 0.002)))
    heights = np.linspace(lo, h_top, n_h)
    theta = np.arange(n_angles) * (np.pi / n_angles)
    u = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # closing direction
    w = np.stack([-np.sin(theta), np.cos(theta)], axis=1)  # across the strip
    xy = allp[:, :2] - allp[:, :2].mean(axis=0)
    centre = allp[:, :2].mean(axis=0)
    reach = float(np.linalg.norm(xy, axis=1).max()) + pad_width_m
    t = np.arange(-reach, reach + STRIP_STEP_M, STRIP_STEP_M)  # line offsets along w (m)
    # lines: x = centre + t w + lam u at height h; chord [lam_lo, lam_hi] per part
    hi = np.full((n_h, n_angles, len(t)), -np.inf)
    low = np.full((n_h, n_angles, len(t)), np.inf)
    a_idx = np.arange(n_angles)[:, None]
    for part in parts:
        pz = part[:, 2]
        h_sel = np.flatnonzero((heights >= pz.min()) & (heights <= pz.max()))
        if len(h_sel) == 0:
            continue
        planes = _facet_planes(part)
        n2, nz, c = planes[:, :2], planes[:, 2], planes[:, 3] + planes[:, :2] @ centre
        # only the lines that can meet this part: a window of offsets about its centre
        pc = part[:, :2].mean(axis=0) - centre
        rp = float(np.linalg.norm(part[:, :2] - part[:, :2].mean(axis=0), axis=1).max())
        n_l = int(np.ceil(2 * rp / STRIP_STEP_M)) + 2
        j0 = np.floor((w @ pc - rp - t[0]) / STRIP_STEP_M).astype(np.int64)
        J = np.clip(j0[:, None] + np.arange(n_l)[None, :], 0, len(t) - 1)  # A x L
        ts = t[J]
        nu = u @ n2.T  # A x F
        nw = w @ n2.T
        # each facet: n.u lam <= -(c + t n.w + h n.z)
        rhs = -(c[None, None, None, :] + ts[None, :, :, None] * nw[None, :, None, :]
                + heights[h_sel, None, None, None] * nz[None, None, None, :])  # H x A x L x F
        nu4 = nu[None, :, None, :]
        pos, neg = nu4 > 1e-12, nu4 < -1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = rhs / nu4
        up = np.where(pos, bound, np.inf).min(axis=3)
        down = np.where(neg, bound, -np.inf).max(axis=3)
        outside = np.any(~pos & ~neg & (rhs < 0), axis=3)
        hit = (up >= down) & ~outside
        hs = h_sel[:, None, None]
        cur_hi, cur_lo = hi[hs, a_idx, J], low[hs, a_idx, J]
        hi[hs, a_idx, J] = np.where(hit, np.maximum(cur_hi, up), cur_hi)
        low[hs, a_idx, J] = np.where(hit, np.minimum(cur_lo, down), cur_lo)
    # the fingers come down from above: at fingertip height h the open jaws must pass
    # everything in the strip from h to the top
    hi = np.maximum.accumulate(hi[::-1], axis=0)[::-1]
    low = np.minimum.accumulate(low[::-1], axis=0)[::-1]
    k = max(1, int(round(pad_width_m / STRIP_STEP_M)) + 1)  # lines per strip
    if len(t) < k:
        return float("inf"), 0.0, 0.0
    win_hi = np.lib.stride_tricks.sliding_window_view(hi, k, axis=2).max(axis=3)
    win_lo = np.lib.stride_tricks.sliding_window_view(low, k, axis=2).min(axis=3)
    width = win_hi - win_lo
    # strips centred in the middle half of what the lines meet at that height and direction
    # (a strip grazing the object's side would close on a sliver and squeeze it out)
    met = np.isfinite(hi)
    first = np.where(met.any(axis=2), np.argmax(met, axis=2), 0)
    last = np.where(met.any(axis=2), len(t) - 1 - np.argmax(met[:, :, ::-1], axis=2), -1)
    centre_j = np.arange(width.shape[2]) + (k - 1) / 2.0  # the strip's centre line
    quarter = (last - first) / 4.0
    mid = (first + last) / 2.0
    central = np.abs(centre_j[None, None, :] - mid[:, :, None]) <= quarter[:, :, None]
    on_centre = met[:, :, (k - 1) // 2: (k - 1) // 2 + width.shape[2]]  # the centre line meets it
    width = np.where(central & on_centre & np.isfinite(width), width, np.inf)
    i = np.unravel_index(int(np.argmin(width)), width.shape)
    best = float(width[i])
    if not np.isfinite(best):
        return float("inf"), 0.0, 0.0
    return best, float(heights[i[0]] - z0), float(theta[i[1]])
