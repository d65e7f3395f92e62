"""Suite files (``scenes/*.toml``): which arm, camera, objects and layout, and the trial protocol.

A suite has four tables, every key optional except ``[suite] name``::

    [suite]        name, description, mode ("single" | "clutter"), trial_timeout_s (s, per trial)
    [scene]        arm, camera, camera_mount, object_set, object_scale, object_density_kg_m3,
                   object_set_strict, object_coacd_threshold, object_max_parts,
                   categories, objects, n_objects,
                   layout, orientation, min_spacing_m, workspace_size_m, fixed_camera_offset_m,
                   graspable ("any" | "from-above" | "too-wide": the settled scenes kept),
                   max_layout_tries (layouts drawn per seed before the seed is a harness error)
    [depth_noise]  model ("none" | "dex" | "kinect"), edge_holes, ... (see depth_noise.DepthNoise)
    [trial]        lift_height_m, hold_s, pregrasp_height_m, max_candidates, slip_tol_m,
                   turn_tol_deg, grasp_depth_m, max_clutter_attempts

A bad file raises ``SuiteError`` naming the file, the key and what was expected. Everything a
suite names is checked when it is loaded, not when its first trial runs: the object set (a
folder is loaded: mesh files that cannot be objects are left out and reported in one
``ObjectSetWarning``, each with the file and why, or, with ``object_set_strict = true``, are a
``SuiteError``; a folder with no usable file is always one; ``object_coacd_threshold`` (0-1]
and ``object_max_parts`` (1-64) set the folder's convex decomposition; a
``"procedural:N:SEED"`` set is generated, :mod:`graspbench.objects.procedural`), every category
and object name (with the close matches or the valid names), and whether ``n_objects`` objects
can fit on the table at all (:func:`check_fit`).
"""

from __future__ import annotations

import difflib
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from graspbench.renamed import renamed_hint
from graspbench.errors import GraspbenchError
from graspbench.objects.model import MAX_PARTS_LIMIT, NAMED_OBJECT_SETS
from graspbench.objects.procedural import is_procedural_spelling
from graspbench.params import TrialParams
from graspbench.resources import data_dir
from graspbench.world.layout import CENTRE_MARGIN_M, PACKED_SPACING_M
from graspbench.world.spec import GRASPABLE, LAYOUTS, SceneSpec

SUITES_DIR = data_dir("scenes")


class SuiteError(GraspbenchError, ValueError):
    """A suite file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    scene: SceneSpec
    trial: TrialParams
    path: str
    trial_timeout_s: float | None = None  # wall-clock limit of one trial (s); None: the runner's default

    @property
    def mode(self) -> str:
        return self.trial.mode


def _num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# key -> (SceneSpec/TrialParams field, checker, description of what is expected)
_SCENE_KEYS: dict[str, tuple[str, Any, str]] = {
    "arm": ("arm", lambda v: v in ("ur5", "rm65"), "'ur5' or 'rm65'"),
    "camera": ("camera", lambda v: v in ("d435i", "azure-kinect"), "'d435i' or 'azure-kinect'"),
    "camera_mount": ("camera_mount", lambda v: v in ("wrist", "fixed"), "'wrist' or 'fixed'"),
    "object_set": ("object_set", lambda v: isinstance(v, str) and v != "", "'builtin', 'ycb', 'procedural:N:SEED' or a folder of meshes"),
    "object_scale": ("object_scale", lambda v: _num(v) and 1e-5 <= v <= 10, "metres per mesh unit, e.g. 0.001 for millimetres"),
    "object_density_kg_m3": ("object_density_kg_m3", lambda v: _num(v) and 10 <= v <= 20000, "a density in kg/m^3, 10-20000"),
    "object_set_strict": ("object_set_strict", lambda v: isinstance(v, bool), "true or false"),
    "object_coacd_threshold": ("object_coacd_threshold", lambda v: _num(v) and 0 < v <= 1,
                               "CoACD's concavity threshold, a number in (0, 1] (smaller: finer parts)"),
    "object_max_parts": ("object_max_parts", lambda v: isinstance(v, int) and not isinstance(v, bool)
                         and 1 <= v <= MAX_PARTS_LIMIT, f"an integer 1-{MAX_PARTS_LIMIT}"),
    "categories": ("categories", lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v), "a list of category names"),
    "objects": ("object_names", lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v) and v, "a non-empty list of object names"),
    "n_objects": ("n_objects", lambda v: (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 30)
                  or (isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) for x in v) and 1 <= v[0] <= v[1] <= 30),
                  "an integer 1-30 or a [min, max] pair"),
    "layout": ("layout", lambda v: v in LAYOUTS, f"one of {', '.join(LAYOUTS)}"),
    "orientation": ("orientation", lambda v: v in ("upright", "random"), "'upright' or 'random'"),
    "min_spacing_m": ("min_spacing_m", lambda v: _num(v) and 0 <= v <= 0.2, "a gap in metres, 0-0.2"),
    "workspace_size_m": ("workspace_size", lambda v: _num(v) and 0.1 <= v <= 0.6, "an edge length in metres, 0.1-0.6"),
    "fixed_camera_offset_m": ("fixed_camera_offset", lambda v: isinstance(v, list) and len(v) == 3 and all(_num(x) for x in v),
                              "[dx, dy, dz] in metres from the workspace centre"),
    "settle_s": ("settle_s", lambda v: _num(v) and 0.1 <= v <= 5, "seconds, 0.1-5"),
    "max_layout_tries": ("max_layout_tries", lambda v: isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 200,
                         "an integer 1-200"),
    "graspable": ("graspable", lambda v: v in GRASPABLE, " or ".join(f"'{g}'" for g in GRASPABLE)),
}
_TRIAL_KEYS: dict[str, tuple[str, Any, str]] = {
    "lift_height_m": ("lift_height_m", lambda v: _num(v) and 0.05 <= v <= 0.4, "metres, 0.05-0.4"),
    "hold_s": ("hold_s", lambda v: _num(v) and 0 <= v <= 10, "seconds, 0-10"),
    "pregrasp_height_m": ("pregrasp_height_m", lambda v: _num(v) and 0.02 <= v <= 0.3, "metres, 0.02-0.3"),
    "max_candidates": ("max_candidates", lambda v: isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 20, "an integer 1-20"),
    "slip_tol_m": ("slip_tol_m", lambda v: _num(v) and 0 < v <= 0.1, "metres, 0-0.1"),
    "turn_tol_deg": ("turn_tol_deg", lambda v: _num(v) and 0 < v <= 90, "degrees, 0-90"),
    "grasp_depth_m": ("grasp_depth_m", lambda v: _num(v) and 0 <= v <= 0.1, "metres, 0-0.1"),
    "max_clutter_attempts": ("max_clutter_attempts", lambda v: isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 100, "an integer 1-100"),
}


def suite_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    return SUITES_DIR / f"{name_or_path}.toml"


def available_suites() -> list[str]:
    return sorted(p.stem for p in SUITES_DIR.glob("*.toml"))


def load_suite(name_or_path: str) -> Suite:
    """Load and validate a suite by name (``scenes/NAME.toml``) or by path."""
    path = suite_path(name_or_path)
    if not path.exists():
        raise SuiteError(f"unknown suite {name_or_path!r}{renamed_hint(str(name_or_path))}: no file {path}; known suites: {', '.join(available_suites())}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SuiteError(f"{path}: not valid TOML: {exc}") from None
    return parse_suite(data, str(path))


def _check_table(data: dict, table: str, path: str) -> dict:
    value = data.get(table, {})
    if not isinstance(value, dict):
        raise SuiteError(f"{path}: [{table}] must be a table")
    return value


def _parse_table(data: dict, table: str, keys: dict[str, tuple[str, Any, str]], path: str) -> dict[str, Any]:
    """Check every key of ``[table]`` against ``keys``; returns {field: value} (lists as tuples)."""
    out: dict[str, Any] = {}
    for key, value in _check_table(data, table, path).items():
        if key not in keys:
            raise SuiteError(f"{path}: unknown key {table}.{key}; expected one of {', '.join(sorted(keys))}")
        field, ok, expected = keys[key]
        if not ok(value):
            raise SuiteError(f"{path}: {table}.{key} = {value!r}: expected {expected}")
        out[field] = tuple(value) if isinstance(value, list) else value
    return out


def parse_suite(data: dict, path: str = "<suite>") -> Suite:
    known_tables = {"suite", "scene", "depth_noise", "trial"}
    for key in data:
        if key not in known_tables:
            raise SuiteError(f"{path}: unknown table or key {key!r}; expected one of {', '.join(sorted(known_tables))}")
    head = _check_table(data, "suite", path)
    for key in head:
        if key not in ("name", "description", "mode", "trial_timeout_s"):
            raise SuiteError(f"{path}: unknown key suite.{key}; expected name, description, mode or trial_timeout_s")
    name = head.get("name")
    if not isinstance(name, str) or not name:
        raise SuiteError(f"{path}: suite.name must be a non-empty string")
    mode = head.get("mode", "single")
    if mode not in ("single", "clutter"):
        raise SuiteError(f"{path}: suite.mode must be 'single' or 'clutter', got {mode!r}")
    timeout = head.get("trial_timeout_s")
    if timeout is not None and not (_num(timeout) and 0 < timeout <= 86400):
        raise SuiteError(f"{path}: suite.trial_timeout_s = {timeout!r}: expected seconds, 0-86400")
    scene_kw = _parse_table(data, "scene", _SCENE_KEYS, path)
    if scene_kw.get("object_set", "builtin") not in NAMED_OBJECT_SETS and not is_procedural_spelling(scene_kw["object_set"]):
        folder = Path(scene_kw["object_set"]).expanduser()
        if not folder.is_absolute() and Path(path).parent.joinpath(folder).is_dir():
            folder = Path(path).parent / folder  # relative to the suite file
        if not folder.is_dir():
            raise SuiteError(f"{path}: scene.object_set = {scene_kw['object_set']!r}: expected 'builtin', 'ycb', 'procedural:N:SEED' or a folder of meshes")
        scene_kw["object_set"] = str(folder.resolve())
    if "n_objects" in scene_kw and isinstance(scene_kw["n_objects"], int):
        scene_kw["n_objects"] = (scene_kw["n_objects"], scene_kw["n_objects"])
    noise = _check_table(data, "depth_noise", path)
    if noise:
        from graspbench.world.depth_noise import DepthNoise

        try:
            DepthNoise.from_dict(dict(noise))
        except (ValueError, TypeError) as exc:
            raise SuiteError(f"{path}: [depth_noise]: {exc}") from None
    scene_kw["depth_noise"] = dict(noise)
    trial_kw: dict[str, Any] = {"mode": mode, **_parse_table(data, "trial", _TRIAL_KEYS, path)}
    scene = SceneSpec(**scene_kw)
    if scene.camera_mount == "fixed" and "camera" not in scene_kw:
        scene = replace(scene, camera="azure-kinect")
    check_fit(scene, check_objects(scene, path), path)
    return Suite(name=name, description=str(head.get("description", "")), scene=scene,
                 trial=TrialParams(**trial_kw), path=path,
                 trial_timeout_s=None if timeout is None else float(timeout))


def check_objects(scene: SceneSpec, path: str = "<suite>") -> dict:
    """The objects ``scene`` draws from (its object set filtered by categories and names).

    Loads the object set (a folder's mesh files are read and decomposed here, then cached), so a
    bad file, an unknown category or an unknown object name is a :class:`SuiteError` naming the
    suite file and the key.
    """
    from graspbench.objects.library import CATEGORIES, get_object_set

    if scene.categories is not None:
        bad = [c for c in scene.categories if c not in CATEGORIES]
        if bad:
            raise SuiteError(f"{path}: scene.categories: unknown categor{'y' if len(bad) == 1 else 'ies'} "
                             f"{', '.join(map(repr, bad))}; expected any of {', '.join(CATEGORIES)}")
    try:
        library = get_object_set(scene.object_set, **scene.object_set_options())
    except GraspbenchError as exc:
        raise SuiteError(f"{path}: scene.object_set = {scene.object_set!r}: {exc}") from None
    if scene.object_names is not None:
        for name in scene.object_names:
            if name not in library:
                close = difflib.get_close_matches(name, list(library), n=3, cutoff=0.6)
                hint = (f"did you mean {' or '.join(map(repr, close))}?" if close
                        else f"valid names: {', '.join(sorted(library))}")
                raise SuiteError(f"{path}: scene.objects: no object {name!r} in object set {scene.object_set!r}; {hint}")
    chosen = {k: o for k, o in library.items()
              if (scene.categories is None or o.category in scene.categories)
              and (scene.object_names is None or k in scene.object_names)}
    if not chosen:
        raise SuiteError(f"{path}: scene.categories = {list(scene.categories or [])} and scene.objects = "
                         f"{list(scene.object_names or [])} select no object: none of those objects is in those categories")
    return chosen


def _min_footprint_m2(ob, spacing: float, upright: bool) -> float:
    """A lower bound (m^2) of the rectangle one object takes on the table in a layout.

    Upright: its bounding rectangle grown by the spacing, ``(sx + s)(sy + s)`` at any yaw.
    Dropped in a random pose: the rectangle's area A times the object's height in that pose is
    at least its volume, and that height is at most its diameter d, so A >= V / d and the grown
    rectangle >= (sqrt(V / d) + s)^2.
    """
    sx, sy, sz = ob.size_m
    if upright:
        return (sx + spacing) * (sy + spacing)
    diameter = math.sqrt(sx * sx + sy * sy + sz * sz)
    return (math.sqrt(ob.volume_m3 / diameter) + spacing) ** 2


def check_fit(scene: SceneSpec, objects: dict, path: str = "<suite>") -> None:
    """Reject an ``n_objects`` that can never be laid out without overlap.

    The rule (conservative: it rejects only what can never fit, so an accepted suite may still
    need several layout tries per seed): take the largest ``n_objects`` and the smallest
    selection the scene could draw (the smallest distinct objects, or copies of the smallest when
    it needs more than the set holds). Their footprints (:func:`_min_footprint_m2`, grown by
    ``min_spacing_m``, or 3 mm for "packed") must not overlap, and every footprint lies inside
    the workspace square widened on each side by the most any object may overhang its edge (its
    bounding-circle radius plus half the spacing, less the centre margin of scene.sample_layout
    for upright objects: an over-estimate). If the footprints' total area exceeds that square's,
    no layout exists. "pile" layouts stack objects and are not checked.
    """
    if scene.layout == "pile":
        return
    n = scene.n_objects[1]
    spacing = scene.min_spacing_m if scene.layout == "scattered" else PACKED_SPACING_M
    upright = not (scene.orientation == "random" and scene.layout == "scattered")
    areas = sorted(_min_footprint_m2(o, spacing, upright) for o in objects.values())
    need = sum(areas[:n]) if n <= len(areas) else n * areas[0]
    radius = max(0.5 * math.hypot(*(o.size_m[:2] if upright else o.size_m)) for o in objects.values())
    # centres stay CENTRE_MARGIN_M inside the edge (less for small objects): upright footprints,
    # centred on the object, overhang by at most r + s/2 - margin; tumbled ones by r + s/2
    overhang = max(radius + spacing / 2 - CENTRE_MARGIN_M, spacing / 2) if upright else radius + spacing / 2
    side = scene.workspace_edge + 2 * overhang
    if need > side * side:
        raise SuiteError(
            f"{path}: scene.n_objects = {n}: expected at most as many objects as fit on the table; their "
            f"footprints need at least {need:.4f} m^2 with {spacing * 1000:g} mm spacing, the "
            f"{scene.workspace_edge:g} m workspace offers at most {side * side:.4f} m^2 "
            "(lower n_objects or min_spacing_m, or enlarge workspace_size_m)"
        )
