"""The floor baseline: grasps at random table pixels inside the workspace.

Reads only depth, K, T_world_camera, table_height and the workspace bounds. Pixels are drawn
by rejection sampling: a pixel is kept when its depth is valid and its back-projected world
point lies on the table (|z - table_z| <= ``table_tol_m``) inside the workspace x-y bounds,
where table_z is the median height of the workspace pixels (robust to a depth-scale error of a
noisy sensor, which shifts the whole table by centimetres). Angle ~ U[0, pi) rad, jaw opening ~ U(0, gripper_max_width] m converted to pixels at
the pixel's depth (width_px = width_m f / d, f the mean focal length), quality ~ U[0, 1).
Every draw comes from the Generator seeded by ``reset(seed)`` (seed 0 until then).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from graspbench.observation import Observation
from graspbench.policies._depth_tools import mean_focal
from graspbench.policies.api import Grasp, ImageGrasp, Policy


class RandomPolicy(Policy):
    """Uniformly random top-down grasps on free table inside the workspace (best first)."""

    name: ClassVar[str] = "random"
    summary: ClassVar[str] = "Uniformly random top-down grasps on free table in the workspace: the floor"
    inputs: ClassVar[frozenset[str]] = frozenset({"depth"})

    def __init__(
        self, *, n_grasps: int = 5, table_tol_m: float = 0.005, batch: int = 512, max_batches: int = 20
    ) -> None:
        self.n_grasps = int(n_grasps)
        self.table_tol_m = float(table_tol_m)
        self.batch = int(batch)
        self.max_batches = int(max_batches)
        self._rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        """Reseed the policy's Generator (one stream per trial)."""
        self._rng = np.random.default_rng(seed)

    def _sample_pixels(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h, w = obs.depth.shape
        Kinv = np.linalg.inv(obs.K)
        R, t = obs.T_world_camera[:3, :3], obs.T_world_camera[:3, 3]
        lo, hi = obs.workspace_min, obs.workspace_max
        us, vs, ds = [], [], []
        found = 0
        table_z = None
        for _ in range(self.max_batches):
            u = self._rng.integers(0, w, size=self.batch)
            v = self._rng.integers(0, h, size=self.batch)
            d = obs.depth[v, u].astype(np.float64)
            ok = np.isfinite(d) & (d > 0)
            rays = np.stack([u, v, np.ones_like(u)], axis=1).astype(np.float64) @ Kinv.T
            with np.errstate(invalid="ignore"):
                p = (d[:, None] * rays) @ R.T + t
                ok &= (p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0]) & (p[:, 1] >= lo[1]) & (p[:, 1] <= hi[1])
                if table_z is None:
                    if not ok.any():
                        continue
                    table_z = float(np.median(p[ok, 2]))
                ok &= np.abs(p[:, 2] - table_z) <= self.table_tol_m
            us.append(u[ok])
            vs.append(v[ok])
            ds.append(d[ok])
            found += int(ok.sum())
            if found >= self.n_grasps:
                break
        n = self.n_grasps
        if not us:
            empty = np.zeros(0)
            return empty, empty, empty
        return np.concatenate(us)[:n], np.concatenate(vs)[:n], np.concatenate(ds)[:n]

    def predict(self, observation: Observation) -> list[Grasp]:
        """Up to ``n_grasps`` random ImageGrasps on free table, sorted by their random quality."""
        u, v, d = self._sample_pixels(observation)
        n = len(u)
        if n == 0:
            return []
        angle = self._rng.uniform(0.0, np.pi, size=n)
        width_m = self._rng.uniform(0.0, observation.gripper_max_width, size=n)
        width_m = np.maximum(width_m, 1e-3)  # U[0, max) may return exactly 0; width_px must be > 0
        quality = self._rng.uniform(0.0, 1.0, size=n)
        f = mean_focal(observation.K)
        grasps = [
            ImageGrasp(
                u=float(u[i]),
                v=float(v[i]),
                angle=float(angle[i]),
                width_px=float(width_m[i] * f / d[i]),
                quality=float(quality[i]),
            )
            for i in range(n)
        ]
        grasps.sort(key=lambda g: -g.quality)
        return grasps
