"""Approximate convex decomposition with CoACD, cached on disk by content hash.

:func:`decompose` splits a watertight mesh (or, with ``remesh=True``, CoACD's manifold remesh
of a surface that is not one) into at most ``max_convex_hull`` convex parts of at most
:data:`MAX_PART_VERTICES` vertices each; results live under ``cache_dir()/coacd``, keyed by
the mesh bytes and every CoACD parameter, so a mesh is decomposed once per machine. Meshes with
more than :data:`COACD_MAX_FACES` triangles are simplified first (see
:func:`simplify_for_decomposition`). Units: metres.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from graspbench._io import atomic_write
from graspbench.objects.model import MAX_PART_VERTICES, MAX_PARTS

_CACHE_VERSION = "graspbench-coacd-v1"
COACD_MAX_FACES = 5000  # larger meshes are simplified to this many triangles before CoACD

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

# ----------------------------------------------------------------------------- convex hulls

CONVEX_TOL = 0.03  # a mesh within 3 % (volume) of its hull becomes one convex part


def hull_vertices(points: np.ndarray, max_vertices: int = MAX_PART_VERTICES) -> np.ndarray:
    """Vertices (m) of the convex hull of ``points``, thinned to at most ``max_vertices``.

    Thinning keeps a farthest-point subset of the hull vertices, so the reduced hull lies
    inside the original. Raises scipy's QhullError for a flat point set (or fewer than four
    points) and ValueError for none or non-finite ones.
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
    from graspbench.objects.primitives import hull_volume

    return hull_volume(points)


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
    max_faces: int | None = None,
    remesh: bool = False,
    before_run=None,
) -> list[np.ndarray]:
    """Approximate convex decomposition of a watertight mesh with CoACD (cached on disk).

    ``vertices`` N x 3 (m), ``faces`` M x 3 indices. Returns convex parts as vertex arrays
    (m, same frame), each with at most ``MAX_PART_VERTICES`` vertices. The result is cached
    under ``cache_dir()/coacd`` keyed by sha256 of the float64 vertex bytes, int64 face bytes and
    every CoACD parameter (``COACD_PARAMS`` plus ``threshold`` and ``max_convex_hull``).
    Raises RuntimeError when CoACD returns no part with volume (its way of failing on a mesh).

    CoACD's time grows with the triangle count (minutes for 80k triangles), so a mesh of more
    than ``max_faces`` (default :data:`COACD_MAX_FACES`) triangles is first simplified to that
    many by :func:`simplify_for_decomposition`; ``max_faces`` then enters the cache key too.
    The parts are convex hulls of at most 64 vertices, so the simplification changes them by
    about its own surface error (well under a millimetre for a hand-sized object).

    ``remesh=True`` is for a surface that is not a closed manifold (non-manifold edges, open,
    self-intersecting): CoACD first rebuilds it as a closed manifold (its
    ``preprocess_mode="on"``, a voxel remesh at ``preprocess_resolution`` cells across) and
    decomposes that; the mode enters the cache key. ``before_run``: called with the triangle
    count just before CoACD runs (not when the result comes from the cache), e.g. to show
    progress.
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
    if remesh:
        params["preprocess_mode"] = "on"
    max_faces = COACD_MAX_FACES if max_faces is None else int(max_faces)
    simplify = len(f) > max_faces
    key_params = dict(params, max_faces=max_faces) if simplify else params  # small meshes keep their keys
    path = cache_dir() / "coacd" / f"{_decompose_key(v, f, key_params)}.npz"
    if cache and path.is_file():
        try:
            with np.load(path) as data:
                return [np.ascontiguousarray(data[f"part_{i}"]) for i in range(int(data["n"]))]
        except Exception:
            pass  # unreadable cache entry: recompute and overwrite it

    import coacd
    from scipy.spatial import QhullError

    if before_run is not None:
        before_run(len(f))
    if simplify:
        v, f = simplify_for_decomposition(v, f, max_faces)
    coacd.set_log_level("error")
    raw = coacd.run_coacd(coacd.Mesh(v, f.astype(np.int32)), **params)
    parts = []
    for part_vertices, _ in raw:
        try:
            hv = hull_vertices(part_vertices)
        except (QhullError, ValueError):
            continue  # a flat sliver or an empty part: no volume, nothing to collide with
        if _hull_volume(hv) > 1e-12:
            parts.append(hv)
    if not parts:
        raise RuntimeError("CoACD returned no convex part with volume")
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda f: np.savez(f, n=len(parts), **{f"part_{i}": p for i, p in enumerate(parts)}))
    return parts


def simplify_for_decomposition(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """The mesh reduced to about ``max_faces`` triangles by quadric edge collapse
    (fast-simplification), for CoACD only: volume, mass and rest pose use the full mesh.

    Edge collapse sometimes folds two triangles onto each other; every such coincident pair is
    dropped, which closes the surface again. Tries up to three targets (``max_faces``, then 20 %
    and 40 % more) and keeps the first result that is a closed manifold; if none is, returns the
    last one (CoACD then remeshes it itself, its ``preprocess_mode="auto"``, much more slowly).
    """
    import fast_simplification

    from graspbench.objects.primitives import is_closed_manifold

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    out = (v, f.astype(np.int64))
    for target in (max_faces, int(1.2 * max_faces), int(1.4 * max_faces)):
        if target >= len(f):
            break
        vs, fs = fast_simplification.simplify(v, f, target_reduction=1.0 - target / len(f))
        fs = np.asarray(fs, dtype=np.int64)
        n = len(vs)
        s = np.sort(fs, axis=1)
        _, inverse, counts = np.unique((s[:, 0] * n + s[:, 1]) * n + s[:, 2], return_inverse=True, return_counts=True)
        fs = fs[counts[inverse.reshape(-1)] == 1]
        out = (np.ascontiguousarray(vs, dtype=np.float64), np.ascontiguousarray(fs))
        if is_closed_manifold(out[1]):
            break
    return out


def convex_parts(
    vertices: np.ndarray, faces: np.ndarray, *, convex_tol: float, threshold: float, max_parts: int, cache: bool,
    before_run=None,
) -> list[np.ndarray]:
    """One hull when the closed mesh is convex within ``convex_tol`` (relative volume), else
    CoACD (``before_run`` as in :func:`decompose`)."""
    from graspbench.objects.primitives import mesh_volume

    vol = mesh_volume(vertices, faces)
    if _hull_volume(vertices) <= (1.0 + convex_tol) * vol:
        return [hull_vertices(vertices)]
    return decompose(vertices, faces, threshold=threshold, max_convex_hull=max_parts, cache=cache,
                     before_run=before_run)


