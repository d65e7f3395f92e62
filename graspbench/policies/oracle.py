"""The oracle: a privileged policy that grasps from the true object geometry and pose.

It is the ceiling of the benchmark and the check that the physics is right: if the oracle
cannot lift an object, the simulated gripper, not the perception, is at fault.

For every object it fills the convex parts with a seeded point cloud (world frame), then scores
top-down candidates over a grid of yaws and centres:
  - the *column* is the material a finger could meet on the way down: points within half a pad
    width of the closing line and above the pads' lower edge; its extent along the closing axis
    must fit the stroke with a margin (else the fingers would land on the object);
  - the *pinch* is the material at the pads' height; the pads must meet it near the column's
    extent (both pads touch) on surfaces that face them (the extent varies by less than
    ``PARALLEL_TOL_M`` across the pad width: no pinching of corners), and the grasp centre is
    the middle of the column's extent;
  - the score prefers a pinch that is as wide as the column (firm contact on both sides), a
    centre close to the object's centre of mass (little torque), and objects standing free.
The TCP height is ``top - min(grasp_depth_m, 0.5 x column height)``, kept above the table by the
fingertip length.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import ConvexHull

from graspbench.gripper_spec import DEFAULT_GRIPPER, GripperSpec
from graspbench.observation import Observation
from graspbench.params import ENCLOSE_CLEARANCE_M, WORKSPACE_MARGIN_M  # objects whose centre settled this far outside still count
from graspbench.policies.api import Grasp, Policy, PoseGrasp
from graspbench.transforms import quat_to_mat


PARALLEL_TOL_M = 0.008  # the pinched surfaces may vary this much across the pad width


@functools.lru_cache(maxsize=256)
def _interior_points(key: bytes, shapes: tuple, n: int = 1200) -> np.ndarray:
    """Points filling the union of convex parts (object frame), deterministic."""
    flat = np.frombuffer(key, dtype=np.float64)
    parts, i = [], 0
    for rows in shapes:
        parts.append(flat[i: i + rows * 3].reshape(rows, 3))
        i += rows * 3
    rng = np.random.default_rng(0)
    allv = np.vstack(parts)
    lo, hi = allv.min(0), allv.max(0)
    eqs = [ConvexHull(p).equations for p in parts]
    out = []
    for _ in range(20):
        cand = rng.uniform(lo, hi, size=(n, 3))
        inside = np.zeros(n, dtype=bool)
        for e in eqs:
            inside |= np.all(cand @ e[:, :3].T + e[:, 3] <= 1e-9, axis=1)
        out.append(cand[inside])
        if sum(len(o) for o in out) >= n:
            break
    pts = np.vstack(out + [allv])
    return pts[: n + len(allv)]


def object_points(parts) -> np.ndarray:
    parts = [np.ascontiguousarray(p, dtype=np.float64) for p in parts]
    key = b"".join(p.tobytes() for p in parts)
    return _interior_points(key, tuple(len(p) for p in parts))


class OraclePolicy(Policy):
    """The ceiling: from the true object geometry and pose, the best pad-fitting top-down grasp.

    Reads ``Observation.ground_truth`` (privileged; only it gets it), so it also checks that the
    physics holds what a good grasp takes.
    """

    name = "oracle"
    summary = "True geometry and pose: the best pad-fitting top-down grasp (the ceiling)"
    inputs = frozenset({"depth"})
    needs_ground_truth = True

    def __init__(self, grasp_depth_m: float = 0.03, gripper: GripperSpec = DEFAULT_GRIPPER, clearance_m: float = 0.004,
                 fit_margin_m: float = ENCLOSE_CLEARANCE_M, n_yaws: int = 12):
        self.grasp_depth_m = grasp_depth_m
        self.fingertip_below_tcp_m = gripper.fingertip_below_tcp_m
        self.pad_height_m = gripper.pad_height_m
        self.pad_width_m = gripper.pad_width_m
        self.clearance_m = clearance_m
        self.fit_margin_m = fit_margin_m
        self.n_yaws = n_yaws

    def predict(self, observation: Observation) -> list[Grasp]:
        truth = observation.ground_truth
        if truth is None:
            raise ValueError("the oracle needs ground truth; graspbench fills it for needs_ground_truth policies")
        lo, hi = observation.workspace_min, observation.workspace_max
        table = observation.table_height
        max_w = observation.gripper_max_width - self.fit_margin_m
        world_pts = []
        for ob in truth:
            R = quat_to_mat(ob.quat_wxyz)
            world_pts.append(object_points(ob.parts) @ R.T + ob.position)
        scored: list[tuple[float, PoseGrasp]] = []
        for k, pts in enumerate(world_pts):
            com = pts.mean(0)
            if np.any(com[:2] < lo[:2] - WORKSPACE_MARGIN_M) or np.any(com[:2] > hi[:2] + WORKSPACE_MARGIN_M):
                continue
            reach = float(np.linalg.norm(np.ptp(pts[:, :2], axis=0))) / 2 + 0.12
            others = [p for j, p in enumerate(world_pts)
                      if j != k and np.min(np.linalg.norm(p[:, :2] - com[:2], axis=1)) < reach]
            best = self._best_grasp(pts, com, table, max_w, others)
            if best is not None:
                scored.append(best)
        scored.sort(key=lambda t: -t[0])
        return [g for _, g in scored]

    def _best_grasp(self, pts: np.ndarray, com: np.ndarray, table: float, max_w: float, others) -> tuple[float, PoseGrasp] | None:
        xy = pts[:, :2]
        lo, hi = xy.min(0), xy.max(0)
        size = float(np.linalg.norm(hi - lo)) + 1e-9
        best = None
        for yaw in np.linspace(0, np.pi, self.n_yaws, endpoint=False):
            x = np.array([np.cos(yaw), np.sin(yaw)])
            y = np.array([-x[1], x[0]])
            px, py = (xy - com[:2]) @ x, (xy - com[:2]) @ y
            # a closing line is fixed by its offset across the jaw; where along it the jaw
            # centres follows from the material, so only offsets are enumerated (and the CoM's)
            offsets = np.concatenate([[0.0], np.linspace(py.min(), py.max(), 9)])
            for cy_ in offsets:
                in_line = np.abs(py - cy_) < self.pad_width_m / 2
                if in_line.sum() < 5:
                    continue
                col_top = float(pts[in_line, 2].max())
                col_h = col_top - table
                z = col_top - min(self.grasp_depth_m, 0.5 * col_h)
                z = max(z, table + self.fingertip_below_tcp_m + self.clearance_m)
                pad_lo, pad_hi = z - self.pad_height_m / 2, z + self.pad_height_m / 2
                column = in_line & (pts[:, 2] >= pad_lo)
                pinch = column & (pts[:, 2] <= pad_hi)
                if pinch.sum() < 5:
                    continue
                cx_col = px[column]
                width_col = float(cx_col.max() - cx_col.min())
                if width_col > max_w:
                    continue
                cx_pin = px[pinch]
                width_pin = float(cx_pin.max() - cx_pin.min())
                # the pads must meet surfaces facing them (antipodal), not a corner or an edge:
                # the material's extent must be about the same at both pad edges and the centre
                ext = []
                for edge in (-0.4, 0.0, 0.4):
                    strip = pinch & (np.abs(py - cy_ - edge * self.pad_width_m) < 0.2 * self.pad_width_m)
                    if strip.sum() < 2:
                        break
                    ext.append((px[strip].min(), px[strip].max()))
                if len(ext) < 3:
                    continue
                ext = np.array(ext)
                if np.ptp(ext[:, 0]) > PARALLEL_TOL_M or np.ptp(ext[:, 1]) > PARALLEL_TOL_M:
                    continue
                mid = 0.5 * (cx_col.max() + cx_col.min())
                centre_xy = com[:2] + x * mid + y * cy_
                # neighbours in the fingers' way?
                blocked = False
                half = 0.5 * min(width_col + 0.02, max_w + self.fit_margin_m) + 0.012
                for o in others:
                    ox, oy = (o[:, :2] - centre_xy) @ x, (o[:, :2] - centre_xy) @ y
                    if np.any((np.abs(oy) < self.pad_width_m / 2 + 0.006) & (np.abs(ox) < half) & (o[:, 2] > pad_lo - 0.003)):
                        blocked = True
                        break
                if blocked:
                    continue
                contact = width_pin / max(width_col, 1e-6)  # pads meet the pinch on both sides
                offset = float(np.linalg.norm(centre_xy - com[:2])) / size
                score = 1.5 * contact - 1.0 * offset + 0.3 * (1 - width_col / max_w) + 0.2 * min(col_h, 0.1) / 0.1
                if best is None or score > best[0]:
                    T = np.eye(4)
                    xa = np.array([x[0], x[1], 0.0])
                    za = np.array([0.0, 0.0, -1.0])
                    T[:3, :3] = np.column_stack([xa, np.cross(za, xa), za])
                    T[:3, 3] = [centre_xy[0], centre_xy[1], z]
                    best = (score, PoseGrasp(T, width_m=width_col, quality=float(np.clip(score / 2.0, 0, 1))))
        return best
