"""Centroid + PCA baseline: grasp each object blob across its minor axis at its centre.

From depth alone (plus K, T_world_camera, table height and workspace bounds):
  1. fill holes next to measurements (farther neighbour), back-project every pixel; height
     above the table = world z - table_height (m), less the table's apparent offset estimated
     from the depth (the mode of the in-workspace heights near 0), so a depth scale error
     does not lift the whole table above the threshold;
  2. mask = height > ``min_height_m`` inside the workspace x-y bounds, cleaned by a
     morphological opening/closing; 8-connected components, blobs below ``min_area_px`` dropped;
  3. for each blob (largest first by pixel area): PCA of the world x-y coordinates of its
     upper points (height >= half the blob's top height). PCA is done in the world rather than
     on pixel coordinates so that a tilted camera's perspective and the visible side faces do
     not skew the axes; for a camera looking straight down the two are the same up to scale.
     The grasp centre is the middle of the blob's extent (1st-99th percentile) along both
     axes, at the blob's top height; it is projected into the image for (u, v);
  4. closing axis = the minor eigenvector, mapped to the image angle that
     ``graspbench.trial.targets.to_world`` maps back to it; width_px = (extent along the minor
     axis + ``width_margin_m``) f / d with d the centre's depth and f the mean focal length;
  5. quality = 0.5 x fill ratio (blob area / area of its minimum-area rectangle in the image),
     x 0.2 when the blob is wider than the gripper opens. Blobs that fit the gripper come first
     (largest first), then those that do not.
"""

from __future__ import annotations

import math
from typing import ClassVar

import cv2
import numpy as np

from graspbench.observation import Observation, project
from graspbench.policies._depth_tools import blobs, mean_focal, segment
from graspbench.policies.api import Grasp, ImageGrasp, Policy
from graspbench.trial.targets import image_angle_from_closing_axis


class CentroidPCAPolicy(Policy):
    """One grasp per object blob: at the blob centre, closing across its minor axis."""

    name: ClassVar[str] = "centroid-pca"
    summary: ClassVar[str] = "Segments what stands above the table; grasps the largest blob at its centroid across its minor axis"
    inputs: ClassVar[frozenset[str]] = frozenset({"depth"})

    def __init__(
        self,
        *,
        min_height_m: float = 0.01,
        min_area_px: int = 40,
        max_grasps: int = 5,
        width_margin_m: float = 0.005,
        open_px: int = 3,
    ) -> None:
        self.min_height_m = float(min_height_m)
        self.min_area_px = int(min_area_px)
        self.max_grasps = int(max_grasps)
        self.width_margin_m = float(width_margin_m)
        self.open_px = int(open_px)

    def predict(self, observation: Observation) -> list[Grasp]:
        """Ranked grasps, one per blob (empty when no object stands above the table)."""
        obs = observation
        seg = segment(obs, self.min_height_m, self.open_px)
        labels, found = blobs(seg.mask, self.min_area_px)
        f = mean_focal(obs.K)
        fits: list[ImageGrasp] = []
        too_wide: list[ImageGrasp] = []
        for blob in found:
            if len(fits) >= self.max_grasps:
                break
            vv, uu = np.nonzero(labels == blob.label)
            g = self._blob_grasp(obs, seg.points[vv, uu], seg.height[vv, uu], uu, vv, f)
            if g is None:
                continue
            grasp, ok = g
            (fits if ok else too_wide).append(grasp)
        return (fits + too_wide)[: self.max_grasps]

    def _blob_grasp(
        self, obs: Observation, pts: np.ndarray, h: np.ndarray, uu: np.ndarray, vv: np.ndarray, f: float
    ) -> tuple[ImageGrasp, bool] | None:
        xy = pts[:, :2]
        h_top = float(np.percentile(h, 95))
        top = h >= 0.5 * h_top
        if top.sum() < 3:
            return None
        mu = xy[top].mean(axis=0)
        evals, evecs = np.linalg.eigh(np.cov((xy[top] - mu).T))
        minor, major = evecs[:, 0], evecs[:, 1]
        a_lo, a_hi = np.percentile((xy - mu) @ minor, [1, 99])
        b_lo, b_hi = np.percentile((xy - mu) @ major, [1, 99])
        centre_xy = mu + minor * 0.5 * (a_lo + a_hi) + major * 0.5 * (b_lo + b_hi)
        width_m = float(a_hi - a_lo)
        z_top = float(np.percentile(pts[:, 2], 95))  # world z of the top (the table may be re-estimated)
        centre = np.array([centre_xy[0], centre_xy[1], z_top])
        u, v, d = project(obs.K, obs.T_world_camera, centre[None, :])[0]
        if not (d > 0 and -0.5 <= u < obs.width - 0.5 and -0.5 <= v < obs.height - 0.5):
            return None
        try:
            axis = np.array([minor[0], minor[1], 0.0])
            angle = image_angle_from_closing_axis(obs.K, obs.T_world_camera, centre, axis)
        except ValueError:
            return None
        rect = cv2.minAreaRect(np.column_stack([uu, vv]).astype(np.float32))
        rect_area = max((rect[1][0] + 1.0) * (rect[1][1] + 1.0), 1.0)
        fill = min(len(uu) / rect_area, 1.0)
        ok = width_m + self.width_margin_m <= obs.gripper_max_width
        quality = 0.5 * fill * (1.0 if ok else 0.2)
        width_px = (width_m + self.width_margin_m) * f / float(d)
        grasp = ImageGrasp(
            u=float(u), v=float(v), angle=float(angle % math.pi), width_px=float(width_px), quality=float(quality)
        )
        return grasp, ok
