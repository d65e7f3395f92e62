"""Seeded procedural objects: random shapes in the parallel-jaw gripper's size range, as an object set.

Grasp networks trained on labels from simulated grasps should not see only the built-in objects.
:func:`generate_objects` draws ``n`` random objects from a seed; the object set spelled
``"procedural:N:SEED"`` (``N`` objects, 1-10000, from the integer ``SEED`` >= 0) resolves through
:func:`graspbench.objects.library.get_object_set`, so a suite's ``[scene] object_set =
"procedural:64:0"`` and ``graspbench objects --set procedural:8:0`` use them like any set.

Objects and seeds
-----------------
Object ``i`` is named ``proc-%05d`` and depends only on ``(SEED, i)`` (its own
``SeedSequence``), never on ``N``: ``procedural:10:S`` is a prefix of ``procedural:100:S``,
and the same ``(N, SEED)`` gives byte-identical parts on every machine (vertex coordinates are
integer micrometres, as in the committed built-in assets). Half the draws are convex, half not:

convex (one part, the hull itself)
    ``box`` (chamfered, random proportions), ``cylinder`` (upright, 12-24 sections), ``prism``
    (a lying 3-8-gon bar), ``hull`` (hull of 8-30 random points in an ellipsoid), ``blob``
    (superellipsoid of power 1.3-4 with a random bulge, hulled)
non-convex, from convex primitives (the parts are those primitives, touching face to face)
    ``bracket`` (L, T or U of bars, standing or lying), ``dumbbell`` (a thin bar between two
    thick end prisms), ``mug`` (a cylinder with a three-bar handle)
non-convex meshes, through CoACD (:func:`graspbench.objects.decomposition.decompose`, cached on disk)
    ``bent_bar`` (a polygon section swept along a 60-200 degree arc), ``star`` (an extruded
    3-7-pointed star with random radii)

Every draw is set down on its stable facet, decomposed and checked by the same code as the
built-in catalogue (:func:`graspbench.objects.asset_build.build_bodies`): the narrower horizontal side
at most 0.07 m (the 0.085 m stroke less clearance), at least 0.015 m tall, largest extent
0.03-0.15 m, 0.02-1.0 kg at the project's default density (:data:`DEFAULT_DENSITY_KG_M3`),
friction 0.5-0.9 (like the built-in objects), at most 12 convex parts of 64 vertices, and a
stability margin of at least 1 mm. A draw that breaks any rule is redrawn from the same
object's stream, so the result still depends only on ``(SEED, i)``. The narrower horizontal
side is also at least 0.01 m, so every object is graspable across it.

Categories reuse the library's (:data:`CATEGORIES`): ``box`` for boxes, ``can`` for cylinders,
``cup`` for mugs, ``toy`` for prisms, brackets, dumbbells, bent bars and stars, ``other`` for
hulls and blobs. ``ObjectModel.source`` is ``"procedural:SEED:INDEX:KIND"``.

Generated objects are kept per process (CoACD's parts also on disk), so a run that builds one
scene per trial generates each object once. A 64-object set takes about 20 s on one core with an
empty cache (CoACD, about 1 s for each of the quarter of objects that need it) and about 1 s
from the disk cache. ``graspbench object-sheet --n 16 --seed 0 --out PNG`` draws a
contact sheet of a set (:func:`contact_sheet`). Units: metres, kilograms, m^3.
"""

from __future__ import annotations

import colorsys
import functools
import re

import numpy as np

from graspbench.objects.model import DEFAULT_DENSITY_KG_M3, UNIT_M, ObjectModel, ObjectSetError

PREFIX = "procedural"
MAX_OBJECTS = 10_000  # largest N of a "procedural:N:SEED" set
NAME_FORMAT = "proc-{:05d}"
_SALT = 0x70726F63  # keeps object streams apart from trial-seed streams of the same integer
_MAX_DRAWS = 64  # redraws per object before giving up (a few are typical)

# sizing rules checked before decomposition (the library's own checks follow in build_bodies)
MIN_GRASP_WIDTH_M = 0.01  # narrower horizontal side, lower bound (m)
MAX_GRASP_WIDTH_M = 0.07  # narrower horizontal side, upper bound (m): the library's rule
MIN_HEIGHT_M = 0.015
MIN_EXTENT_M, MAX_EXTENT_M = 0.03, 0.15  # largest extent (m)
MIN_MASS_KG, MAX_MASS_KG = 0.022, 0.95  # at the default density, inside the library's 0.02-1.0 kg

CONVEX_KINDS = ("box", "cylinder", "prism", "hull", "blob")
NONCONVEX_KINDS = ("bracket", "dumbbell", "mug", "bent_bar", "star")
KINDS = CONVEX_KINDS + NONCONVEX_KINDS
_CATEGORY = {"box": "box", "cylinder": "can", "prism": "toy", "hull": "other", "blob": "other",
             "bracket": "toy", "dumbbell": "toy", "mug": "cup", "bent_bar": "toy", "star": "toy"}

# CoACD's concavity threshold per kind (default 0.05, the catalogue's): an arc needs a finer one, or
# its few hulls bulge 10 % past the bar's inner side
_COACD_THRESHOLD = {"bent_bar": 0.03}

_SPELLING = re.compile(r"procedural:(\d+):(\d+)")
VALID_FORMS = "'builtin', 'ycb', 'procedural:N:SEED' (N objects 1-10000, SEED an integer >= 0) or a directory of mesh files"


class ProceduralError(ObjectSetError):
    """A procedural object that could not be drawn within the sizing rules (should not happen)."""


# ----------------------------------------------------------------------------- the set spelling


def is_procedural_spelling(name: str) -> bool:
    """True when ``name`` is meant as a procedural set (starts with ``procedural:``), well spelled or not."""
    return isinstance(name, str) and name.strip().lower().startswith(f"{PREFIX}:")


def parse_spelling(name: str) -> tuple[int, int]:
    """``"procedural:N:SEED"`` -> (N, SEED); anything else raises a one-line :class:`ObjectSetError`."""
    m = _SPELLING.fullmatch(name.strip()) if isinstance(name, str) else None
    if m is None:
        raise ObjectSetError(f"unknown object set {name!r}: use {VALID_FORMS}")
    n, seed = int(m.group(1)), int(m.group(2))
    if not 1 <= n <= MAX_OBJECTS:
        raise ObjectSetError(f"object set {name!r}: N = {n} objects, expected 1-{MAX_OBJECTS}; use {VALID_FORMS}")
    if seed >= 2**63:
        raise ObjectSetError(f"object set {name!r}: SEED must be below 2**63; use {VALID_FORMS}")
    return n, seed


# ----------------------------------------------------------------------------- shape families


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _flat_prism_x(radius: float, sides: int, length: float):
    """Regular ``sides``-gon prism of circumradius ``radius`` (m) along x from 0 to ``length``,
    a flat face at the bottom."""
    from graspbench.objects.primitives import circle, extrude, transform
    from graspbench.transforms import rot_y

    # extrude along z, then x -> -z: the section's face across +x becomes the bottom
    return transform(extrude(circle(radius, sides, np.pi / sides), length), R=rot_y(np.pi / 2))


def _box_at(lo: tuple[float, float, float], hi: tuple[float, float, float]):
    from graspbench.objects.primitives import box, transform

    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    return transform(box(tuple(hi_a - lo_a)), t=0.5 * (lo_a + hi_a))


def _convex_body(points: np.ndarray):
    """One convex body: the hull of ``points`` thinned to the part vertex limit, so the mesh and
    its part are the same solid (the volume and the part agree exactly)."""
    from graspbench.objects.catalogue import Body
    from graspbench.objects.decomposition import hull_vertices
    from graspbench.objects.primitives import convex_hull_mesh

    v, f = convex_hull_mesh(hull_vertices(points))
    return Body(v, f, convex=True)


def _draw_box(rng):
    from graspbench.objects.primitives import box, chamfered_box

    size = (_u(rng, 0.03, 0.15), _u(rng, 0.015, 0.07), _u(rng, 0.015, 0.12))
    c = _u(rng, 0.0, min(0.004, 0.2 * min(size)))
    mesh = chamfered_box(size, c) if c >= 0.0005 else box(size)
    return [_convex_body(mesh[0])]


def _draw_cylinder(rng):
    from graspbench.objects.primitives import cylinder

    v, _ = cylinder(_u(rng, 0.008, 0.034), _u(rng, 0.015, 0.15), int(rng.integers(12, 25)), _u(rng, 0, np.pi))
    return [_convex_body(v)]


def _draw_prism(rng):
    v, _ = _flat_prism_x(_u(rng, 0.012, 0.035), int(rng.integers(3, 9)), _u(rng, 0.03, 0.15))
    return [_convex_body(v)]


def _draw_hull(rng):
    axes = np.array([_u(rng, 0.015, 0.075), _u(rng, 0.008, 0.035), _u(rng, 0.008, 0.05)])
    n = int(rng.integers(8, 31))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(0.55, 1.0, size=(n, 1))
    return [_convex_body(d * r * axes)]


def _draw_blob(rng):
    from graspbench.objects.primitives import radial_blob, superellipsoid_radius

    radii = (_u(rng, 0.015, 0.07), _u(rng, 0.01, 0.035), _u(rng, 0.01, 0.05))
    power = _u(rng, 1.3, 4.0)
    bulge_dir = rng.normal(size=3)
    bulge_dir /= np.linalg.norm(bulge_dir)
    bulge = _u(rng, 0.0, 0.25)

    def radius(d: np.ndarray) -> np.ndarray:
        return superellipsoid_radius(d, radii, power) * (1.0 + bulge * (d @ bulge_dir))

    v, _ = radial_blob(radius, (0.0, 0.0, 0.0), 2)
    return [_convex_body(v)]


def _draw_bracket(rng):
    """L, T or U of bars drawn in the x-z plane (bar width ``t``), ``depth`` along y; lying flat
    (turned about x) half the time. The bars touch face to face, never overlap."""
    from graspbench.objects.primitives import transform
    from graspbench.transforms import rot_x

    t, depth = _u(rng, 0.008, 0.02), _u(rng, 0.015, 0.06)
    length, height = _u(rng, 0.04, 0.13), _u(rng, 0.035, 0.1)
    y0, y1 = -0.5 * depth, 0.5 * depth
    base = ((0.0, y0, 0.0), (length, y1, t))
    shape = ("L", "T", "U")[int(rng.integers(3))]
    if shape == "L":
        boxes = [base, ((0.0, y0, t), (t, y1, height))]
    elif shape == "T":
        x = _u(rng, 0.3, 0.7) * (length - t)
        boxes = [base, ((x, y0, t), (x + t, y1, height))]
    else:
        boxes = [base, ((0.0, y0, t), (t, y1, height)), ((length - t, y0, t), (length, y1, height))]
    lying = bool(rng.integers(2))
    meshes = [_box_at(lo, hi) for lo, hi in boxes]
    if lying:
        meshes = [transform(m, R=rot_x(np.pi / 2)) for m in meshes]
    return [_convex_body(m[0]) for m in meshes]


def _draw_dumbbell(rng):
    """A thin bar between two thicker end prisms, all along x on one axis (ends touch the bar)."""
    from graspbench.objects.primitives import transform

    rb = _u(rng, 0.005, 0.012)
    re_ = _u(rng, rb + 0.006, 0.03)
    lb, le = _u(rng, 0.03, 0.09), _u(rng, 0.012, 0.035)
    n_end, n_bar = int(rng.choice([4, 6, 8])), int(rng.choice([6, 8]))
    # the end prisms rest on a flat; the bar shares their axis (z = their inradius)
    z_axis = re_ * np.cos(np.pi / n_end)
    bar = transform(_flat_prism_x(rb, n_bar, lb), t=(0.0, 0.0, z_axis - rb * np.cos(np.pi / n_bar)))
    left = transform(_flat_prism_x(re_, n_end, le), t=(-le, 0.0, 0.0))
    right = transform(_flat_prism_x(re_, n_end, le), t=(lb, 0.0, 0.0))
    return [_convex_body(m[0]) for m in (left, bar, right)]


def _draw_mug(rng):
    """Upright cylinder with a handle of three bars on +x; the arms start 1-2 mm inside the wall
    (the overlap is well under 1 % of the volume), the outer bar touches both arms."""
    from graspbench.objects.primitives import cylinder

    sections = int(rng.integers(16, 25))
    r, h = _u(rng, 0.02, 0.034), _u(rng, 0.05, 0.11)
    ht, hw, reach = _u(rng, 0.006, 0.01), _u(rng, 0.004, 0.008), _u(rng, 0.012, 0.025)
    z_top = h - _u(rng, 0.008, 0.02)
    z_bot = _u(rng, 0.008, max(0.009, min(0.025, z_top - ht * 2 - 0.02)))
    x0 = r * np.cos(np.pi / sections) - hw * hw / r - 0.001  # inside the wall across the arm's width
    x1 = r + reach
    body = cylinder(r, h, sections)
    arms = [_box_at((x0, -hw, z_top - ht), (x1, hw, z_top)), _box_at((x0, -hw, z_bot), (x1, hw, z_bot + ht))]
    outer = _box_at((x1, -hw, z_bot), (x1 + ht, hw, z_top))
    return [_convex_body(m[0]) for m in (body, *arms, outer)]


def _draw_bent_bar(rng):
    """A regular-polygon section swept along a circular arc in the x-y plane, flat side down."""
    from graspbench.objects.catalogue import Body
    from graspbench.objects.primitives import circle, sweep

    rc, angle = _u(rng, 0.03, 0.1), np.radians(_u(rng, 60.0, 200.0))
    sides, rt = int(rng.integers(5, 9)), _u(rng, 0.007, 0.016)
    n = int(rng.integers(13, 22))
    a = np.linspace(-0.5 * angle, 0.5 * angle, n)
    taper = _u(rng, 0.7, 1.0)
    scales = np.linspace(1.0, taper, n)
    section = circle(rt, sides, -np.pi / 2 + np.pi / sides)  # an edge at the bottom (v = -z)
    z = scales * rt * np.cos(np.pi / sides)  # every section's bottom edge on z = 0
    path = np.column_stack([rc * np.sin(a), rc * np.cos(a), z])
    v, f = sweep(path, section, binormal=(0.0, 0.0, 1.0), scales=scales)
    return [Body(v, f, convex=False, max_parts=8)]


def _draw_star(rng):
    """An extruded star: 3-7 points, tips and notches at random radii; every notch lies 30-60 %
    inside the line between its two tips, so the outline is always concave."""
    from graspbench.objects.catalogue import Body
    from graspbench.objects.primitives import extrude

    k = int(rng.integers(3, 8))
    r_out = _u(rng, 0.02, 0.05)
    ang = np.pi / 2 + np.pi * np.arange(2 * k) / k + rng.uniform(-0.15, 0.15, 2 * k) * np.pi / k
    rad = rng.uniform(0.8, 1.0, 2 * k) * r_out
    tips = rad[0::2]
    # the chord between neighbouring tips passes the notch direction at about cos(pi / k) times their radius
    rad[1::2] = np.minimum(tips, np.roll(tips, -1)) * np.cos(np.pi / k) * rng.uniform(0.4, 0.7, k)
    outline = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    v, f = extrude(outline, _u(rng, 0.015, 0.05))
    return [Body(v, f, convex=False, max_parts=min(12, 2 * k))]


_DRAW = {"box": _draw_box, "cylinder": _draw_cylinder, "prism": _draw_prism, "hull": _draw_hull,
         "blob": _draw_blob, "bracket": _draw_bracket, "dumbbell": _draw_dumbbell, "mug": _draw_mug,
         "bent_bar": _draw_bent_bar, "star": _draw_star}


# ----------------------------------------------------------------------------- one object


def _fits(bodies) -> bool:
    """The sizing rules, checked on the design before any decomposition (cheap)."""
    from graspbench.objects.primitives import mesh_centroid, mesh_volume
    from graspbench.objects.rest_pose import rest_rotation

    vols = [mesh_volume(b.vertices, b.faces) for b in bodies]
    volume = float(sum(vols))
    if not MIN_MASS_KG <= DEFAULT_DENSITY_KG_M3 * volume <= MAX_MASS_KG:
        return False
    com = sum(v * mesh_centroid(b.vertices, b.faces) for v, b in zip(vols, bodies)) / volume
    all_v = np.concatenate([b.vertices for b in bodies])
    try:
        R, _ = rest_rotation(all_v, com)
    except ValueError:
        return False
    p = all_v @ R.T
    sx, sy, sz = p.max(axis=0) - p.min(axis=0)
    return (MIN_GRASP_WIDTH_M <= min(sx, sy) <= MAX_GRASP_WIDTH_M and sz >= MIN_HEIGHT_M
            and MIN_EXTENT_M <= max(sx, sy, sz) <= MAX_EXTENT_M)


def object_stream(seed: int, index: int) -> np.random.Generator:
    """The random stream of object ``index`` of set ``seed``: a function of (seed, index) only."""
    return np.random.default_rng(np.random.SeedSequence([_SALT, int(seed)], spawn_key=(int(index),)))


@functools.lru_cache(maxsize=4096)
def generate_object(seed: int, index: int) -> ObjectModel:
    """Object ``index`` of the procedural set ``seed`` at :data:`DEFAULT_DENSITY_KG_M3`
    (kept per process; non-convex meshes go through CoACD's disk cache)."""
    from graspbench.objects.asset_build import build_bodies
    from graspbench.objects.catalogue import ObjectSpec

    if index < 0 or seed < 0:
        raise ValueError(f"seed and index must be >= 0, got {seed}, {index}")
    rng = object_stream(seed, index)
    name = NAME_FORMAT.format(index)
    convex = bool(rng.integers(2))
    kinds = CONVEX_KINDS if convex else NONCONVEX_KINDS
    kind = kinds[int(rng.integers(len(kinds)))]
    hue = float(rng.uniform())
    rgb = colorsys.hsv_to_rgb(hue, _u(rng, 0.45, 0.85), _u(rng, 0.6, 0.95))
    rgba = tuple(round(c, 3) for c in rgb) + (1.0,)
    friction = round(_u(rng, 0.5, 0.9), 2)
    for _ in range(_MAX_DRAWS):
        bodies = _DRAW[kind](rng)
        if not _fits(bodies):
            continue
        spec = ObjectSpec(name, _CATEGORY[kind], DEFAULT_DENSITY_KG_M3, friction, rgba, lambda bodies=bodies: bodies,
                          _COACD_THRESHOLD.get(kind, 0.05))
        try:
            entry, q = build_bodies(spec, bodies, cache=True)
        except (RuntimeError, ValueError):
            continue  # e.g. CoACD's parts rest differently from the mesh: draw again
        if kind in NONCONVEX_KINDS and len(q) < 2:
            continue  # CoACD found it convex enough for one hull: not the kind it claims
        break
    else:
        raise ProceduralError(f"{name} (seed {seed}): no {kind} within the sizing rules in {_MAX_DRAWS} draws")
    parts = []
    for p in q:
        arr = np.ascontiguousarray(p * UNIT_M, dtype=np.float64)
        arr.setflags(write=False)
        parts.append(arr)
    return ObjectModel(
        name=name,
        category=entry["category"],
        parts=tuple(parts),
        mass_kg=float(entry["mass_kg"]),
        friction=float(entry["friction"]),
        size_m=tuple(float(s) for s in entry["size_m"]),  # type: ignore[arg-type]
        rgba=rgba,  # type: ignore[arg-type]
        source=f"{PREFIX}:{seed}:{index}:{kind}",
        volume_m3=float(entry["volume_m3"]),
    )


def object_kind(model: ObjectModel) -> str:
    """The shape family (one of :data:`KINDS`) of a procedural object."""
    if not model.source.startswith(f"{PREFIX}:"):
        raise ValueError(f"{model.name} is not a procedural object (source {model.source!r})")
    return model.source.rsplit(":", 1)[1]


def generate_objects(n: int, seed: int, *, density_kg_m3: float = DEFAULT_DENSITY_KG_M3) -> dict[str, ObjectModel]:
    """``n`` procedural objects of set ``seed`` by name (``proc-00000`` ...), in index order.

    Deterministic; object ``i`` depends only on (``seed``, ``i``). Masses are ``density_kg_m3``
    (kg/m^3) x volume; the shapes are drawn and checked at the default density, so they do not
    depend on it.
    """
    if not (isinstance(n, (int, np.integer)) and 1 <= n <= MAX_OBJECTS):
        raise ObjectSetError(f"n must be an integer 1-{MAX_OBJECTS}, got {n!r}")
    if not (isinstance(seed, (int, np.integer)) and 0 <= seed < 2**63):
        raise ObjectSetError(f"seed must be an integer >= 0, got {seed!r}")
    if not density_kg_m3 > 0:
        raise ObjectSetError(f"density_kg_m3 must be positive, got {density_kg_m3}")
    out: dict[str, ObjectModel] = {}
    for i in range(int(n)):
        ob = generate_object(int(seed), i)
        if density_kg_m3 != DEFAULT_DENSITY_KG_M3:
            from dataclasses import replace

            ob = replace(ob, mass_kg=float(density_kg_m3 * ob.volume_m3))
        out[ob.name] = ob
    return out


def object_set(name: str, *, scale: float = 1.0, density_kg_m3: float = DEFAULT_DENSITY_KG_M3) -> dict[str, ObjectModel]:
    """The set spelled ``"procedural:N:SEED"`` (``scale`` must be 1: it is for mesh folders)."""
    n, seed = parse_spelling(name)
    if scale != 1.0:
        raise ObjectSetError(f"object set {name!r}: scale = {scale} applies to mesh folders only; procedural objects are in metres")
    return generate_objects(n, seed, density_kg_m3=density_kg_m3)


# ----------------------------------------------------------------------------- contact sheet


def contact_sheet(objects: dict[str, ObjectModel], path, columns: int = 4):
    """PNG of ``objects`` resting on a table plane, one 3-D view each, every convex part drawn as
    its hull (edges show the parts); titles give name, kind, size (mm), mass (g) and parts.
    Returns the path written."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    from scipy.spatial import ConvexHull

    from graspbench._io import new_figure, save_figure

    obs = list(objects.values())
    rows = -(-len(obs) // columns)
    fig = new_figure(3.2 * columns, 3.2 * rows)
    light = np.array([0.4, -0.5, 0.77])
    light /= np.linalg.norm(light)
    for k, ob in enumerate(obs):
        ax = fig.add_subplot(rows, columns, k + 1, projection="3d")
        lo = np.min([p.min(axis=0) for p in ob.parts], axis=0)
        base = np.array(ob.rgba[:3])
        for j, p in enumerate(ob.parts):
            q = p - [0.0, 0.0, lo[2]]  # resting on z = 0
            hull = ConvexHull(q)
            tri = q[hull.simplices]
            normals = hull.equations[:, :3]
            shade = 0.45 + 0.55 * np.clip(normals @ light, 0.0, 1.0)
            tint = 1.0 - 0.12 * (j % 3)  # neighbouring parts a little apart in tone
            colours = np.clip(base[None, :] * shade[:, None] * tint, 0.0, 1.0)
            ax.add_collection3d(Poly3DCollection(tri * 1000, facecolors=colours, edgecolors=(0, 0, 0, 0.12),
                                                 linewidths=0.2))
        half = 0.5 * max(ob.size_m) * 1000 * 1.05
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_zlim(0, 2 * half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=28, azim=-60)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
        sx, sy, sz = (s * 1000 for s in ob.size_m)
        kind = object_kind(ob) if ob.source.startswith(f"{PREFIX}:") else ob.category
        ax.set_title(f"{ob.name} {kind}\n{sx:.0f} x {sy:.0f} x {sz:.0f} mm, {ob.mass_kg * 1000:.0f} g, "
                     f"{len(ob.parts)} part{'s' if len(ob.parts) > 1 else ''}", fontsize=8)
    return save_figure(fig, path)
