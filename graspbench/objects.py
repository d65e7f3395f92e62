"""The object library: built-in objects, user mesh folders, convex decomposition.

Object frame
------------
z up; the object rests stably on a table (its lowest vertex at ``-size_m[2] / 2``) when the
frame is upright; the origin is the centre of the axis-aligned bounding box of the collision
parts. Units are metres, kilograms, m^3.

Built-in library
----------------
The catalogue (:mod:`graspbench.meshes`) is decomposed once by ``python -m graspbench.objects
build-assets`` into ``assets/objects/`` (``index.json`` plus one ``<name>.json`` of convex parts
per object, vertex coordinates stored as integer micrometres). :func:`builtin_library` only reads
those files, so a fresh clone needs neither CoACD nor trimesh to load it.

User meshes
-----------
:func:`load_object_set` turns a folder of OBJ/STL/PLY/GLB files into objects. Meshes are
repaired (winding, small holes) only when the result is a closed manifold; otherwise a
:class:`MeshError` naming the file is raised. Each mesh is set down on its stable facet nearest
to its own -z, and objects wider than the gripper opening in every horizontal direction load
with a :class:`GraspabilityWarning` (they stay in the set; a trial on them will simply fail).
"""

from __future__ import annotations

from graspbench.errors import GraspbenchError

import argparse
import functools
import hashlib
import json
import os
import sys
import time
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CATEGORIES: tuple[str, ...] = ("box", "bottle", "can", "cup", "tool", "toy", "other")

GRIPPER_MAX_OPENING_M = 0.085  # widest parallel-jaw opening the library is sized for (m)
MAX_PARTS = 12  # convex parts per object
MAX_PART_VERTICES = 64  # vertices per convex part
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")

ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets" / "objects"
_INDEX_NAME = "index.json"
_ASSET_FORMAT = 1
_UNIT_M = 1e-6  # stored vertex coordinates are integer micrometres
_CACHE_VERSION = "graspbench-coacd-v1"

# Every CoACD argument besides threshold / max_convex_hull; all of them enter the cache key.
COACD_PARAMS: dict[str, object] = {
    "preprocess_mode": "auto",
    "preprocess_resolution": 50,
    "resolution": 2000,
    "mcts_nodes": 20,
    "mcts_iterations": 150,
    "mcts_max_depth": 3,
    "pca": False,
    "merge": True,
    "decimate": True,
    "max_ch_vertex": MAX_PART_VERTICES,
    "extrude": False,
    "apx_mode": "ch",
    "seed": 0,
}


class MeshError(GraspbenchError, ValueError):
    """A mesh file that cannot become an object; the message names the file."""


class GraspabilityWarning(UserWarning):
    """An object the library loaded but a parallel-jaw gripper probably cannot pick."""


class UnknownObjectError(GraspbenchError, KeyError):
    """An object name that is not in the set; the message lists the valid names."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """One graspable object (object frame as in the module docstring).

    ``parts`` are convex parts, each N_i x 3 float64 vertices (m, object frame, read-only).
    ``mass_kg`` comes from an effective density times ``volume_m3`` (the volume of the original
    watertight mesh); ``friction`` is the sliding friction coefficient; ``size_m`` the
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
        return tuple(_hull_volume(p) for p in self.parts)

    def __post_init__(self) -> None:
        if self.category not in CATEGORIES:
            raise ValueError(f"{self.name}: category {self.category!r} not in {CATEGORIES}")
        if not self.parts:
            raise ValueError(f"{self.name}: an object needs at least one convex part")


# ----------------------------------------------------------------------------- convex hulls


def _hull_vertices(points: np.ndarray, max_vertices: int = MAX_PART_VERTICES) -> np.ndarray:
    """Vertices (m) of the convex hull of ``points``, thinned to at most ``max_vertices``.

    Thinning keeps a farthest-point subset of the hull vertices, so the reduced hull lies
    inside the original. Raises ValueError for degenerate (flat) point sets.
    """
    from scipy.spatial import ConvexHull

    pts = np.asarray(points, dtype=np.float64)
    hull = ConvexHull(pts)
    verts = pts[np.sort(hull.vertices)]
    if len(verts) > max_vertices:
        centroid = verts.mean(axis=0)
        chosen = [int(np.argmax(np.linalg.norm(verts - centroid, axis=1)))]
        dist = np.linalg.norm(verts - verts[chosen[0]], axis=1)
        while len(chosen) < max_vertices:
            nxt = int(np.argmax(dist))
            chosen.append(nxt)
            dist = np.minimum(dist, np.linalg.norm(verts - verts[nxt], axis=1))
        sub = verts[np.sort(chosen)]
        verts = sub[np.sort(ConvexHull(sub).vertices)]
    return np.ascontiguousarray(verts)


def _hull_volume(points: np.ndarray) -> float:
    from scipy.spatial import ConvexHull

    return float(ConvexHull(points).volume)


# ----------------------------------------------------------------------------- decomposition


def cache_dir() -> Path:
    """Root of the on-disk cache: ``$GRASPBENCH_CACHE`` or ``~/.cache/graspbench``."""
    env = os.environ.get("GRASPBENCH_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "graspbench"


def _decompose_key(vertices: np.ndarray, faces: np.ndarray, params: dict) -> str:
    h = hashlib.sha256()
    h.update(_CACHE_VERSION.encode())
    h.update(str(vertices.shape).encode())
    h.update(vertices.tobytes())
    h.update(str(faces.shape).encode())
    h.update(faces.tobytes())
    h.update(json.dumps(params, sort_keys=True).encode())
    return h.hexdigest()


def decompose(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    threshold: float = 0.05,
    max_convex_hull: int = MAX_PARTS,
    cache: bool = True,
) -> list[np.ndarray]:
    """Approximate convex decomposition of a watertight mesh with CoACD (cached on disk).

    ``vertices`` N x 3 (m), ``faces`` M x 3 indices. Returns convex parts as vertex arrays
    (m, same frame), each with at most ``MAX_PART_VERTICES`` vertices. The result is cached
    under ``cache_dir()/coacd`` keyed by sha256 of the float64 vertex bytes, int64 face bytes and
    every CoACD parameter (``COACD_PARAMS`` plus ``threshold`` and ``max_convex_hull``).
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError(f"decompose needs N x 3 vertices and M x 3 faces, got {v.shape}, {f.shape}")
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    if max_convex_hull < 1:
        raise ValueError(f"max_convex_hull must be >= 1, got {max_convex_hull}")
    params = dict(COACD_PARAMS, threshold=float(threshold), max_convex_hull=int(max_convex_hull))
    path = cache_dir() / "coacd" / f"{_decompose_key(v, f, params)}.npz"
    if cache and path.is_file():
        try:
            with np.load(path) as data:
                return [np.ascontiguousarray(data[f"part_{i}"]) for i in range(int(data["n"]))]
        except Exception:
            pass  # unreadable cache entry: recompute and overwrite it

    import coacd

    coacd.set_log_level("error")
    raw = coacd.run_coacd(coacd.Mesh(v, f.astype(np.int32)), **params)
    parts = []
    for part_vertices, _ in raw:
        try:
            hv = _hull_vertices(part_vertices)
        except Exception:
            continue  # a flat sliver: no volume, nothing to collide with
        if _hull_volume(hv) > 1e-12:
            parts.append(hv)
    if not parts:
        raise RuntimeError("CoACD returned no convex part with volume")
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, n=len(parts), **{f"part_{i}": p for i, p in enumerate(parts)})
        os.replace(tmp, path)
    return parts


def _convex_parts(
    vertices: np.ndarray, faces: np.ndarray, *, convex_tol: float, threshold: float, max_parts: int, cache: bool
) -> list[np.ndarray]:
    """One hull when the mesh is convex within ``convex_tol`` (relative volume), else CoACD."""
    from graspbench.meshes import mesh_volume

    vol = mesh_volume(vertices, faces)
    if _hull_volume(vertices) <= (1.0 + convex_tol) * vol:
        return [_hull_vertices(vertices)]
    return decompose(vertices, faces, threshold=threshold, max_convex_hull=max_parts, cache=cache)


# ----------------------------------------------------------------------------- resting pose


def support_margin(parts: Iterable[np.ndarray], com: np.ndarray, tol: float = 1e-4) -> float:
    """How far (m) ``com`` projects inside the support polygon of ``parts`` resting on z = min.

    The support polygon is the convex hull (x, y) of every vertex within ``tol`` m of the lowest
    one; negative means the object would topple.
    """
    from scipy.spatial import ConvexHull

    pts = np.concatenate(list(parts))
    base = pts[pts[:, 2] <= pts[:, 2].min() + tol][:, :2]
    q = np.asarray(com, dtype=np.float64)[:2]
    try:
        eq = ConvexHull(base).equations
    except Exception:
        return -float(np.min(np.linalg.norm(base - q, axis=1)))
    return float(-np.max(eq[:, :2] @ q + eq[:, 2]))


# ----------------------------------------------------------------------------- built-in library

_BUILTIN_CACHE: dict[str, ObjectModel] | None = None


def _read_parts_file(path: Path) -> tuple[np.ndarray, ...]:
    data = json.loads(path.read_text())
    unit = float(data["unit_m"])
    parts = []
    for flat in data["parts"]:
        arr = np.asarray(flat, dtype=np.float64).reshape(-1, 3) * unit
        arr.setflags(write=False)
        parts.append(arr)
    return tuple(parts)


def _load_builtin(assets_dir: Path) -> dict[str, ObjectModel]:
    index_path = assets_dir / _INDEX_NAME
    if not index_path.is_file():
        raise FileNotFoundError(
            f"{index_path} is missing; run `python -m graspbench.objects build-assets`"
        )
    index = json.loads(index_path.read_text())
    if index.get("format") != _ASSET_FORMAT:
        raise ValueError(f"{index_path}: unsupported asset format {index.get('format')!r}")
    lib: dict[str, ObjectModel] = {}
    for e in index["objects"]:
        lib[e["name"]] = ObjectModel(
            name=e["name"],
            category=e["category"],
            parts=_read_parts_file(assets_dir / e["file"]),
            mass_kg=float(e["mass_kg"]),
            friction=float(e["friction"]),
            size_m=tuple(float(s) for s in e["size_m"]),  # type: ignore[arg-type]
            rgba=tuple(float(c) for c in e["rgba"]),  # type: ignore[arg-type]
            source="builtin",
            volume_m3=float(e["volume_m3"]),
        )
    return lib


def builtin_library() -> dict[str, ObjectModel]:
    """The committed built-in objects by name (read once per process; never runs CoACD)."""
    global _BUILTIN_CACHE
    if _BUILTIN_CACHE is None:
        _BUILTIN_CACHE = _load_builtin(ASSETS_DIR)
    return dict(_BUILTIN_CACHE)


# ----------------------------------------------------------------------------- building assets


def _quantise(parts: list[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray]:
    """Parts as integer micrometres re-centred on their joint bounding box, and that centre."""
    q = [np.round(p / _UNIT_M).astype(np.int64) for p in parts]
    allq = np.concatenate(q)
    ctr = (allq.min(axis=0) + allq.max(axis=0)) // 2
    return [p - ctr for p in q], ctr


def _build_builtin(name: str, cache: bool = True) -> tuple[dict, list[np.ndarray]]:
    """Build one catalogue object: (index entry, quantised parts in micrometres)."""
    from graspbench import meshes as gm

    spec = next(s for s in gm.BUILTIN_SPECS if s.name == name)
    bodies = spec.build()
    vols, coms = [], []
    for i, b in enumerate(bodies):
        if not gm.is_closed_manifold(b.faces):
            raise RuntimeError(f"{name}: body {i} is not a closed manifold")
        vols.append(gm.mesh_volume(b.vertices, b.faces))
        coms.append(gm.mesh_centroid(b.vertices, b.faces))
        if vols[-1] <= 0:
            raise RuntimeError(f"{name}: body {i} has non-positive volume")
    volume = float(sum(vols))
    com = np.sum([v * c for v, c in zip(vols, coms)], axis=0) / volume
    all_v = np.concatenate([b.vertices for b in bodies])
    R, _ = gm.rest_rotation(all_v, com)
    rotated = [b.vertices @ R.T for b in bodies]
    all_v = np.concatenate(rotated)
    shift = 0.5 * (all_v.min(axis=0) + all_v.max(axis=0))
    com = R @ com - shift
    parts: list[np.ndarray] = []
    for b, v in zip(bodies, rotated):
        v = v - shift
        if b.convex:
            vol = gm.mesh_volume(v, b.faces)
            if _hull_volume(v) > 1.005 * vol:
                raise RuntimeError(f"{name}: a body marked convex is not ({_hull_volume(v) / vol:.3f})")
            parts.append(_hull_vertices(v))
        else:
            parts.extend(
                decompose(v, b.faces, threshold=spec.coacd_threshold, max_convex_hull=b.max_parts, cache=cache)
            )
    # CoACD's hulls approximate flat bottoms: settle the parts on their own nearest stable facet
    R2, _ = gm.rest_rotation(np.concatenate(parts), com, min_margin=0.001)
    tilt = float(np.degrees(np.arccos(np.clip((np.trace(R2) - 1) / 2, -1, 1))))
    if tilt > 5.0:
        raise RuntimeError(f"{name}: collision parts rest {tilt:.1f} deg away from the mesh's pose")
    parts = [p @ R2.T for p in parts]
    com = R2 @ com
    q, ctr = _quantise(parts)
    com = com - ctr * _UNIT_M  # the parts were re-centred on their own box
    allq = np.concatenate(q)
    size = (allq.max(axis=0) - allq.min(axis=0)) * _UNIT_M
    float_parts = [p * _UNIT_M for p in q]
    entry = {
        "name": spec.name,
        "category": spec.category,
        "mass_kg": round(spec.density_kg_m3 * volume, 5),
        "friction": spec.friction,
        "rgba": list(spec.rgba),
        "size_m": [round(float(s), 6) for s in size],
        "volume_m3": float(f"{volume:.6g}"),
        "density_kg_m3": spec.density_kg_m3,
        "n_parts": len(q),
        "n_vertices": int(sum(len(p) for p in q)),
        "parts_volume_m3": float(f"{sum(_hull_volume(p) for p in float_parts):.6g}"),
        "com_m": [round(float(c), 6) for c in com],
        "rest_margin_m": round(support_margin(float_parts, com), 5),
        "settle_deg": round(tilt, 3),
        "file": f"{spec.name}.json",
    }
    _check_entry(entry, q)
    return entry, q


def _build_or_report(name: str, cache: bool) -> tuple[dict | None, list[np.ndarray] | None, str]:
    """:func:`_build_builtin` for a worker process: failures come back as a message."""
    try:
        entry, q = _build_builtin(name, cache)
        return entry, q, ""
    except Exception as exc:
        msg = str(exc)
        return None, None, msg if msg.startswith(f"{name}:") else f"{name}: {type(exc).__name__}: {msg}"


def _check_entry(e: dict, q: list[np.ndarray]) -> None:
    """Fail the build loudly when an object breaks the library's sizing rules."""
    n, sx, sy, sz = e["name"], *e["size_m"]
    problems = []
    if e["category"] not in CATEGORIES:
        problems.append(f"category {e['category']!r}")
    if min(sx, sy) > 0.0705:
        problems.append(f"narrower horizontal side {min(sx, sy):.4f} m > 0.07 m")
    if sz < 0.015:
        problems.append(f"height {sz:.4f} m < 0.015 m")
    if not 0.03 <= max(sx, sy, sz) <= 0.25:
        problems.append(f"largest extent {max(sx, sy, sz):.3f} m outside 0.03-0.25 m")
    if not 0.02 <= e["mass_kg"] <= 1.0:
        problems.append(f"mass {e['mass_kg']} kg outside 0.02-1.0 kg")
    if not 0.5 <= e["friction"] <= 1.0:
        problems.append(f"friction {e['friction']} outside 0.5-1.0")
    if len(q) > MAX_PARTS or any(len(p) > MAX_PART_VERTICES for p in q):
        problems.append(f"{len(q)} parts, max {max(len(p) for p in q)} vertices")
    if e["rest_margin_m"] < 0.001:
        problems.append(f"rest margin {e['rest_margin_m']} m: would topple")
    if problems:
        raise RuntimeError(f"{n}: " + "; ".join(problems))


def _write_parts_file(path: Path, name: str, q: list[np.ndarray]) -> None:
    lines = [
        "{",
        f'"name": {json.dumps(name)},',
        f'"unit_m": {_UNIT_M},',
        '"parts": [',
        ",\n".join(json.dumps(p.reshape(-1).tolist(), separators=(",", ":")) for p in q),
        "]",
        "}",
    ]
    path.write_text("\n".join(lines) + "\n")


def build_assets(
    out_dir: str | Path | None = None, *, cache: bool = True, jobs: int | None = None, verbose: bool = True
) -> list[dict]:
    """Regenerate the committed built-in assets from the catalogue (deterministic).

    Writes ``<out_dir>/index.json`` and one ``<name>.json`` per object (default
    ``assets/objects``), deleting stale object files there. Returns the index entries.
    """
    from concurrent.futures import ProcessPoolExecutor

    from graspbench.meshes import BUILTIN_SPECS

    out = Path(out_dir) if out_dir is not None else ASSETS_DIR
    out.mkdir(parents=True, exist_ok=True)
    names = [s.name for s in BUILTIN_SPECS]
    if len(set(names)) != len(names):
        raise RuntimeError("duplicate names in the catalogue")
    jobs = jobs or min(len(names), os.cpu_count() or 1)
    t0 = time.perf_counter()
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(_build_or_report, names, [cache] * len(names)))
    else:
        results = [_build_or_report(n, cache) for n in names]
    failures = [msg for _, _, msg in results if msg]
    if failures:
        raise RuntimeError("build-assets failed (nothing written):\n  " + "\n  ".join(failures))
    entries = []
    for entry, q, _ in results:
        _write_parts_file(out / entry["file"], entry["name"], q)
        entries.append(entry)
        if verbose:
            print(
                f"{entry['name']:>16s} {entry['category']:>6s} size {entry['size_m']} m "
                f"mass {entry['mass_kg']:.3f} kg parts {entry['n_parts']}"
            )
    keep = {e["file"] for e in entries} | {_INDEX_NAME}
    for stale in out.glob("*.json"):
        if stale.name not in keep:
            stale.unlink()
    index = {
        "format": _ASSET_FORMAT,
        "generator": "python -m graspbench.objects build-assets",
        "coacd": COACD_PARAMS,
        "objects": entries,
    }
    (out / _INDEX_NAME).write_text(json.dumps(index, indent=1) + "\n")
    global _BUILTIN_CACHE
    _BUILTIN_CACHE = None
    if verbose:
        print(f"{len(entries)} objects written to {out} in {time.perf_counter() - t0:.1f} s")
    return entries


# ----------------------------------------------------------------------------- user meshes


def _fix_winding(faces: np.ndarray) -> np.ndarray | None:
    """Faces re-wound so neighbours agree (per connected piece); None if not orientable.

    Needs an edge-manifold mesh (each undirected edge in at most two faces).
    """
    from collections import deque

    f = faces.copy()
    n = len(f)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    owner = np.tile(np.arange(n), 3)
    und = np.sort(e, axis=1)
    forward = e[:, 0] == und[:, 0]  # does the face run the edge low -> high?
    order = np.lexsort((und[:, 1], und[:, 0]))
    su = und[order]
    same = np.all(su[1:] == su[:-1], axis=1)
    pairs = np.flatnonzero(same)
    a, b = order[pairs], order[pairs + 1]
    fa, fb = owner[a], owner[b]
    # neighbours must run the shared edge in opposite directions; flip_rel marks a mismatch
    flip_rel = forward[a] == forward[b]
    adj: list[list[tuple[int, bool]]] = [[] for _ in range(n)]
    for x, y, r in zip(fa.tolist(), fb.tolist(), flip_rel.tolist()):
        adj[x].append((y, r))
        adj[y].append((x, r))
    flip = np.zeros(n, dtype=bool)
    seen = np.zeros(n, dtype=bool)
    for start in range(n):
        if seen[start]:
            continue
        seen[start] = True
        queue = deque([start])
        while queue:
            x = queue.popleft()
            for y, r in adj[x]:
                want = flip[x] ^ r
                if not seen[y]:
                    seen[y] = True
                    flip[y] = want
                    queue.append(y)
                elif flip[y] != want:
                    return None
    f[flip] = f[flip][:, ::-1]
    return f


def _fill_holes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Close every boundary loop with a fan around its centroid; returns (v, f, holes filled).

    Raises ValueError when the boundary is not a set of simple loops.
    """
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    present = {(int(x), int(y)) for x, y in e}
    boundary = [(x, y) for x, y in present if (y, x) not in present]
    if not boundary:
        return vertices, faces, 0
    nxt: dict[int, int] = {}
    for x, y in boundary:
        if x in nxt:
            raise ValueError("boundary is not a set of simple loops")
        nxt[x] = y
    new_v, new_f = [vertices], [faces]
    n_v, holes = len(vertices), 0
    while nxt:
        start = min(nxt)
        loop = [start]
        cur = nxt.pop(start)
        while cur != start:
            if cur not in nxt:
                raise ValueError("boundary is not a set of simple loops")
            loop.append(cur)
            cur = nxt.pop(cur)
        holes += 1
        if len(loop) == 3:
            new_f.append(np.array([[loop[1], loop[0], loop[2]]], dtype=np.int64))
            continue
        new_v.append(vertices[loop].mean(axis=0, keepdims=True))
        c = n_v
        n_v += 1
        # a boundary edge a -> b of an existing face is closed by the new face (b, a, c)
        new_f.append(np.array([[loop[(i + 1) % len(loop)], loop[i], c] for i in range(len(loop))], dtype=np.int64))
    return np.concatenate(new_v), np.concatenate(new_f), holes


def _read_mesh(path: Path, scale: float, up_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-wound triangle mesh (m) from a file, repaired if that is possible."""
    import trimesh

    from graspbench.meshes import is_closed_manifold, mesh_volume

    if path.stat().st_size == 0:
        raise MeshError(f"{path}: file is empty")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:
        raise MeshError(f"{path}: cannot be read as a mesh ({type(exc).__name__}: {exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{path}: no triangles could be read (broken or not a mesh file)")
    v = np.asarray(mesh.vertices, dtype=np.float64) * scale
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{path}: vertex coordinates are not finite")
    if up_axis == "y":  # y-up (glTF convention) -> z-up: (x, y, z) -> (x, -z, y)
        v = np.column_stack([v[:, 0], -v[:, 2], v[:, 1]])
    elif up_axis != "z":
        raise ValueError(f"up_axis must be 'z' or 'y', got {up_axis!r}")
    tm = trimesh.Trimesh(v, mesh.faces, process=True)
    tm.update_faces(tm.nondegenerate_faces())
    tm.update_faces(tm.unique_faces())
    tm.remove_unreferenced_vertices()
    v = np.asarray(tm.vertices, dtype=np.float64)
    f = np.asarray(tm.faces, dtype=np.int64)
    if len(f) < 4:
        raise MeshError(f"{path}: only {len(f)} usable triangles, not a solid")
    und = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    if np.any(counts > 2):
        raise MeshError(f"{path}: {int(np.sum(counts > 2))} non-manifold edges (shared by > 2 faces); cannot repair")
    fixed = _fix_winding(f)
    if fixed is None:
        raise MeshError(f"{path}: surface is not orientable; cannot repair")
    f = fixed
    holes = 0
    if not is_closed_manifold(f):
        try:
            v, f, holes = _fill_holes(v, f)
        except ValueError as exc:
            raise MeshError(f"{path}: mesh is not watertight and its holes cannot be filled ({exc})") from exc
    if not is_closed_manifold(f):
        raise MeshError(f"{path}: mesh is not watertight even after repair")
    # orient every closed piece outward
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    n_f = len(f)
    face_of_vertex = sp.coo_matrix((np.ones(3 * n_f), (f.reshape(-1), np.repeat(np.arange(n_f), 3))), shape=(len(v), n_f))
    n_comp, label = connected_components((face_of_vertex.T @ face_of_vertex).tocsr(), directed=False)
    for c in range(n_comp):
        sel = label == c
        if mesh_volume(v, f[sel]) < 0:
            f[sel] = f[sel][:, ::-1]
    volume = mesh_volume(v, f)
    extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
    if not volume > 1e-6 * extent**3:
        raise MeshError(f"{path}: encloses (almost) no volume ({volume:.3g} m^3); a surface, not a solid")
    if holes:
        warnings.warn(f"{path}: mesh was not watertight; filled {holes} hole(s)", stacklevel=3)
    if n_comp > 1:
        warnings.warn(f"{path}: {n_comp} separate bodies; their volumes are summed", stacklevel=3)
    return v, f


def _default_rgba(name: str) -> tuple[float, float, float, float]:
    palette = ((0.85, 0.33, 0.1), (0.0, 0.45, 0.74), (0.93, 0.69, 0.13), (0.49, 0.18, 0.56),
               (0.47, 0.67, 0.19), (0.3, 0.75, 0.93), (0.64, 0.08, 0.18), (0.6, 0.6, 0.6))
    r, g, b = palette[int(hashlib.sha256(name.encode()).hexdigest(), 16) % len(palette)]
    return (r, g, b, 1.0)


def load_mesh_object(
    path: str | Path,
    *,
    scale: float = 1.0,
    density_kg_m3: float = 500.0,
    friction: float = 0.8,
    category: str = "other",
    up_axis: str = "z",
) -> ObjectModel:
    """One object from a mesh file (see :func:`load_object_set` for the rules)."""
    from graspbench.meshes import mesh_centroid, mesh_volume, rest_rotation

    path = Path(path)
    v, f = _read_mesh(path, scale, up_axis)
    extent = v.max(axis=0) - v.min(axis=0)
    if float(extent.max()) > 1.0:
        raise MeshError(
            f"{path}: {float(extent.max()):.3g} m across after scale={scale}; if the file is in "
            "millimetres pass scale=0.001"
        )
    volume = mesh_volume(v, f)
    com = mesh_centroid(v, f)
    try:
        R, margin = rest_rotation(v, com, min_margin=0.0)
    except ValueError as exc:
        raise MeshError(f"{path}: no facet it can rest on stably (does it roll?)") from exc
    turned = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
    if turned > 1.0:
        warnings.warn(f"{path}: set down on its nearest stable facet, turned {turned:.0f} deg", stacklevel=2)
    if margin < 0.002:
        warnings.warn(f"{path}: rests with only {margin * 1000:.1f} mm stability margin", stacklevel=2)
    v = v @ R.T
    com = R @ com
    parts = _convex_parts(v, f, convex_tol=0.03, threshold=0.05, max_parts=MAX_PARTS, cache=True)
    allp = np.concatenate(parts)
    ctr = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
    parts_t = []
    for p in parts:
        p = np.ascontiguousarray(p - ctr)
        p.setflags(write=False)
        parts_t.append(p)
    size = tuple(float(s) for s in allp.max(axis=0) - allp.min(axis=0))
    if min(size[0], size[1]) > GRIPPER_MAX_OPENING_M:
        warnings.warn(
            GraspabilityWarning(
                f"{path}: {size[0]:.3f} x {size[1]:.3f} m footprint is wider than the "
                f"{GRIPPER_MAX_OPENING_M} m gripper opening in every horizontal direction"
            ),
            stacklevel=2,
        )
    return ObjectModel(
        name=path.stem,
        category=category,
        parts=tuple(parts_t),
        mass_kg=float(density_kg_m3 * volume),
        friction=float(friction),
        size_m=size,  # type: ignore[arg-type]
        rgba=_default_rgba(path.stem),
        source=str(path),
        volume_m3=float(volume),
    )


def load_object_set(
    folder: str | Path,
    *,
    scale: float = 1.0,
    density_kg_m3: float = 500.0,
    friction: float = 0.8,
    category: str = "other",
    up_axis: str = "z",
) -> dict[str, ObjectModel]:
    """Objects from every OBJ/STL/PLY/GLB (also glTF, OFF) file in ``folder``, keyed by file stem.

    ``scale`` converts file units to metres (0.001 for millimetres); mass is
    ``density_kg_m3`` x the mesh volume; every object gets ``friction`` and ``category``.
    ``up_axis="y"`` reads y-up files (the glTF convention). Broken, empty or non-mesh files and
    meshes that stay open after repair raise :class:`MeshError` naming the file; other files in
    the folder are ignored. Non-convex meshes are decomposed with CoACD on first load and cached.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise NotADirectoryError(f"{folder}: not a directory of mesh files")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number, got {scale}")
    if not density_kg_m3 > 0:
        raise ValueError(f"density_kg_m3 must be positive, got {density_kg_m3}")
    if not friction > 0:
        raise ValueError(f"friction must be positive, got {friction}")
    if category not in CATEGORIES:
        raise ValueError(f"category {category!r} is not one of {', '.join(CATEGORIES)}")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise MeshError(f"{folder}: no mesh files ({', '.join(MESH_SUFFIXES)})")
    stems: dict[str, Path] = {}
    for p in files:
        if p.stem in stems:
            raise MeshError(f"{p}: name {p.stem!r} is also used by {stems[p.stem]}")
        stems[p.stem] = p
    return {
        p.stem: load_mesh_object(
            p, scale=scale, density_kg_m3=density_kg_m3, friction=friction, category=category, up_axis=up_axis
        )
        for p in files
    }


@functools.lru_cache(maxsize=8)
def _object_set_cached(path: str, stamp: tuple, scale: float, density_kg_m3: float) -> dict[str, ObjectModel]:
    return load_object_set(path, scale=scale, density_kg_m3=density_kg_m3)


def get_object_set(name_or_path: str, *, scale: float = 1.0, density_kg_m3: float = 500.0) -> dict[str, ObjectModel]:
    """"builtin" -> :func:`builtin_library`; a directory path -> :func:`load_object_set` (with
    ``scale``: metres per mesh unit, and ``density_kg_m3``)."""
    if name_or_path == "builtin":
        return builtin_library()
    path = Path(name_or_path)
    if path.is_dir():
        # cached per process: a run builds one scene per trial from the same folder
        stamp = tuple(sorted((f.name, f.stat().st_mtime_ns, f.stat().st_size) for f in path.iterdir() if f.is_file()))
        return _object_set_cached(str(path.resolve()), stamp, float(scale), float(density_kg_m3))
    raise ValueError(f"unknown object set {name_or_path!r}: use 'builtin' or a directory of mesh files")


def select(
    objects: dict[str, ObjectModel],
    categories: str | Iterable[str] | None = None,
    names: str | Iterable[str] | None = None,
) -> dict[str, ObjectModel]:
    """The objects whose category is in ``categories`` and name in ``names`` (None: all).

    Keeps the order of ``objects``. An unknown category raises ValueError, an unknown name
    :class:`UnknownObjectError` (a KeyError); both messages list the valid choices.
    """
    out = dict(objects)
    if categories is not None:
        cats = [categories] if isinstance(categories, str) else list(categories)
        bad = [c for c in cats if c not in CATEGORIES]
        if bad:
            raise ValueError(f"unknown categor{'y' if len(bad) == 1 else 'ies'} {bad}; valid: {', '.join(CATEGORIES)}")
        out = {k: o for k, o in out.items() if o.category in cats}
    if names is not None:
        wanted = [names] if isinstance(names, str) else list(names)
        bad = [n for n in wanted if n not in objects]
        if bad:
            raise UnknownObjectError(f"unknown object name(s) {bad}; valid names: {', '.join(sorted(objects))}")
        keep = set(wanted)
        out = {k: o for k, o in out.items() if k in keep}
    if not out:
        raise ValueError(f"no object matches categories={categories!r} names={names!r}")
    return out


def objects_table(objects: dict[str, ObjectModel]) -> list[dict]:
    """One row per object: name, category, size_m (list, m), mass_kg, n_parts."""
    return [
        {
            "name": o.name,
            "category": o.category,
            "size_m": [round(s, 4) for s in o.size_m],
            "mass_kg": round(o.mass_kg, 4),
            "n_parts": len(o.parts),
        }
        for o in objects.values()
    ]


# ----------------------------------------------------------------------------- command line


def main(argv: list[str] | None = None) -> int:
    """``python -m graspbench.objects build-assets | list [SET]``."""
    ap = argparse.ArgumentParser(prog="python -m graspbench.objects", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build-assets", help="regenerate assets/objects from the procedural catalogue")
    b.add_argument("--out", default=None, help=f"output folder (default {ASSETS_DIR})")
    b.add_argument("--no-cache", action="store_true", help="ignore the CoACD disk cache")
    b.add_argument("--jobs", type=int, default=None, help="worker processes (default: CPU count)")
    ls = sub.add_parser("list", help="print the objects of a set")
    ls.add_argument("set", nargs="?", default="builtin", help="'builtin' or a mesh folder")
    args = ap.parse_args(argv)
    if args.cmd == "build-assets":
        build_assets(args.out, cache=not args.no_cache, jobs=args.jobs)
        return 0
    rows = objects_table(get_object_set(args.set))
    for r in rows:
        sx, sy, sz = r["size_m"]
        print(f"{r['name']:>16s} {r['category']:>6s} {sx:.3f} x {sy:.3f} x {sz:.3f} m {r['mass_kg']:.3f} kg {r['n_parts']:2d} parts")
    print(f"{len(rows)} objects")
    return 0


if __name__ == "__main__":
    sys.exit(main())
