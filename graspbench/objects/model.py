"""What an object is: :class:`ObjectModel`, the categories, the library's sizing constants and
the errors of the object modules (units: metres, kilograms, m^3).

A module of its own so that the object library (:mod:`graspbench.objects.library`), the mesh loaders
(:mod:`graspbench.objects.mesh_io`), the decomposition (:mod:`graspbench.objects.decomposition`) and the asset
build (:mod:`graspbench.objects.asset_build`) share these without importing one another;
:mod:`graspbench.objects.library` re-exports all of it.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.gripper_spec import DEFAULT_GRIPPER
from graspbench.resources import data_dir

CATEGORIES: tuple[str, ...] = ("box", "bottle", "can", "cup", "tool", "toy", "other")

DEFAULT_DENSITY_KG_M3 = 500.0  # density given to user meshes unless a suite or the CLI says otherwise (kg/m^3)
GRIPPER_MAX_OPENING_M = DEFAULT_GRIPPER.stroke_m  # widest parallel-jaw opening the library is sized for (m)
MAX_PARTS = 12  # convex parts per object (the default for user meshes too)
MAX_PARTS_LIMIT = 64  # most convex parts a user object set may ask for
DEFAULT_COACD_THRESHOLD = 0.05  # CoACD concavity threshold for user meshes (0-1; smaller: more, finer parts)
MAX_PART_VERTICES = 64  # vertices per convex part
NAMED_OBJECT_SETS = ("builtin", "ycb")  # object sets spelled by name (the rest: procedural spellings, folders)
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")

ASSETS_DIR = data_dir("assets") / "objects"  # the committed built-in library
INDEX_NAME = "index.json"
ASSET_FORMAT = 1
UNIT_M = 1e-6  # stored vertex coordinates are integer micrometres


class MeshError(GraspbenchError, ValueError):
    """A mesh file that cannot become an object; the message names the file."""


class ObjectSetError(GraspbenchError, ValueError):
    """An object set that cannot be read: an unknown name or folder, a bad scale or density."""


class GraspabilityWarning(UserWarning):
    """An object the library loaded but a parallel-jaw gripper probably cannot pick."""


class ObjectSetWarning(UserWarning):
    """A folder of meshes that loaded without some of its files; the one message lists each
    file left out and why."""


class UnknownObjectError(GraspbenchError, KeyError):
    """An object name that is not in the set; the message lists the valid names."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """One graspable object (object frame as in the module docstring).

    ``parts`` are convex parts, each N_i x 3 float64 vertices (m, object frame, read-only).
    ``mass_kg`` comes from an effective density times ``volume_m3`` (the volume of the original
    watertight mesh, or the summed hull volumes of the parts for a mesh that was not a closed
    manifold, :mod:`graspbench.objects.mesh_io`); ``friction`` is the sliding friction coefficient; ``size_m`` the
    axis-aligned extents of the parts (m). ``source`` is "builtin" or the mesh file's path.
    Compared by identity (``eq=False``): the fields hold numpy arrays.
    """

    name: str
    category: str
    parts: tuple[np.ndarray, ...]
    mass_kg: float
    friction: float
    size_m: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    source: str
    volume_m3: float

    @functools.cached_property
    def part_volumes_m3(self) -> tuple[float, ...]:
        """Volume of each convex part's hull (m^3): how the mass is shared among the parts."""
        from graspbench.objects.primitives import hull_volume

        return tuple(hull_volume(p) for p in self.parts)

    def __post_init__(self) -> None:
        if self.category not in CATEGORIES:
            raise ValueError(f"{self.name}: category {self.category!r} not in {CATEGORIES}")
        if not self.parts:
            raise ValueError(f"{self.name}: an object needs at least one convex part")


# ----------------------------------------------------------------------------- built-in library


def read_parts_file(path: Path) -> tuple[np.ndarray, ...]:
    """The convex parts (read-only N x 3 arrays, m) of a committed ``<name>.json`` parts file
    (vertex coordinates stored as integers of ``unit_m``)."""
    data = json.loads(Path(path).read_text())
    unit = float(data["unit_m"])
    parts = []
    for flat in data["parts"]:
        arr = np.asarray(flat, dtype=np.float64).reshape(-1, 3) * unit
        arr.setflags(write=False)
        parts.append(arr)
    return tuple(parts)


def object_from_entry(entry: dict, assets_dir: Path, source: str) -> ObjectModel:
    """The object one entry of a committed ``index.json`` describes (its parts read from the
    entry's file in ``assets_dir``); ``source`` is the ObjectModel's provenance."""
    return ObjectModel(
        name=entry["name"],
        category=entry["category"],
        parts=read_parts_file(Path(assets_dir) / entry["file"]),
        mass_kg=float(entry["mass_kg"]),
        friction=float(entry["friction"]),
        size_m=tuple(float(s) for s in entry["size_m"]),  # type: ignore[arg-type]
        rgba=tuple(float(c) for c in entry["rgba"]),  # type: ignore[arg-type]
        source=source,
        volume_m3=float(entry["volume_m3"]),
    )
