"""One capture of a world: render its camera, add the suite's depth noise, package an ``Observation``.

``observe`` knows nothing of policies: the caller says whether RGB is wanted and whether the
privileged ground truth is attached, so the trial (for a policy), ``graspbench scene`` and a
dataset generator all capture the same way.
"""

from __future__ import annotations

import mujoco
import numpy as np

from graspbench.observation import ObjectTruth, Observation
from graspbench.world.camera import RGBDRenderer, camera_pose_cv
from graspbench.world.spec import TABLE_HEIGHT
from graspbench.world.state import World


def observe(world: World, renderer: RGBDRenderer, noise_rng: np.random.Generator | None = None,
            want_rgb: bool = True, with_truth: bool = False) -> Observation:
    """Render the world's camera through ``renderer`` and package what a policy may see.

    ``noise_rng``: the generator the spec's depth noise draws from (no noise when None);
    ``want_rgb``: render the colour image (else an all-zero image of the depth's size, which
    saves most of the capture time); ``with_truth``: attach every object's true pose and
    geometry (``Observation.ground_truth``, for oracles and dataset labels).
    """
    spec = world.spec
    mujoco.mj_forward(world.model, world.data)
    rgb, depth = renderer.render(world.data, rgb=want_rgb)
    if rgb is None:
        rgb = np.zeros(depth.shape + (3,), dtype=np.uint8)
    noise = spec.depth_noise
    if noise.enabled and noise_rng is not None:
        depth = noise.apply(depth, noise_rng).astype(np.float32)
    lo, hi = spec.workspace_bounds()
    truth = object_truth(world) if with_truth else None
    return Observation(rgb=rgb, depth=depth, K=spec.camera_spec().intrinsics(),
                       T_world_camera=camera_pose_cv(world.model, world.data, spec.camera_name),
                       table_height=TABLE_HEIGHT, workspace_min=lo, workspace_max=hi,
                       gripper_max_width=spec.gripper.stroke_m, ground_truth=truth)


def object_truth(world: World, active_only: bool = True) -> tuple[ObjectTruth, ...]:
    """True pose (m, quaternion wxyz) and geometry of every object (``active_only``: not yet
    removed by a clutter-removal round)."""
    out = []
    for ob in world.objects:
        if active_only and ob.removed:
            continue
        q = world.data.qpos[ob.qpos_adr: ob.qpos_adr + 7]
        out.append(ObjectTruth(ob.model.name, ob.model.category, q[:3].copy(), q[3:].copy(),
                               ob.model.parts, ob.model.mass_kg, ob.model.friction))
    return tuple(out)
