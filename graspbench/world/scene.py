"""Scenes: an arm with the gripper, a table, a camera and objects, laid out from a seed and settled.

``SceneSpec`` holds every choice of a suite that shapes the world; ``build_world(spec, seed)``
turns it into a settled MuJoCo ``World``. Every random choice comes from
``numpy.random.SeedSequence(seed)``, so the same (spec, seed) gives a bit-identical settled
state on every run.

World frame: z up, origin at the arm base, which stands on the table top (z = 0). The
workspace is a box over the table centred at the arm's ``workspace_center``.

Contact filter bits: 1 = table, floor and objects; 2 = arm and hand links (they hit the table
and objects, never each other); 4 = finger pads (they hit the table; pad-object contacts are
explicit pairs, see ``gripper.add_pad_pairs``).

Models are composed with MuJoCo's model-editing API (``mujoco.MjSpec``): ``robots.add_arm``,
``gripper.add_gripper`` and ``add_wrist_camera`` build the arm and hand, ``world_spec`` adds the
cell and the objects; ``ik_model_spec`` is the same arm and hand alone.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.gripper_spec import DEFAULT_GRIPPER, GripperSpec
from graspbench.objects.library import DEFAULT_COACD_THRESHOLD, DEFAULT_DENSITY_KG_M3, MAX_PARTS
from graspbench.params import AT_REST_SPEED_M_S, AT_REST_SPIN_RAD_S, WORKSPACE_MARGIN_M
from graspbench.transforms import mat_to_quat, rot_z
from graspbench.world.camera import CameraSpec, get_camera
from graspbench.world.depth_noise import DepthNoise
from graspbench.world.gripper import (add_gripper, add_gripper_actuators, add_pad_default, add_pad_pairs,
                                      finger_target_for_width)
from graspbench.world.motion import IKSolver
from graspbench.world.physics import TIMESTEP_S, configure, sig, soften
from graspbench.world.robots import (ARM_CLASS, ArmSpec, add_arm, add_arm_actuators, add_arm_default, arm_model_spec,
                                     get_arm)

if TYPE_CHECKING:
    from graspbench.objects.library import ObjectModel

TABLE_HEIGHT = 0.0  # world z of the table top (m)
TABLE_THICKNESS = 0.04
LAYOUTS = ("scattered", "pile", "packed")
# MuJoCo counts these and silently resets a diverged state: any of them means "unstable"
DIVERGENCE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                       mujoco.mjtWarning.mjWARN_BADQVEL)
_DIVERGENCE_IDS = np.array([int(w) for w in DIVERGENCE_WARNINGS])  # indices into MjData.warning
PACKED_SPACING_M = 0.003  # gap (m) "packed" and "pile" layouts keep between footprints
CENTRE_MARGIN_M = 0.03  # object centres are laid out at least this far inside the workspace edge
# a freshly settled scene is valid only when every object moves slower than these (m/s, rad/s)
VALID_SPEED_M_S = 0.01
VALID_SPIN_RAD_S = 0.1
SETTLE_CHUNK_S = 0.1  # settling steps this long between at-rest checks (s)

# Eye-in-hand camera on the gripper housing, in the tool frame (z = approach, x = closing axis):
# offset sideways along y so the fingers stay out of the view, optical axis along tool z.
WRIST_CAMERA_POS = (0.0, 0.075, 0.045)
WRIST_CAMERA_HEIGHT = 0.55  # camera height above the table at home (m)
# MuJoCo camera axes in the tool frame: looks along tool +z, image x along tool -x, up tool +y.
WRIST_CAMERA_R = np.column_stack([[-1, 0, 0], [0, 1, 0], [0, 0, -1]]).astype(float)


class SceneError(GraspbenchError, RuntimeError):
    """No valid scene could be laid out for a seed."""


@dataclass(frozen=True)
class SceneSpec:
    """Everything that shapes a scene. Units: metres, kg, seconds."""

    arm: str = "ur5"
    camera: str = "d435i"
    camera_mount: str = "wrist"  # "wrist" (eye-in-hand) or "fixed" (eye-to-hand)
    # fixed camera: position relative to the workspace centre (m), looking at the centre
    fixed_camera_offset: tuple[float, float, float] = (0.42, 0.0, 0.50)
    object_set: str = "builtin"  # or "procedural:N:SEED", or a folder of OBJ/STL/PLY/GLB meshes
    object_scale: float = 1.0  # metres per mesh unit of a user folder (0.001 for millimetres)
    object_density_kg_m3: float = DEFAULT_DENSITY_KG_M3  # mass of user meshes = density x volume
    object_set_strict: bool = False  # a bad mesh file in the folder is an error, not left out with a warning
    object_coacd_threshold: float = DEFAULT_COACD_THRESHOLD  # CoACD concavity threshold for the folder's meshes
    object_max_parts: int = MAX_PARTS  # convex parts per object of the folder's meshes
    categories: tuple[str, ...] | None = None
    object_names: tuple[str, ...] | None = None
    n_objects: tuple[int, int] = (1, 1)  # inclusive range, drawn per seed
    layout: str = "scattered"
    orientation: str = "upright"  # "upright" (canonical pose, random yaw) or "random" (dropped in any pose)
    min_spacing_m: float = 0.02  # gap between bounding circles in "scattered" layouts
    workspace_size: float | None = None  # edge of the workspace cube (m); None: the arm's
    table_size: tuple[float, float] = (1.2, 1.2)
    depth_noise: DepthNoise = DepthNoise()  # a mapping (a suite's [depth_noise] table) is parsed once here
    gripper: GripperSpec = DEFAULT_GRIPPER
    settle_s: float = 0.5
    max_settle_s: float = 2.0
    max_layout_tries: int = 20
    timestep: float = TIMESTEP_S

    def __post_init__(self) -> None:
        if isinstance(self.depth_noise, Mapping) or self.depth_noise is None:
            object.__setattr__(self, "depth_noise", DepthNoise.from_dict(self.depth_noise))
        elif not isinstance(self.depth_noise, DepthNoise):
            raise ValueError(f"depth_noise must be a DepthNoise or a mapping, got {type(self.depth_noise).__name__}")
        for name in ("categories", "object_names", "n_objects", "table_size", "fixed_camera_offset"):
            value = getattr(self, name)
            if isinstance(value, list):  # hashable, so a spec can key a cache
                object.__setattr__(self, name, tuple(value))

    def object_set_options(self) -> dict:
        """The keywords of :func:`graspbench.objects.library.get_object_set` this scene loads its object
        set with (the same everywhere, so a folder is loaded, and warns, once per process)."""
        return {"scale": self.object_scale, "density_kg_m3": self.object_density_kg_m3,
                "strict": self.object_set_strict, "coacd_threshold": self.object_coacd_threshold,
                "max_parts": self.object_max_parts}

    def arm_spec(self) -> ArmSpec:
        return get_arm(self.arm)

    def camera_spec(self) -> CameraSpec:
        return get_camera(self.camera)

    @property
    def camera_name(self) -> str:
        """The MuJoCo camera the policy sees through: "wrist" or "fixed"."""
        return "wrist" if self.camera_mount == "wrist" else "fixed"

    @property
    def workspace_edge(self) -> float:
        return self.workspace_size if self.workspace_size is not None else self.arm_spec().workspace_size

    def workspace_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        cx, cy = self.arm_spec().workspace_center
        h = self.workspace_edge / 2
        return (np.array([cx - h, cy - h, TABLE_HEIGHT]), np.array([cx + h, cy + h, TABLE_HEIGHT + self.workspace_edge]))


@dataclass
class PlacedObject:
    model: ObjectModel
    body: str
    body_id: int = -1
    qpos_adr: int = -1
    geom_ids: tuple[int, ...] = ()
    removed: bool = False  # taken off the table in a clutter-removal round


@dataclass
class World:
    """A compiled, settled scene: the model, its state and where the arm, hand and objects are in it.

    It holds nothing about any one grasp attempt: observations, targets and outcomes are passed
    and returned explicitly (``capture.observe``, ``grasp.execute_grasp``). ``home_q`` and the
    ``arm_*`` indices are those of the joints that carry the hand: the arm's, or the gantry's
    in the labeller's free-hand world (``free_hand.free_hand_world``).
    """

    spec: SceneSpec
    seed: int
    model: mujoco.MjModel
    data: mujoco.MjData
    objects: list[PlacedObject]
    home_q: np.ndarray
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    arm_actuators: np.ndarray
    finger_actuators: np.ndarray
    finger_qpos_adr: np.ndarray
    layout_tries: int = 1
    settle_time_s: float = 0.0

    @property
    def table_height(self) -> float:
        return TABLE_HEIGHT

    def object_poses(self) -> list[dict]:
        out = []
        for ob in self.objects:
            q = self.data.qpos[ob.qpos_adr: ob.qpos_adr + 7]
            out.append({"name": ob.model.name, "category": ob.model.category,
                        "position": [round(float(x), 6) for x in q[:3]],
                        "quat_wxyz": [round(float(x), 6) for x in q[3:]]})
        return out


# ----------------------------------------------------------------------------- hand + camera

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


def _hand_key(spec: SceneSpec) -> SceneSpec:
    """The spec reduced to what shapes the arm-and-hand model and its home pose: arm, gripper,
    camera and camera mount (everything else at its default), so every suite with the same hand
    shares one cached IK model and home pose."""
    return SceneSpec(arm=spec.arm, camera=spec.camera, camera_mount=spec.camera_mount, gripper=spec.gripper)


def ik_model_spec(spec: SceneSpec) -> mujoco.MjSpec:
    """The arm + rigid hand (+ wrist camera) alone, base at the origin, as an editable spec."""
    model_spec, tool = arm_model_spec(spec.arm_spec())
    add_pad_default(model_spec)
    add_hand(model_spec, tool, spec, with_joints=False)
    return model_spec


def ik_model(spec: SceneSpec) -> mujoco.MjModel:
    """Arm + hand (+ wrist camera) alone, base at the origin: the model IK is solved on.

    Cached per (arm, gripper, camera, mount); treat it as read-only."""
    return _ik_model_cached(_hand_key(spec))


@functools.lru_cache(maxsize=None)
def _ik_model_cached(key: SceneSpec) -> mujoco.MjModel:
    return ik_model_spec(key).compile()


def ik_solver(spec: SceneSpec) -> IKSolver:
    """A fresh IK solver on the spec's arm-and-hand model (``ik_model``)."""
    return IKSolver(ik_model(spec), spec.arm_spec())


def fixed_camera_pose(spec: SceneSpec) -> tuple[np.ndarray, np.ndarray]:
    """World position and MuJoCo-frame rotation (3x3) of the eye-to-hand camera."""
    cx, cy = spec.arm_spec().workspace_center
    target = np.array([cx, cy, TABLE_HEIGHT])
    pos = target + np.array(spec.fixed_camera_offset)
    back = pos - target
    back /= np.linalg.norm(back)  # MuJoCo camera -z looks at the target: z_cam = back
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(up, back)
    x /= np.linalg.norm(x)
    y = np.cross(back, x)
    return pos, np.column_stack([x, y, back])


def home_tcp_target(spec: SceneSpec) -> tuple[str, np.ndarray, np.ndarray]:
    """(site, position, rotation) the home configuration puts in place.

    Wrist camera: the camera straight above the table centre, optical axis down. Fixed camera:
    the TCP pointing down, beside the workspace and out of the camera's view.
    """
    cx, cy = spec.arm_spec().workspace_center
    R_down = np.column_stack([[1, 0, 0], [0, -1, 0], [0, 0, -1]]).astype(float)  # tool z down
    if spec.camera_mount == "wrist":
        return "site:wrist_camera", np.array([cx, cy, TABLE_HEIGHT + WRIST_CAMERA_HEIGHT]), R_down @ WRIST_CAMERA_R
    return "site:tcp", np.array([0.15, 0.25, TABLE_HEIGHT + 0.30]), R_down


# ----------------------------------------------------------------------------- world model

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


# ----------------------------------------------------------------------------- layouts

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


# ----------------------------------------------------------------------------- build + settle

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


def bind_world(spec: SceneSpec, model: mujoco.MjModel, data: mujoco.MjData, objects: list[ObjectModel], seed: int,
               joints: tuple[str, ...] | None = None, home_q: np.ndarray | None = None) -> World:
    """The ``World`` of a compiled scene: objects ``obj0``.., the joints that carry the hand and
    their servos (named ``joints``, each actuator named as its joint; None: the suite's arm) and
    their home pose (rad or m; None: the arm's ``home_configuration``)."""
    joint_names = spec.arm_spec().joint_names if joints is None else tuple(joints)
    placed = []
    for i, ob in enumerate(objects):
        b = model.body(f"obj{i}")
        jnt = model.jnt_qposadr[model.body_jntadr[b.id]]
        geoms = tuple(g for g in range(model.ngeom) if model.geom_bodyid[g] == b.id)
        placed.append(PlacedObject(ob, f"obj{i}", b.id, int(jnt), geoms))
    jids = [model.joint(n).id for n in joint_names]
    return World(
        spec=spec, seed=seed, model=model, data=data, objects=placed,
        home_q=home_configuration(spec) if home_q is None else np.asarray(home_q, dtype=float),
        arm_qpos_adr=np.array([model.jnt_qposadr[j] for j in jids]),
        arm_dof_adr=np.array([model.jnt_dofadr[j] for j in jids]),
        arm_actuators=np.array([model.actuator(n).id for n in joint_names]),
        finger_actuators=np.array([model.actuator(f"finger_{s}").id for s in ("left", "right")]),
        finger_qpos_adr=np.array([model.jnt_qposadr[model.joint(f"finger_{s}").id] for s in ("left", "right")]),
    )


def robot_geoms(world: World) -> np.ndarray:
    """Per geom of the world's model, whether it belongs to the robot: a body that is neither
    the world body (table, floor) nor an object."""
    body = world.model.geom_bodyid
    return (body != 0) & ~np.isin(body, [ob.body_id for ob in world.objects])


def set_arm_home(world: World, opening_m: float | None = None) -> None:
    d = world.data
    d.qpos[world.arm_qpos_adr] = world.home_q
    d.ctrl[world.arm_actuators] = world.home_q
    width = world.spec.gripper.stroke_m if opening_m is None else opening_m
    d.ctrl[world.finger_actuators] = finger_target_for_width(width, world.spec.gripper)
    d.qpos[world.finger_qpos_adr] = d.ctrl[world.finger_actuators]


def build_world(spec: SceneSpec, seed: int) -> World:
    """Lay out, compile and settle a scene; resample (deterministically) until it is valid."""
    validate_spec(spec)
    root = np.random.SeedSequence(seed)
    choice_ss, *layout_ss = root.spawn(1 + spec.max_layout_tries)
    choice_rng = np.random.default_rng(choice_ss)
    objects = choose_objects(spec, choice_rng)
    last_reason = ""
    for attempt, ss in enumerate(layout_ss, start=1):
        if attempt > 1 and (attempt - 1) % 5 == 0:
            objects = choose_objects(spec, choice_rng)  # these objects would not fit: draw others
        rng = np.random.default_rng(ss)
        try:
            placements = sample_layout(spec, objects, rng)
        except SceneError as exc:
            last_reason = str(exc)
            continue
        world = world_from_placements(spec, placements, seed)
        ok, reason = check_valid(world)
        if ok:
            world.layout_tries = attempt
            return world
        last_reason = reason
    raise SceneError(f"no valid layout for seed {seed} in {spec.max_layout_tries} tries: {last_reason}")


def world_from_placements(spec: SceneSpec, placements, seed: int = 0) -> World:
    """Compile a scene from explicit (object, position, quat wxyz) placements and settle it.

    ``build_world`` samples the placements from a seed; tests and controlled experiments
    (a 3 kg object, a grasp beside an object) place objects by hand with this.
    """
    walls = spec.workspace_edge * 0.8 if spec.layout == "pile" else None
    model = compile_world(spec, placements, walls)
    data = mujoco.MjData(model)
    world = bind_world(spec, model, data, [p[0] for p in placements], seed)
    set_arm_home(world)
    mujoco.mj_forward(model, data)
    world.settle_time_s = settle(world, walls=walls is not None)
    return world


def object_speeds(world: World) -> tuple[float, float]:
    """Largest linear (m/s) and angular (rad/s) speed of any object."""
    lin, ang = 0.0, 0.0
    m, d = world.model, world.data
    for ob in world.objects:
        dof = m.jnt_dofadr[m.body_jntadr[ob.body_id]]
        v = d.qvel[dof: dof + 6]
        lin = max(lin, float(np.linalg.norm(v[:3])))
        ang = max(ang, float(np.linalg.norm(v[3:])))
    return lin, ang


def at_rest(world: World) -> bool:
    """Every object moves slower than ``AT_REST_SPEED_M_S`` and turns slower than
    ``AT_REST_SPIN_RAD_S`` (the protocol's "at rest", ``params.py``)."""
    lin, ang = object_speeds(world)
    return lin < AT_REST_SPEED_M_S and ang < AT_REST_SPIN_RAD_S


def settle(world: World, walls: bool = False) -> float:
    """Step with the arm holding home until every object is at rest; returns simulated seconds."""
    m, d, spec = world.model, world.data, world.spec
    steps = int(round(spec.settle_s / m.opt.timestep))
    t = 0.0
    if walls:
        mujoco.mj_step(m, d, nstep=int(round(0.8 / m.opt.timestep)))
        t += 0.8
        for k in range(4):
            g = m.geom(f"wall{k}").id
            m.geom_contype[g] = 0
            m.geom_conaffinity[g] = 0
    mujoco.mj_step(m, d, nstep=steps)
    t += spec.settle_s
    chunk = int(round(SETTLE_CHUNK_S / m.opt.timestep))
    while t < spec.max_settle_s:
        if at_rest(world):
            break
        mujoco.mj_step(m, d, nstep=chunk)
        t += SETTLE_CHUNK_S
    return t


def diverged(data: mujoco.MjData) -> bool:
    """True once MuJoCo has flagged (and silently reset) a diverged state in this data.

    A valid world starts with no such warning (``check_valid``), so any count above zero
    during its life means the simulation blew up at some point."""
    return bool(data.warning.number[_DIVERGENCE_IDS].any())


def check_valid(world: World, penetration_tol: float = 0.003) -> tuple[bool, str]:
    """All objects on the table, inside the workspace, at rest, no deep interpenetration."""
    d, spec = world.data, world.spec
    lo, hi = spec.workspace_bounds()
    if diverged(d) or not np.all(np.isfinite(d.qpos)):
        return False, "simulation diverged while settling"
    margin = WORKSPACE_MARGIN_M
    for ob in world.objects:
        p = d.xpos[ob.body_id]
        if p[2] < TABLE_HEIGHT - 0.01:
            return False, f"{ob.model.name} fell off the table"
        if np.any(p[:2] < lo[:2] - margin) or np.any(p[:2] > hi[:2] + margin):
            return False, f"{ob.model.name} left the workspace"
    lin, ang = object_speeds(world)
    if lin > VALID_SPEED_M_S or ang > VALID_SPIN_RAD_S:
        return False, f"objects still moving ({lin:.3f} m/s, {ang:.3f} rad/s)"
    obj_geoms = {g for ob in world.objects for g in ob.geom_ids}
    for i in range(d.ncon):
        c = d.contact[i]
        if (c.geom1 in obj_geoms or c.geom2 in obj_geoms) and c.dist < -penetration_tol:
            return False, f"interpenetration {-c.dist * 1000:.1f} mm"
    return True, ""


def validate_spec(spec: SceneSpec) -> None:
    get_arm(spec.arm)
    get_camera(spec.camera)
    if spec.camera_mount not in ("wrist", "fixed"):
        raise ValueError(f"camera_mount must be 'wrist' or 'fixed', got {spec.camera_mount!r}")
    if spec.orientation not in ("upright", "random"):
        raise ValueError(f"orientation must be 'upright' or 'random', got {spec.orientation!r}")
    if spec.layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {spec.layout!r}")
    lo_n, hi_n = spec.n_objects
    if not (1 <= lo_n <= hi_n <= 30):
        raise ValueError(f"n_objects must satisfy 1 <= min <= max <= 30, got {spec.n_objects}")


# ----------------------------------------------------------------------------- home

@functools.lru_cache(maxsize=None)
def _home_cached(key: SceneSpec) -> tuple[float, ...]:
    solver = ik_solver(key)
    frame, pos, R = home_tcp_target(key)
    q = solver.solve(pos, R, q_init=np.array(key.arm_spec().home_q), frame=frame, tol_m=1e-5, tol_rad=1e-4, max_iters=500)
    if q is None:
        raise SceneError(f"no home configuration for {key.arm} with camera mount {key.camera_mount}")
    return tuple(float(x) for x in q)


def home_configuration(spec: SceneSpec) -> np.ndarray:
    """Joint angles (rad) of the home pose (see ``home_tcp_target``); cached per (arm, gripper,
    camera, mount), like ``ik_model``."""
    return np.array(_home_cached(_hand_key(spec)))

