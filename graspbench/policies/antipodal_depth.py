"""Antipodal depth-edge baseline (a classical Dex-Net-style pair sampler on depth edges).

From depth alone (plus K, T_world_camera, table height and workspace bounds):
  1. object mask and blobs as ``centroid_pca`` (holes next to measurements filled with the
     farther neighbour, height above the table > ``min_height_m`` inside the workspace x-y,
     cleaned, components of at least ``min_area_px`` px);
  2. boundary pixels = mask minus its 3x3 erosion; their outward image normals = minus the
     gradient (Sobel) of the Gaussian-smoothed (``smooth_sigma_px``) height image (m, 0 off
     the objects), mapped to outward 2D normals on the table plane (world x-y) through the
     local image-to-plane Jacobian, so a tilted camera's perspective does not skew them;
  3. pairs (p, q) of boundary pixels of the same blob, p drawn from a Generator seeded by
     ``reset(seed)`` (``n_seeds`` in all, shared among the blobs in proportion to their
     boundary length, at least ``min_seeds_per_blob`` each) and q any boundary pixel of that
     blob, are kept when they are antipodal in 2D (world x-y of the back-projected points):
     the line p -> q lies inside the friction cone (half-angle atan(``friction``)) of the
     inward normal at p and of the outward normal at q, and its length (the jaw width, m) is
     in [``min_width_m``, min(``max_width_m``, gripper_max_width - ``width_margin_m``)];
  4. depth consistency = fraction of ``n_segment_samples`` image points along the segment that
     lie on the same blob above the table; pairs below ``min_consistency`` are dropped;
  5. score = alignment x consistency x (0.5 + 0.5 centrality), alignment in [0, 1] falling from
     1 (line along both normals) to 0 at the cone edge, centrality = exp(-0.5 (r / s)^2) with r
     the image midpoint's distance from the blob centroid (px) and s half the blob's
     sqrt(area px);
  6. non-maximum suppression (a candidate is dropped when an accepted one is within
     ``nms_px`` px and ``nms_angle_deg`` of yaw), top ``max_grasps`` as ImageGrasps at the
     image midpoint, angle = the image angle ``targets.to_world`` maps to the pair's world
     direction (rad, in [0, pi)), width_px = (width + ``width_margin_m``) f / d (d the nearer
     endpoint depth, f the mean focal length, so ``to_world`` recovers the width in metres),
     quality = score in (0, 1].
"""

from __future__ import annotations

import math
from typing import ClassVar

import cv2
import numpy as np

from graspbench.observation import Observation
from graspbench.policies._depth_tools import blobs, mean_focal, segment
from graspbench.policies.api import Grasp, ImageGrasp, Policy
from graspbench.trial.targets import image_angle_from_closing_axis


class AntipodalDepthPolicy(Policy):
    """Antipodal pairs of depth-edge points, scored by normal alignment and depth consistency."""

    name: ClassVar[str] = "antipodal-depth"
    summary: ClassVar[str] = "Antipodal pairs of depth-edge points, ranked by normal alignment and depth consistency (Dex-Net-style)"
    inputs: ClassVar[frozenset[str]] = frozenset({"depth"})

    def __init__(
        self,
        *,
        min_height_m: float = 0.01,
        min_area_px: int = 40,
        friction: float = 0.5,
        min_width_m: float = 0.005,
        max_width_m: float = 0.08,
        width_margin_m: float = 0.005,
        n_seeds: int = 250,
        min_seeds_per_blob: int = 30,
        max_boundary: int = 1200,
        n_segment_samples: int = 12,
        min_consistency: float = 0.9,
        smooth_sigma_px: float = 2.5,
        fill_iterations: int = 2,
        max_candidates: int = 3000,
        max_grasps: int = 10,
        nms_px: float = 6.0,
        nms_angle_deg: float = 30.0,
    ) -> None:
        self.min_height_m = float(min_height_m)
        self.min_area_px = int(min_area_px)
        self.cos_cone = 1.0 / math.sqrt(1.0 + float(friction) ** 2)
        self.min_width_m = float(min_width_m)
        self.max_width_m = float(max_width_m)
        self.width_margin_m = float(width_margin_m)
        self.n_seeds = int(n_seeds)
        self.min_seeds_per_blob = int(min_seeds_per_blob)
        self.max_boundary = int(max_boundary)
        self.n_segment_samples = int(n_segment_samples)
        self.min_consistency = float(min_consistency)
        self.smooth_sigma_px = float(smooth_sigma_px)
        self.fill_iterations = int(fill_iterations)
        self.max_candidates = int(max_candidates)
        self.max_grasps = int(max_grasps)
        self.nms_px = float(nms_px)
        self.nms_cos = math.cos(math.radians(nms_angle_deg))
        self._rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        """Reseed the pair sampler's Generator."""
        self._rng = np.random.default_rng(seed)

    def predict(self, observation: Observation) -> list[Grasp]:
        """Up to ``max_grasps`` distinct antipodal grasps, best first ([] on an empty table)."""
        obs = observation
        seg = segment(obs, self.min_height_m, fill_iterations=self.fill_iterations)
        labels, found = blobs(seg.mask, self.min_area_px)
        if not found:
            return []
        keep = np.zeros(int(labels.max()) + 1, dtype=bool)
        keep[[b.label for b in found]] = True
        labels = np.where(keep[labels], labels, 0)
        obj = labels > 0

        # outward normals from the smoothed height image
        hmap = np.where(obj, np.nan_to_num(seg.height, nan=0.0), 0.0).astype(np.float32)
        hs = cv2.GaussianBlur(hmap, (0, 0), self.smooth_sigma_px)
        gx = cv2.Sobel(hs, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(hs, cv2.CV_32F, 0, 1, ksize=3)
        boundary = obj & ~cv2.erode(obj.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        bv, bu = np.nonzero(boundary)
        gn = np.hypot(gx[bv, bu], gy[bv, bu])
        ok = gn > 1e-6
        bv, bu, gn = bv[ok], bu[ok], gn[ok]
        if bu.size < 2:
            return []
        if bu.size > self.max_boundary:
            sel = np.sort(self._rng.choice(bu.size, self.max_boundary, replace=False))
            bv, bu, gn = bv[sel], bu[sel], gn[sel]
        blab = labels[bv, bu]
        bxy = seg.points[bv, bu, :2]
        bd = seg.depth[bv, bu].astype(np.float64)
        nx, ny = _world_normals(obs, bu, bv, bd, -gx[bv, bu] / gn, -gy[bv, bu] / gn)

        # seed points p (per blob, in proportion to its boundary) vs the blob's boundary points q
        n = bu.size
        span = 1.0 - self.cos_cone
        max_width = min(self.max_width_m, obs.gripper_max_width - self.width_margin_m)
        ps, qs, aligns, widths = [], [], [], []
        for blob in found:
            idx = np.nonzero(blab == blob.label)[0]
            if idx.size < 2:
                continue
            ns = min(idx.size, max(self.min_seeds_per_blob, int(round(self.n_seeds * idx.size / n))))
            s = idx[self._rng.choice(idx.size, ns, replace=False)]
            dx = bxy[None, idx, 0] - bxy[s, None, 0]  # world x-y (m)
            dy = bxy[None, idx, 1] - bxy[s, None, 1]
            dist = np.maximum(np.hypot(dx, dy), 1e-12)
            cos_p = -(dx * nx[s, None] + dy * ny[s, None]) / dist  # line along the inward normal at p
            ii, jj = np.nonzero(
                (cos_p > self.cos_cone) & (dist >= self.min_width_m) & (dist <= max_width)
            )
            if ii.size == 0:
                continue
            p, q = s[ii], idx[jj]
            cp = cos_p[ii, jj]
            width = dist[ii, jj]
            cq = (dx[ii, jj] * nx[q] + dy[ii, jj] * ny[q]) / width  # and the outward normal at q
            ok = (cq > self.cos_cone) & (np.hypot(bu[q] - bu[p], bv[q] - bv[p]) > 2.0)
            ps.append(p[ok])
            qs.append(q[ok])
            aligns.append(np.sqrt((cp[ok] - self.cos_cone) / span * (cq[ok] - self.cos_cone) / span))
            widths.append(width[ok])
        if not ps:
            return []
        p, q, align, width = (np.concatenate(a) for a in (ps, qs, aligns, widths))
        if p.size == 0:
            return []
        if p.size > self.max_candidates:
            top = np.argpartition(-align, self.max_candidates)[: self.max_candidates]
            p, q, align, width = p[top], q[top], align[top], width[top]

        # depth consistency along the segment
        t = np.linspace(0.1, 0.9, self.n_segment_samples)
        su = np.rint(bu[p, None] + t[None, :] * (bu[q] - bu[p])[:, None]).astype(np.intp)
        sv = np.rint(bv[p, None] + t[None, :] * (bv[q] - bv[p])[:, None]).astype(np.intp)
        consistency = (labels[sv, su] == blab[p, None]).mean(axis=1)

        # centrality w.r.t. the blob centroid (px)
        cu = np.zeros(keep.size)
        cv_ = np.zeros(keep.size)
        sc = np.ones(keep.size)
        for b in found:
            cu[b.label], cv_[b.label], sc[b.label] = b.u, b.v, 0.5 * math.sqrt(b.area_px)
        mu_ = 0.5 * (bu[p] + bu[q])
        mv_ = 0.5 * (bv[p] + bv[q])
        r = np.hypot(mu_ - cu[blab[p]], mv_ - cv_[blab[p]]) / sc[blab[p]]
        score = align * consistency * (0.5 + 0.5 * np.exp(-0.5 * r**2))
        good = consistency >= self.min_consistency
        if not np.any(good):
            return []
        order = np.nonzero(good)[0][np.argsort(-score[good], kind="stable")]

        f = mean_focal(obs.K)
        chosen: list[tuple[float, float, float, float]] = []  # (u, v, cos, sin) of 2 * world yaw
        grasps: list[Grasp] = []
        phi2 = 2.0 * np.arctan2(bxy[q, 1] - bxy[p, 1], bxy[q, 0] - bxy[p, 0])  # doubled world yaw
        for k in order:
            u, v = float(mu_[k]), float(mv_[k])
            c2, s2 = math.cos(phi2[k]), math.sin(phi2[k])
            if any(
                math.hypot(u - cu2, v - cv2) < self.nms_px and (c2 * cc + s2 * ss) > 2 * self.nms_cos**2 - 1
                for cu2, cv2, cc, ss in chosen
            ):
                continue
            axis = np.array([bxy[q[k], 0] - bxy[p[k], 0], bxy[q[k], 1] - bxy[p[k], 1], 0.0])
            centre = seg.points[int(round(v)), int(round(u))]
            if not np.all(np.isfinite(centre)):
                centre = 0.5 * (seg.points[bv[p[k]], bu[p[k]]] + seg.points[bv[q[k]], bu[q[k]]])
            try:
                a = image_angle_from_closing_axis(obs.K, obs.T_world_camera, centre, axis)
            except ValueError:
                continue
            chosen.append((u, v, c2, s2))
            d = min(bd[p[k]], bd[q[k]])
            grasps.append(
                ImageGrasp(
                    u=u,
                    v=v,
                    angle=a,
                    width_px=float((width[k] + self.width_margin_m) * f / d),
                    quality=float(score[k]),
                )
            )
            if len(grasps) >= self.max_grasps:
                break
        return grasps


def _world_normals(
    obs: Observation, u: np.ndarray, v: np.ndarray, d: np.ndarray, nu: np.ndarray, nv: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unit world x-y normals of image normals (nu, nv) at pixels (u, v) with depth d (m).

    Near each pixel the image maps onto the horizontal plane through its point with Jacobian
    J = d(x, y)/d(u, v); a normal (a covector) maps as J^-T n, which keeps it perpendicular to
    the mapped boundary and pointing outward. For a camera looking straight down J is a scaled
    rotation or reflection and the normal only turns with the camera.
    """
    Kinv = np.linalg.inv(obs.K)
    R = obs.T_world_camera[:3, :3]
    ones = np.ones_like(d)
    r = (np.stack([u, v, ones], axis=1).astype(np.float64) @ Kinv.T) @ R.T  # world ray, camera z = 1
    cols = []
    for e in (R @ Kinv[:, 0], R @ Kinv[:, 1]):  # d r / du, d r / dv
        dP = d[:, None] * (e[None, :] - r * (e[2] / r[:, 2])[:, None])
        cols.append(dP[:, :2])
    (a, c), (b, dd) = cols[0].T, cols[1].T  # J = [[a, b], [c, dd]]
    det = a * dd - b * c
    with np.errstate(divide="ignore", invalid="ignore"):
        wx = (dd * nu - c * nv) / det
        wy = (-b * nu + a * nv) / det
        n = np.hypot(wx, wy)
        return np.nan_to_num(wx / n), np.nan_to_num(wy / n)
