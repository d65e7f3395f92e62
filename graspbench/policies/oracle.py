"""The oracle: a privileged policy that grasps from the true object geometry and pose.

It is the ceiling of the benchmark and the check that the physics is right: if the oracle
cannot lift an object, the simulated gripper, not the perception, is at fault.

For each object it takes the world-frame vertices of the convex parts that reach the pad band
(the slab of heights the pads will cover), finds the footprint's principal axes, and grasps at
the footprint centre across the narrower axis, top-down, when that width fits the stroke. The
TCP height is ``top - min(depth_m, 0.5 x height)``, kept above the table by the fingertip length.
Candidates are ranked by how comfortably they fit the jaw (narrow, tall objects first).
"""

from __future__ import annotations

import numpy as np

from graspbench.observation import Observation
from graspbench.policies.api import Grasp, Policy, PoseGrasp
from graspbench.transforms import quat_to_mat


class OraclePolicy(Policy):
    name = "oracle"
    inputs = frozenset({"depth"})
    needs_ground_truth = True

    def __init__(self, grasp_depth_m: float = 0.03, fingertip_below_tcp_m: float = 0.017, pad_height_m: float = 0.034,
                 clearance_m: float = 0.004):
        self.grasp_depth_m = grasp_depth_m
        self.fingertip_below_tcp_m = fingertip_below_tcp_m
        self.pad_height_m = pad_height_m
        self.clearance_m = clearance_m

    def predict(self, observation: Observation) -> list[Grasp]:
        truth = observation.ground_truth
        if truth is None:
            raise ValueError("the oracle needs ground truth; graspbench fills it for needs_ground_truth policies")
        lo, hi = observation.workspace_min, observation.workspace_max
        table = observation.table_height
        max_w = observation.gripper_max_width
        out: list[tuple[float, Grasp]] = []
        for ob in truth:
            R = quat_to_mat(ob.quat_wxyz)
            parts = [np.asarray(p) @ R.T + ob.position for p in ob.parts]
            allv = np.vstack(parts)
            top, bottom = float(allv[:, 2].max()), float(allv[:, 2].min())
            centre_xy = 0.5 * (allv[:, :2].min(0) + allv[:, :2].max(0))
            if np.any(centre_xy < lo[:2]) or np.any(centre_xy > hi[:2]):
                continue
            height = top - max(bottom, table)
            z = top - min(self.grasp_depth_m, 0.5 * height)
            z = max(z, table + self.fingertip_below_tcp_m + self.clearance_m)
            band_lo, band_hi = z - self.pad_height_m / 2, z + self.pad_height_m / 2
            band = [p for p in parts if p[:, 2].max() >= band_lo and p[:, 2].min() <= band_hi]
            pts = np.vstack(band or parts)[:, :2]
            c = 0.5 * (pts.min(0) + pts.max(0))
            cov = np.cov((pts - pts.mean(0)).T)
            evals, evecs = np.linalg.eigh(cov)
            # try the minor axis first, then the major one and the diagonals
            axes = [evecs[:, 0], evecs[:, 1]]
            for axis in axes:
                proj = (pts - c) @ axis
                width = float(proj.max() - proj.min())
                if width > max_w - 0.01:
                    continue
                centre = c + axis * 0.5 * (proj.max() + proj.min())
                x = np.array([axis[0], axis[1], 0.0])
                zaxis = np.array([0.0, 0.0, -1.0])
                y = np.cross(zaxis, x)
                T = np.eye(4)
                T[:3, :3] = np.column_stack([x, y, zaxis])
                T[:3, 3] = [centre[0], centre[1], z]
                score = (max_w - width) / max_w
                out.append((score + 0.1 * min(height, 0.1), PoseGrasp(T, width_m=width, quality=float(np.clip(score, 0, 1)))))
                break
        out.sort(key=lambda t: -t[0])
        return [g for _, g in out]
