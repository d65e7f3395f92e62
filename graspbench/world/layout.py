"""Layouts: which objects a seed draws and where they start, before settling (scattered,
packed, pile).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspbench.transforms import mat_to_quat, rot_z
from graspbench.world.spec import SceneError, SceneSpec, TABLE_HEIGHT

if TYPE_CHECKING:
    from graspbench.objects.library import ObjectModel


PACKED_SPACING_M = 0.003  # gap (m) "packed" and "pile" layouts keep between footprints
CENTRE_MARGIN_M = 0.03  # object centres are laid out at least this far inside the workspace edge


def _footprint(ob: ObjectModel, R: np.ndarray, pad: float) -> np.ndarray:
    """Corners (4 x 2, relative to the object origin) of the footprint rectangle of the object
    rotated by R, grown by ``pad``: the object's own box for an upright yaw, else the
    axis-aligned box of its projected vertices."""
    if abs(R[2, 2] - 1.0) < 1e-9:
        hx, hy = ob.size_m[0] / 2 + pad, ob.size_m[1] / 2 + pad
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        return local @ R[:2, :2].T
    xy = np.vstack([(p @ R.T)[:, :2] for p in ob.parts])
    (x0, y0), (x1, y1) = xy.min(0) - pad, xy.max(0) + pad
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _rects_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals (4 x 2 corners each)."""
    for poly in (a, b):
        for i in range(4):
            edge = poly[(i + 1) % 4] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def _resting_z(ob: ObjectModel, R: np.ndarray) -> float:
    """Height of the object frame so that its lowest vertex rests on the table."""
    zmin = min(float((p @ R.T)[:, 2].min()) for p in ob.parts)
    return TABLE_HEIGHT - zmin


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def sample_layout(spec: SceneSpec, objects: list[ObjectModel], rng: np.random.Generator):
    """Initial (object, position, quat) placements before settling."""
    lo, hi = spec.workspace_bounds()
    out = []
    if spec.layout == "pile":
        cx, cy = spec.arm_spec().workspace_center
        z = TABLE_HEIGHT + 0.03
        for ob in objects:
            R = _random_rotation(rng)
            r = 0.06
            xy = np.array([cx, cy]) + rng.uniform(-r, r, size=2)
            zr = _resting_z(ob, R)
            z_here = max(z, zr + 0.005)
            out.append((ob, np.array([xy[0], xy[1], z_here]), mat_to_quat(R)))
            z = z_here + max(ob.size_m) + 0.01  # stacked: dropped one after another
        return out
    placed: list[tuple[np.ndarray, np.ndarray]] = []  # (centre xy, 4 x 2 footprint corners)
    spacing = spec.min_spacing_m if spec.layout == "scattered" else PACKED_SPACING_M
    tumble = spec.orientation == "random" and spec.layout == "scattered"
    for ob in objects:
        for _ in range(300):
            R = _random_rotation(rng) if tumble else rot_z(rng.uniform(-math.pi, math.pi))
            corners = _footprint(ob, R, spacing / 2)
            # the centre stays inside the workspace; long objects may overhang its edge a little
            half = np.minimum(-corners.min(0), corners.max(0)) - spacing / 2
            margin = np.minimum(half, CENTRE_MARGIN_M)
            xy = rng.uniform(lo[:2] + margin, hi[:2] - margin)
            if all(not _rects_overlap(xy + corners, p + c) for p, c in placed):
                break
        else:
            raise SceneError("could not place objects without overlap")
        placed.append((xy, corners))
        z = _resting_z(ob, R) + (0.01 if tumble else 0.002)
        out.append((ob, np.array([xy[0], xy[1], z]), mat_to_quat(R)))
    return out


def choose_objects(spec: SceneSpec, rng: np.random.Generator) -> list[ObjectModel]:
    from graspbench.objects.library import get_object_set, select

    library = select(get_object_set(spec.object_set, **spec.object_set_options()),
                     categories=spec.categories, names=spec.object_names)
    names = sorted(library)
    lo_n, hi_n = spec.n_objects
    n = int(rng.integers(lo_n, hi_n + 1))
    replace_ok = n > len(names)
    picks = rng.choice(len(names), size=n, replace=replace_ok)
    return [library[names[i]] for i in picks]
