"""Hand-made worlds for tests: one known object at a known pose."""

from __future__ import annotations

import numpy as np
import trimesh

from graspbench.objects.library import ObjectModel
from graspbench.transforms import mat_to_quat, rot_z
from graspbench.world.spec import TABLE_HEIGHT, SceneSpec
from graspbench.world.state import World
from graspbench.world.scene import world_from_placements


def box_object(name: str = "test_box", size=(0.05, 0.05, 0.06), mass_kg: float = 0.2, friction: float = 0.8,
               category: str = "box") -> ObjectModel:
    mesh = trimesh.creation.box(extents=size)
    return ObjectModel(name=name, category=category, parts=(np.asarray(mesh.vertices, dtype=float),), mass_kg=mass_kg,
                       friction=friction, size_m=tuple(float(s) for s in size), rgba=(0.85, 0.2, 0.2, 1.0),
                       source="test", volume_m3=float(np.prod(size)))


def single_box_world(spec: SceneSpec | None = None, obj: ObjectModel | None = None, xy_offset=(0.0, 0.0),
                     yaw: float = 0.3) -> World:
    """One box at the workspace centre (plus ``xy_offset``), resting on the table."""
    spec = spec or SceneSpec()
    obj = obj or box_object()
    cx, cy = spec.arm_spec().workspace_center
    z = TABLE_HEIGHT + obj.size_m[2] / 2 + 0.001
    pos = np.array([cx + xy_offset[0], cy + xy_offset[1], z])
    return world_from_placements(spec, [(obj, pos, mat_to_quat(rot_z(yaw)))])
