"""User meshes: read, repair and set down a mesh file, then turn it into an :class:`ObjectModel`.

:func:`load_object_set` turns a folder of OBJ/STL/PLY/GLB files into objects. Meshes are
repaired (winding, small holes) only when the result is a closed manifold; otherwise a
:class:`MeshError` naming the file is raised. Each mesh is set down on its stable facet nearest
to its own -z, and objects wider than the gripper opening in every horizontal direction load
with a :class:`GraspabilityWarning` (they stay in the set; a trial on them will simply fail).
Objects below the floors MuJoCo needs (:data:`MIN_EXTENT_M`, :data:`MIN_MASS_KG`,
:data:`MIN_INERTIA_KG_M2`) are rejected with a :class:`MeshError` naming the file and its size.

A loaded object (its parts, volume, rest pose and the warnings it raised) is cached on disk
under ``cache_dir()/objects``, keyed by the file's bytes and every loading and decomposition
parameter, so a large mesh is read, repaired and decomposed once per machine, not once per
worker. Units: metres, kilograms, m^3.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path

import numpy as np

from graspbench.object_model import (
    CATEGORIES,
    DEFAULT_DENSITY_KG_M3,
    GRIPPER_MAX_OPENING_M,
    MAX_PARTS,
    MESH_SUFFIXES,
    GraspabilityWarning,
    MeshError,
    ObjectModel,
    ObjectSetError,
)

# Smallest object MuJoCo simulates stably at the scene's 2 ms step (every body's mass and
# principal moments of inertia must stay far above mjMINVAL = 1e-15): a user mesh below any of
# these floors is rejected at load.
MIN_EXTENT_M = 0.002  # every side of the object's bounding box (m)
MIN_MASS_KG = 1e-6  # density x volume (kg)
MIN_INERTIA_KG_M2 = 1e-12  # smallest principal moment of inertia about the centre of mass (kg m^2)

LARGE_MESH_BYTES = 4 << 20  # mesh files at least this large (4 MiB, ~80k binary STL triangles) show progress
_OBJECT_CACHE_VERSION = "graspbench-object-v2"
_CONVEX_TOL = 0.03  # a mesh within 3 % (volume) of its hull becomes one convex part
_COACD_THRESHOLD = 0.05

def _fix_winding(faces: np.ndarray) -> np.ndarray | None:
    """Faces re-wound so neighbours agree (per connected piece); None if not orientable.

    Needs an edge-manifold mesh (each undirected edge in at most two faces). Vectorised: face i
    unflipped / flipped are nodes (i, 0) / (i, 1) of a double cover in which neighbours that run
    their shared edge the same way link opposite states; a piece is orientable exactly when no
    face reaches its own other state, and each piece keeps the winding of its lowest face.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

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
    flip_rel = (forward[a] == forward[b]).astype(np.int64)
    rows = np.concatenate([2 * fa, 2 * fa + 1])
    cols = np.concatenate([2 * fb + flip_rel, 2 * fb + 1 - flip_rel])
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(2 * n, 2 * n)).tocsr()
    _, label = connected_components(graph, directed=False)
    l0, l1 = label[0::2], label[1::2]
    if np.any(l0 == l1):
        return None
    # each piece: the state of its lowest-numbered face is "unflipped"
    piece = np.minimum(l0, l1)
    first = np.full(int(piece.max()) + 1, n, dtype=np.int64)
    np.minimum.at(first, piece, np.arange(n))
    keep_label = l0[first[piece]]  # the double-cover component holding the lowest face unflipped
    flip = l1 == keep_label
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


def _read_mesh(path: Path, scale: float, up_axis: str, progress=None) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """A closed, outward-wound triangle mesh (m) from a file, repaired if that is possible.

    Returns (vertices, faces, notes): ``notes`` are the repairs made, for warnings (without
    the path).
    """
    import trimesh

    from graspbench.primitives import is_closed_manifold, mesh_volume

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
    if progress is not None:
        progress.step(f"repairing {len(mesh.faces)} triangles")
    tm = trimesh.Trimesh(v, mesh.faces, process=True)
    tm.update_faces(tm.nondegenerate_faces())
    tm.update_faces(tm.unique_faces())
    tm.remove_unreferenced_vertices()
    v = np.asarray(tm.vertices, dtype=np.float64)
    f = np.asarray(tm.faces, dtype=np.int64)
    if len(f) < 4:
        raise MeshError(f"{path}: only {len(f)} usable triangles, not a solid")
    und = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(und[:, 0] * (int(und.max()) + 1) + und[:, 1], return_counts=True)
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

    # pieces: faces joined through shared vertices (components of the vertex-face graph)
    n_f, n_v = len(f), len(v)
    incidence = sp.coo_matrix((np.ones(3 * n_f), (f.reshape(-1), n_v + np.repeat(np.arange(n_f), 3))),
                              shape=(n_v + n_f, n_v + n_f))
    _, label = connected_components(incidence.tocsr(), directed=False)
    _, label = np.unique(label[n_v:], return_inverse=True)
    label = label.reshape(-1)
    n_comp = int(label.max()) + 1
    tri = v[f]
    vol6 = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))
    inward = np.bincount(label, weights=vol6, minlength=n_comp) < 0
    flip = inward[label]
    f[flip] = f[flip][:, ::-1]
    volume = mesh_volume(v, f)
    extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
    if not volume > 1e-6 * extent**3:
        raise MeshError(f"{path}: encloses (almost) no volume ({volume:.3g} m^3); a surface, not a solid")
    notes = []
    if holes:
        notes.append(f"mesh was not watertight; filled {holes} hole(s)")
    if n_comp > 1:
        notes.append(f"{n_comp} separate bodies; their volumes are summed")
    return v, f, notes


def _default_rgba(name: str) -> tuple[float, float, float, float]:
    palette = ((0.85, 0.33, 0.1), (0.0, 0.45, 0.74), (0.93, 0.69, 0.13), (0.49, 0.18, 0.56),
               (0.47, 0.67, 0.19), (0.3, 0.75, 0.93), (0.64, 0.08, 0.18), (0.6, 0.6, 0.6))
    r, g, b = palette[int(hashlib.sha256(name.encode()).hexdigest(), 16) % len(palette)]
    return (r, g, b, 1.0)




class _Progress:
    """A tqdm bar over the steps of loading one mesh, shown only for large files."""

    def __init__(self, path: Path, total: int, show: bool):
        self._name = path.name
        self._bar = None
        self._started = False
        if show:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=self._name, unit="step", leave=False,
                             bar_format="{desc} | step {n_fmt}/{total_fmt} [{elapsed}]")

    def step(self, what: str) -> None:
        """The previous step is done; ``what`` starts now."""
        if self._bar is not None:
            if self._started:
                self._bar.update(1)
            self._started = True
            self._bar.set_description_str(f"{self._name}: {what}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.update(self._bar.total - self._bar.n)
            self._bar.close()


def _principal_inertia_per_density(v: np.ndarray, f: np.ndarray) -> float:
    """Smallest principal moment of inertia (m^5: kg m^2 per kg/m^3) of a closed mesh about its
    centre of mass (divergence theorem over the signed tetrahedra to the origin)."""
    c = v[f].mean(axis=(0, 1))
    tri = v[f] - c
    a, b, d = tri[:, 0], tri[:, 1], tri[:, 2]
    vol6 = np.einsum("ij,ij->i", a, np.cross(b, d))
    s = a + b + d
    # second moments: integral of x_i x_j over each tetrahedron (origin, a, b, d)
    second = sum((x * vol6[:, None]).T @ x for x in (a, b, d, s)) / 120.0
    volume = vol6.sum() / 6.0
    com = (vol6[:, None] * s).sum(axis=0) / (24.0 * volume)
    second -= volume * np.outer(com, com)
    inertia = np.trace(second) * np.eye(3) - second
    return float(np.linalg.eigvalsh(inertia).min())


def _object_key(path: Path, scale: float, up_axis: str) -> str:
    from graspbench.decomposition import COACD_MAX_FACES, COACD_PARAMS

    h = hashlib.sha256()
    h.update(_OBJECT_CACHE_VERSION.encode())
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            h.update(chunk)
    params = {"scale": float(scale), "up_axis": up_axis, "coacd": COACD_PARAMS, "threshold": _COACD_THRESHOLD,
              "max_parts": MAX_PARTS, "convex_tol": _CONVEX_TOL, "max_faces": COACD_MAX_FACES,
              "suffix": path.suffix.lower()}
    h.update(json.dumps(params, sort_keys=True).encode())
    return h.hexdigest()


def _load_cached(path: Path) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            n = int(data["n"])
            return {
                "parts": [np.ascontiguousarray(data[f"part_{i}"]) for i in range(n)],
                "volume_m3": float(data["volume_m3"]),
                "inertia_m5": float(data["inertia_m5"]),
                "notes": [str(x) for x in data["notes"]],
            }
    except Exception:
        return None  # missing or unreadable entry: compute it again


def _save_cached(path: Path, entry: dict) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, n=len(entry["parts"]), volume_m3=entry["volume_m3"], inertia_m5=entry["inertia_m5"],
                 notes=np.array(entry["notes"], dtype=str), **{f"part_{i}": p for i, p in enumerate(entry["parts"])})
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache only costs time


def _compute_object(path: Path, scale: float, up_axis: str) -> dict:
    """Read, repair, set down and decompose one mesh file (the uncached path)."""
    from graspbench.decomposition import convex_parts
    from graspbench.primitives import mesh_centroid, mesh_volume
    from graspbench.rest_pose import rest_rotation

    progress = _Progress(path, 4, show=path.stat().st_size >= LARGE_MESH_BYTES)
    try:
        progress.step("reading")
        v, f, notes = _read_mesh(path, scale, up_axis, progress)
        extent = v.max(axis=0) - v.min(axis=0)
        if float(extent.max()) > 1.0:
            raise MeshError(
                f"{path}: {float(extent.max()):.3g} m across after scale={scale}; if the file is in "
                "millimetres pass scale=0.001"
            )
        progress.step("finding its rest pose")
        volume = mesh_volume(v, f)
        com = mesh_centroid(v, f)
        try:
            R, margin = rest_rotation(v, com, min_margin=0.0)
        except ValueError as exc:
            raise MeshError(f"{path}: no facet it can rest on stably (does it roll?)") from exc
        turned = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
        if turned > 1.0:
            notes.append(f"set down on its nearest stable facet, turned {turned:.0f} deg")
        if margin < 0.002:
            notes.append(f"rests with only {margin * 1000:.1f} mm stability margin")
        v = v @ R.T
        size = v.max(axis=0) - v.min(axis=0)
        if float(size.min()) < MIN_EXTENT_M:
            raise MeshError(f"{path}: {' x '.join(f'{x * 1000:.3g}' for x in size)} mm (scale={scale}) is thinner "
                            f"than {MIN_EXTENT_M * 1000:g} mm, too small for MuJoCo to simulate; check the file's "
                            "units and scale")
        inertia = _principal_inertia_per_density(v, f)
        progress.step(f"decomposing {len(f)} triangles")
        parts = convex_parts(v, f, convex_tol=_CONVEX_TOL, threshold=_COACD_THRESHOLD, max_parts=MAX_PARTS, cache=True)
    finally:
        progress.close()
    return {"parts": parts, "volume_m3": float(volume), "inertia_m5": inertia, "notes": notes}


def load_mesh_object(
    path: str | Path,
    *,
    scale: float = 1.0,
    density_kg_m3: float = DEFAULT_DENSITY_KG_M3,
    friction: float = 0.8,
    category: str = "other",
    up_axis: str = "z",
    cache: bool = True,
) -> ObjectModel:
    """One object from a mesh file (see :func:`load_object_set` for the rules).

    ``cache``: reuse (and store) the loaded geometry under ``cache_dir()/objects``.
    """
    from graspbench.decomposition import cache_dir

    path = Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: no such mesh file")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: file is empty")
    if up_axis not in ("z", "y"):
        raise ValueError(f"up_axis must be 'z' or 'y', got {up_axis!r}")
    entry_path = cache_dir() / "objects" / f"{_object_key(path, scale, up_axis)}.npz"
    entry = _load_cached(entry_path) if cache else None
    if entry is None:
        entry = _compute_object(path, scale, up_axis)
        if cache:
            _save_cached(entry_path, entry)
    for note in entry["notes"]:  # stored without the path: the same bytes may sit in another file
        warnings.warn(f"{path}: {note}", stacklevel=2)
    parts = entry["parts"]
    allp = np.concatenate(parts)
    ctr = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
    parts_t = []
    for p in parts:
        p = np.ascontiguousarray(p - ctr)
        p.setflags(write=False)
        parts_t.append(p)
    size = tuple(float(s) for s in allp.max(axis=0) - allp.min(axis=0))
    volume = entry["volume_m3"]
    mass = float(density_kg_m3 * volume)
    inertia = density_kg_m3 * entry["inertia_m5"]
    dims = " x ".join(f"{s * 1000:.3g}" for s in size) + " mm"
    if min(size) < MIN_EXTENT_M:
        raise MeshError(f"{path}: {dims} (scale={scale}) is thinner than {MIN_EXTENT_M * 1000:g} mm, too small "
                        "for MuJoCo to simulate; check the file's units and scale")
    if mass < MIN_MASS_KG:
        raise MeshError(f"{path}: {dims}, {mass:.3g} kg at {density_kg_m3:g} kg/m^3 is below the "
                        f"{MIN_MASS_KG:g} kg MuJoCo needs; check the file's units, scale and density")
    if inertia < MIN_INERTIA_KG_M2:
        raise MeshError(f"{path}: {dims}, smallest moment of inertia {inertia:.3g} kg m^2 is below the "
                        f"{MIN_INERTIA_KG_M2:g} kg m^2 MuJoCo needs; check the file's units, scale and density")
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
        mass_kg=mass,
        friction=float(friction),
        size_m=size,  # type: ignore[arg-type]
        rgba=_default_rgba(path.stem),
        source=str(path),
        volume_m3=float(volume),
    )


def mesh_files(folder: str | Path) -> list[Path]:
    """The mesh files of ``folder`` (by suffix, sorted); other files are ignored."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)


def load_object_set(
    folder: str | Path,
    *,
    scale: float = 1.0,
    density_kg_m3: float = DEFAULT_DENSITY_KG_M3,
    friction: float = 0.8,
    category: str = "other",
    up_axis: str = "z",
) -> dict[str, ObjectModel]:
    """Objects from every OBJ/STL/PLY/GLB (also glTF, OFF) file in ``folder``, keyed by file stem.

    ``scale`` converts file units to metres (0.001 for millimetres); mass is
    ``density_kg_m3`` (kg/m^3) x the mesh volume; every object gets ``friction`` and
    ``category``. ``up_axis="y"`` reads y-up files (the glTF convention). Broken, empty or
    non-mesh files, meshes that stay open after repair and objects below the MuJoCo floors raise
    :class:`MeshError` naming the file; other files in the folder are ignored. Non-convex meshes
    are decomposed with CoACD on first load and cached.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ObjectSetError(f"{folder}: not a directory of mesh files")
    if not (np.isfinite(scale) and scale > 0):
        raise ObjectSetError(f"scale must be a positive number, got {scale}")
    if not density_kg_m3 > 0:
        raise ObjectSetError(f"density_kg_m3 must be positive, got {density_kg_m3}")
    if not friction > 0:
        raise ObjectSetError(f"friction must be positive, got {friction}")
    if category not in CATEGORIES:
        raise ObjectSetError(f"category {category!r} is not one of {', '.join(CATEGORIES)}")
    files = mesh_files(folder)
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
