"""Scene specifications: every choice of a suite that shapes a world (``SceneSpec``), checked.

World frame: z up, origin at the arm base, which stands on the table top (z = 0). The
workspace is a box over the table centred at the arm's ``workspace_center``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.gripper_spec import DEFAULT_GRIPPER, GripperSpec
from graspbench.objects.library import DEFAULT_COACD_THRESHOLD, DEFAULT_DENSITY_KG_M3, MAX_PARTS
from graspbench.world.camera import CameraSpec, get_camera
from graspbench.world.depth_noise import DepthNoise
from graspbench.world.physics import TIMESTEP_S
from graspbench.world.robots import ArmSpec, get_arm


TABLE_HEIGHT = 0.0  # world z of the table top (m)
TABLE_THICKNESS = 0.04
LAYOUTS = ("scattered", "pile", "packed")
#: SceneSpec.graspable: which settled scenes a suite keeps (graspbench.world.settle.graspable_as_placed).
GRASPABLE = ("any", "from-above", "too-wide")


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
    # which settled scenes are kept (GRASPABLE; graspbench.world.settle.check_graspable): "any";
    # "from-above", every object as it lies narrower than the gripper encloses from above; "too-wide", none
    graspable: str = "any"
    # a camera that only captures: the policy's image rendered from a fixed camera at this offset
    # from the workspace centre (m, looking at it), the mount's own camera, hand and home pose kept
    # (dataset generate --camera-pose random); None: the mount's camera
    capture_camera_offset: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.depth_noise, Mapping) or self.depth_noise is None:
            object.__setattr__(self, "depth_noise", DepthNoise.from_dict(self.depth_noise))
        elif not isinstance(self.depth_noise, DepthNoise):
            raise ValueError(f"depth_noise must be a DepthNoise or a mapping, got {type(self.depth_noise).__name__}")
        for name in ("categories", "object_names", "n_objects", "table_size", "fixed_camera_offset",
                     "capture_camera_offset"):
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
        """The MuJoCo camera the policy sees through: "wrist" or "fixed", or "capture" where the
        spec has a capture-only camera (``capture_camera_offset``)."""
        if self.capture_camera_offset is not None:
            return "capture"
        return "wrist" if self.camera_mount == "wrist" else "fixed"

    @property
    def workspace_edge(self) -> float:
        return self.workspace_size if self.workspace_size is not None else self.arm_spec().workspace_size

    def workspace_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        cx, cy = self.arm_spec().workspace_center
        h = self.workspace_edge / 2
        return (np.array([cx - h, cy - h, TABLE_HEIGHT]), np.array([cx + h, cy + h, TABLE_HEIGHT + self.workspace_edge]))


def validate_spec(spec: SceneSpec) -> None:
    get_arm(spec.arm)
    get_camera(spec.camera)
    if spec.camera_mount not in ("wrist", "fixed"):
        raise ValueError(f"camera_mount must be 'wrist' or 'fixed', got {spec.camera_mount!r}")
    if spec.orientation not in ("upright", "random"):
        raise ValueError(f"orientation must be 'upright' or 'random', got {spec.orientation!r}")
    if spec.layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {spec.layout!r}")
    if spec.graspable not in GRASPABLE:
        raise ValueError(f"graspable must be one of {', '.join(GRASPABLE)}, got {spec.graspable!r}")
    lo_n, hi_n = spec.n_objects
    if not (1 <= lo_n <= hi_n <= 30):
        raise ValueError(f"n_objects must satisfy 1 <= min <= max <= 30, got {spec.n_objects}")
