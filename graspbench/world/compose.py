"""Composing a scene's MuJoCo model with the model-editing API (``mujoco.MjSpec``).

``robots.add_arm``, ``gripper.add_gripper`` and ``add_wrist_camera`` build the arm and hand;
``world_spec`` adds the cell (light, floor, table, sites, a fixed camera, pile walls) and the
objects, each a free body of convex mesh parts.

Contact filter bits: 1 = table, floor and objects; 2 = arm and hand links (they hit the table
and objects, never each other); 4 = finger pads (they hit the table; pad-object contacts are
explicit pairs, see ``gripper.add_pad_pairs``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspbench.transforms import mat_to_quat
from graspbench.world.camera import CameraSpec
from graspbench.world.gripper import add_gripper, add_gripper_actuators, add_pad_default, add_pad_pairs
from graspbench.world.physics import configure, sig, soften
from graspbench.world.robots import ARM_CLASS, add_arm, add_arm_actuators, add_arm_default
from graspbench.world.spec import SceneSpec, TABLE_HEIGHT, TABLE_THICKNESS

if TYPE_CHECKING:
    from graspbench.objects.library import ObjectModel


# Eye-in-hand camera on the gripper housing, in the tool frame (z = approach, x = closing axis):
# offset sideways along y so the fingers stay out of the view, optical axis along tool z.
WRIST_CAMERA_POS = (0.0, 0.075, 0.045)
WRIST_CAMERA_HEIGHT = 0.55  # camera height above the table at home (m)
# MuJoCo camera axes in the tool frame: looks along tool +z, image x along tool -x, up tool +y.
WRIST_CAMERA_R = np.column_stack([[-1, 0, 0], [0, 1, 0], [0, 0, -1]]).astype(float)


def add_wrist_camera(spec: mujoco.MjSpec, tool: mujoco.MjsBody, camera: CameraSpec) -> None:
    """The eye-in-hand camera (and its housing) on the arm's tool body, rendering ``camera``'s
    cropped field of view."""
    quat = sig(mat_to_quat(WRIST_CAMERA_R))
    tool.add_camera(name="wrist", pos=sig(WRIST_CAMERA_POS), quat=quat, fovy=float(f"{camera.render_fovy_deg:.6f}"))
    tool.add_site(name="wrist_camera", pos=sig(WRIST_CAMERA_POS), quat=quat, size=[0.003, 0.005, 0.005], group=5)
    tool.add_geom(spec.find_default(ARM_CLASS), name="wrist_camera_body", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[0.045, 0.0125, 0.0125], pos=sig(np.add(WRIST_CAMERA_POS, (0, 0, -0.015))),
                  rgba=[0.6, 0.6, 0.62, 1.0])


def add_hand(spec: mujoco.MjSpec, tool: mujoco.MjsBody, scene: SceneSpec, with_joints: bool = True) -> None:
    """The gripper, and the wrist camera if the scene mounts one, on the arm's tool body."""
    add_gripper(spec, tool, scene.gripper, with_joints=with_joints)
    if scene.camera_mount == "wrist":
        add_wrist_camera(spec, tool, scene.camera_spec())


def fixed_camera_pose(spec: SceneSpec, offset=None) -> tuple[np.ndarray, np.ndarray]:
    """World position and MuJoCo-frame rotation (3x3) of the eye-to-hand camera (or of a camera
    at ``offset`` from the workspace centre, m, looking at it; default the spec's fixed camera's)."""
    cx, cy = spec.arm_spec().workspace_center
    target = np.array([cx, cy, TABLE_HEIGHT])
    pos = target + np.array(spec.fixed_camera_offset if offset is None else offset)
    back = pos - target
    back /= np.linalg.norm(back)  # MuJoCo camera -z looks at the target: z_cam = back
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(up, back)
    x /= np.linalg.norm(x)
    y = np.cross(back, x)
    return pos, np.column_stack([x, y, back])


OBJECT_CLASS = "object"  # default class of object geoms (contact bit 1)
MESH_DIGITS = 7  # significant digits of object mesh vertices (m): finer than float32 keeps anyway


def add_object(spec: mujoco.MjSpec, ob: ObjectModel, body: str, pos, quat) -> mujoco.MjsBody:
    """One free object made of convex mesh parts (``{body}_p{i}``), its mass split by part volume."""
    default = spec.find_default(OBJECT_CLASS)
    vols = [max(v, 1e-9) for v in ob.part_volumes_m3]
    total = sum(vols)
    b = spec.worldbody.add_body(name=body, pos=sig(pos), quat=sig(quat))
    b.add_freejoint(name=body)
    for i, (part, vol) in enumerate(zip(ob.parts, vols)):
        mesh = f"{body}_p{i}"
        spec.add_mesh(name=mesh, uservert=sig(part, MESH_DIGITS))
        b.add_geom(default, name=mesh, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh,
                   mass=sig([ob.mass_kg * vol / total], 6)[0], friction=[ob.friction, 0.01, 0.0001],
                   rgba=sig(ob.rgba, 4))
    return b


def _add_cell(spec: SceneSpec, model_spec: mujoco.MjSpec, walls: float | None) -> None:
    """Light, floor, table, workspace and place sites, fixed camera, pile walls."""
    arm, cam = spec.arm_spec(), spec.camera_spec()
    lo, hi = spec.workspace_bounds()
    cx, cy = arm.workspace_center
    tx, ty = spec.table_size
    world = model_spec.worldbody
    world.add_light(pos=[cx, cy, 2.0], dir=[0, 0, -1], diffuse=[0.6, 0.6, 0.6], castshadow=False)
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0, 0, -0.75], size=[3, 3, 0.1],
                   rgba=[0.3, 0.3, 0.3, 1], contype=1, conaffinity=5)
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, material="table",
                   size=[tx / 2, ty / 2, TABLE_THICKNESS / 2], pos=[cx, cy, TABLE_HEIGHT - TABLE_THICKNESS / 2],
                   contype=1, conaffinity=5, condim=3, friction=[0.6, 0.005, 0.0001])
    world.add_site(name="workspace", type=mujoco.mjtGeom.mjGEOM_BOX,
                   size=[(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, 0.0005], pos=[cx, cy, TABLE_HEIGHT],
                   rgba=[0.2, 0.6, 0.9, 0.25], group=5)
    world.add_site(name="place", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.04, 0.002, 0.005],
                   pos=[cx - 0.05, cy + 0.35 if spec.arm == "ur5" else cy + 0.30, TABLE_HEIGHT + 0.002],
                   rgba=[0.9, 0.4, 0.1, 0.5], group=5)
    if spec.camera_mount == "fixed":
        pos, R = fixed_camera_pose(spec)
        world.add_camera(name="fixed", pos=sig(pos), quat=sig(mat_to_quat(R)), fovy=float(f"{cam.render_fovy_deg:.6f}"))
    if spec.capture_camera_offset is not None:  # renders only: no body, nothing the physics sees
        pos, R = fixed_camera_pose(spec, spec.capture_camera_offset)
        world.add_camera(name="capture", pos=sig(pos), quat=sig(mat_to_quat(R)), fovy=float(f"{cam.render_fovy_deg:.6f}"))
    if walls:
        # a temporary box around the workspace for "pile" drops; disabled after the drop
        h, t = walls / 2, 0.005
        for k, (dx, dy, sx, sy) in enumerate(((h + t, 0, t, h), (-h - t, 0, t, h), (0, h + t, h, t), (0, -h - t, h, t))):
            world.add_geom(name=f"wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx, sy, 0.15],
                           pos=[cx + dx, cy + dy, TABLE_HEIGHT + 0.15], rgba=[1, 1, 1, 0.1], contype=1,
                           conaffinity=1, group=3)


def world_spec(spec: SceneSpec, placements: list[tuple[ObjectModel, np.ndarray, np.ndarray]],
               walls: float | None = None, mount: Callable[[mujoco.MjSpec], mujoco.MjsBody] | None = None
               ) -> mujoco.MjSpec:
    """The whole scene as an editable ``mujoco.MjSpec``. ``placements``: (object, position,
    quat wxyz) each; ``walls``: edge (m) of a temporary box around the workspace (pile drops).

    ``mount(model_spec)``: adds what carries the hand, with its actuators, and returns the body
    the hand mounts on; None: the suite's arm and its joint servos (``robots.add_arm``). The
    labeller's free-floating hand passes ``free_hand.add_gantry``."""
    arm, cam = spec.arm_spec(), spec.camera_spec()
    ms = configure(mujoco.MjSpec(), spec.timestep)
    ms.modelname = f"graspbench-{spec.arm}"
    ms.memory = 64 << 20
    ms.visual.global_.offwidth = max(cam.width, 640)
    ms.visual.global_.offheight = max(cam.height, 640)
    ms.visual.quality.shadowsize = 2048
    ms.visual.headlight.ambient = [0.35, 0.35, 0.35]
    ms.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    add_arm_default(ms)
    add_pad_default(ms)
    obj = ms.add_default(OBJECT_CLASS, ms.default)
    obj.geom.contype, obj.geom.conaffinity, obj.geom.condim, obj.geom.group = 1, 1, 4, 1
    soften(obj.geom)
    ms.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                   rgb1=[0.62, 0.56, 0.48], rgb2=[0.58, 0.52, 0.45], width=256, height=256)
    table = ms.add_material(name="table", texrepeat=[6, 6])
    textures = list(table.textures)
    textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    table.textures = textures
    _add_cell(spec, ms, walls)
    tool = add_arm(ms, ms.worldbody, arm) if mount is None else mount(ms)
    add_hand(ms, tool, spec)
    object_geoms = []
    for i, (ob, pos, quat) in enumerate(placements):
        add_object(ms, ob, f"obj{i}", pos, quat)
        object_geoms += [(f"obj{i}_p{k}", ob.friction) for k in range(len(ob.parts))]
    add_pad_pairs(ms, object_geoms, spec.gripper)
    if mount is None:
        add_arm_actuators(ms, arm)
    add_gripper_actuators(ms, spec.gripper)
    return ms


def compile_world(spec: SceneSpec, placements: list[tuple[ObjectModel, np.ndarray, np.ndarray]],
                  walls: float | None = None) -> mujoco.MjModel:
    """The compiled scene model (``world_spec``)."""
    return world_spec(spec, placements, walls).compile()
