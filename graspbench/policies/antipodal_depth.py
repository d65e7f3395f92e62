"""Antipodal depth-edge baseline (a classical Dex-Net-style sampler in the image plane).

From depth alone (plus K, T_world_camera, table height and workspace bounds):
  1. object mask and blobs as ``centroid_pca`` (height above the table > ``min_height_m``
     inside the workspace x-y, cleaned, components of at least ``min_area_px`` px);
  2. boundary pixels = mask minus its 3x3 erosion; their outward 2D normals = minus the
     gradient (Sobel) of the Gaussian-smoothed height image (m, 0 off the objects);
  3. pairs (p, q) of boundary pixels of the same blob, p drawn from a Generator seeded by
     ``reset(seed)`` (``n_seeds`` in all, shared among the blobs in proportion to their
     boundary length, at least ``min_seeds_per_blob`` each) and q any boundary pixel of that
     blob, are kept when they are antipodal in 2D: the line
     p -> q lies inside the friction cone (half-angle atan(``friction``)) of the inward normal
     at p and of the outward normal at q, and their metric width (x-y distance of the two
     back-projected points, m) is in [``min_width_m``, ``max_width_m``];
  4. depth consistency = fraction of ``n_segment_samples`` points along the segment that lie
     on the same blob above the table; pairs below ``min_consistency`` are dropped;
  5. score = alignment x consistency x (0.5 + 0.5 centrality), alignment in [0, 1] falling from
     1 (line along both normals) to 0 at the cone edge, centrality = exp(-0.5 (r / s)^2) with r
     the midpoint's distance from the blob centroid (px) and s half the blob's sqrt(area);
  6. non-maximum suppression (midpoints ``nms_px`` apart or angles ``nms_angle_deg`` apart),
     top ``max_grasps`` as ImageGrasps at the midpoint, angle of the pair line (rad, mod pi),
     width_px = (width + ``width_margin_m``) f / d (d the nearer endpoint depth, f the mean
     focal length), quality = score.
"""

from __future__ import annotations

import math
from typing import ClassVar

import cv2
import numpy as np

from graspbench.observation import Observation
from graspbench.policies._depth_tools import blobs, mean_focal, segment
from graspbench.policies.api import Grasp, ImageGrasp, Policy


class AntipodalDepthPolicy(Policy):
    """Antipodal pairs of depth-edge points, scored by normal alignment and depth consistency."""

    name: ClassVar[str] = "antipodal-depth"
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
        smooth_sigma_px: float = 1.5,
        max_candidates: int = 3000,
        max_grasps: int = 10,
        nms_px: float = 6.0,
        nms_angle_deg: float = 15.0,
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
        seg = segment(obs, self.min_height_m)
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
        nx = -gx[bv, bu] / gn
        ny = -gy[bv, bu] / gn
        blab = labels[bv, bu]
        bxy = seg.points[bv, bu, :2]
        bd = obs.depth[bv, bu].astype(np.float64)

        # seed points p (per blob, in proportion to its boundary) vs the blob's boundary points q
        n = bu.size
        span = 1.0 - self.cos_cone
        ps, qs, aligns, widths = [], [], [], []
        for blob in found:
            idx = np.nonzero(blab == blob.label)[0]
            if idx.size < 2:
                continue
            ns = min(idx.size, max(self.min_seeds_per_blob, int(round(self.n_seeds * idx.size / n))))
            s = idx[self._rng.choice(idx.size, ns, replace=False)]
            du = bu[None, idx] - bu[s, None].astype(np.float64)
            dv = bv[None, idx] - bv[s, None].astype(np.float64)
            dist = np.maximum(np.hypot(du, dv), 1e-9)
            cos_p = -(du * nx[s, None] + dv * ny[s, None]) / dist  # line along the inward normal at p
            ii, jj = np.nonzero((cos_p > self.cos_cone) & (dist > 2.0))
            if ii.size == 0:
                continue
            p, q = s[ii], idx[jj]
            cp = cos_p[ii, jj]
            cq = (du[ii, jj] * nx[q] + dv[ii, jj] * ny[q]) / dist[ii, jj]  # and the outward normal at q
            width = np.hypot(bxy[q, 0] - bxy[p, 0], bxy[q, 1] - bxy[p, 1])
            ok = (cq > self.cos_cone) & (width >= self.min_width_m) & (width <= self.max_width_m)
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
        chosen: list[tuple[float, float, float, float]] = []  # (u, v, cos, sin) of 2 * angle
        grasps: list[Grasp] = []
        for k in order:
            a = math.atan2(bv[q[k]] - bv[p[k]], bu[q[k]] - bu[p[k]]) % math.pi
            c2, s2 = math.cos(2 * a), math.sin(2 * a)
            u, v = float(mu_[k]), float(mv_[k])
            if any(
                math.hypot(u - cu2, v - cv2) < self.nms_px and (c2 * cc + s2 * ss) > 2 * self.nms_cos**2 - 1
                for cu2, cv2, cc, ss in chosen
            ):
                continue
            chosen.append((u, v, c2, s2))
            d = min(bd[p[k]], bd[q[k]])
            grasps.append(
                ImageGrasp(u=u, v=v, angle=a, width_px=float((width[k] + self.width_margin_m) * f / d), quality=float(score[k]))
            )
            if len(grasps) >= self.max_grasps:
                break
        return grasps
