"""TopSurfacePolicy: grasp the highest thing on the table across its narrow axis.

A complete, minimal plugin: it subclasses ``graspbench.policies.api.Policy``, reads only the
depth image and the camera facts in the ``Observation``, and returns ranked ``ImageGrasp``s.
It is registered in this package's pyproject under the entry-point group
``graspbench.policies`` as ``top-surface``.
"""

from __future__ import annotations

import numpy as np

from graspbench.observation import Observation
from graspbench.policies.api import Grasp, ImageGrasp, Policy


class TopSurfacePolicy(Policy):
    name = "top-surface"
    inputs = frozenset({"depth"})

    def __init__(self, layer_m: float = 0.015, min_height_m: float = 0.008):
        self.layer_m = layer_m  # thickness of the top layer that is segmented (m)
        self.min_height_m = min_height_m  # pixels lower than this above the table are table

    def predict(self, observation: Observation) -> list[Grasp]:
        depth = observation.depth
        H, W = depth.shape
        v, u = np.mgrid[0:H, 0:W]
        valid = depth > 0
        # world height of every pixel above the table
        rays = np.linalg.solve(observation.K, np.stack([u.ravel(), v.ravel(), np.ones(u.size)]))
        pts = observation.T_world_camera[:3, :3] @ (rays * depth.ravel()) + observation.T_world_camera[:3, 3:4]
        height = (pts[2] - observation.table_height).reshape(H, W)
        lo, hi = observation.workspace_min, observation.workspace_max
        inside = ((pts[0] > lo[0]) & (pts[0] < hi[0]) & (pts[1] > lo[1]) & (pts[1] < hi[1])).reshape(H, W)
        mask = valid & inside & (height > self.min_height_m)
        if mask.sum() < 20:
            return []
        top = np.percentile(height[mask], 99)
        layer = mask & (height > top - self.layer_m)
        ys, xs = np.nonzero(layer)
        c = np.array([xs.mean(), ys.mean()])
        cov = np.cov(np.stack([xs - c[0], ys - c[1]]))
        evals, evecs = np.linalg.eigh(cov)
        minor = evecs[:, 0]
        angle = float(np.arctan2(minor[1], minor[0]))
        extent = np.ptp((np.stack([xs, ys], 1) - c) @ minor)
        return [ImageGrasp(u=float(c[0]), v=float(c[1]), angle=angle, width_px=float(extent + 4), quality=0.5)]
