"""User meshes: read, repair and set down a mesh file, then turn it into an :class:`ObjectModel`.

:func:`load_object_set` turns a folder of OBJ/STL/PLY/GLB files into objects, by these rules:

- A closed manifold, or one that becomes one by re-winding faces and fan-filling holes whose
  boundary is a set of simple loops, is used as it is (separate closed bodies are summed); its
  volume, centre of mass and inertia come from the surface, and it is decomposed with CoACD
  unless it is convex within 3 % (:mod:`graspbench.objects.decomposition`). Closed bodies that overlap
  (their summed volume over 8 % more than the solid they fill together, :func:`_overlap`)
  are self-intersecting and are treated as below.
- Any other surface (non-manifold edges, open boundaries that cannot be filled, not orientable)
  is measured on a voxel grid (100 voxels across, :func:`_enclosure`). If it walls off a volume
  (over 1 % of its convex hull) it is decomposed from CoACD's manifold remesh
  (``preprocess_mode="on"``); if it walls off nothing but covers at least half of the boundary
  of its bodies' convex hulls (a scan with holes too large or tangled to fill) each connected
  body becomes its convex hull (the largest ``max_parts`` of them), as it does when CoACD fails
  or its remesh keeps under half the volume walled off.
  Either way a warning says so ("not a closed manifold (N non-manifold edges, M open boundary
  loops): ..." or "self-intersecting (...): ..."), and volume, centre of mass, inertia and
  rest pose come from the convex parts, the volume being the sum of their hull volumes (exact
  for disjoint hulls; CoACD's parts may overlap slightly and the sum counts the overlaps twice:
  a few per cent at the default threshold, more at coarse ones).
- Rejected with a :class:`MeshError` naming the file and why, in one line: an empty, unreadable
  or non-mesh file, fewer than 4 usable triangles, a surface that encloses no volume (flat, or
  sheets and fins that wall off nothing), more than 1 m across (check ``scale``), and objects
  below the floors MuJoCo needs (:data:`MIN_EXTENT_M`, :data:`MIN_MASS_KG`,
  :data:`MIN_INERTIA_KG_M2`).

Each object is set down on its stable facet nearest to its own -z. An object on which even the
narrowest strip the pads can close across is wider than the gripper opening
(:func:`graspbench.objects.graspability.narrowest_grasp_width`) loads with a
:class:`GraspabilityWarning` (it stays in the set; a trial on it will simply fail). A folder's
rejected files are listed in one :class:`ObjectSetWarning` (``strict=True``: a
:class:`MeshError` naming every one); a folder with no usable file raises.

A loaded object (its parts, volume, rest pose and the warnings it raised) is cached on disk
under ``cache_dir()/objects``, keyed by the file's bytes and every loading and decomposition
parameter (``coacd_threshold``, ``max_parts`` included), so a large mesh is read, repaired and
decomposed once per machine, not once per worker. Units: metres, kilograms, m^3.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np

from graspbench._io import atomic_write
from graspbench.objects.model import (
    CATEGORIES,
    DEFAULT_COACD_THRESHOLD,
    DEFAULT_DENSITY_KG_M3,
    GRIPPER_MAX_OPENING_M,
    MAX_PARTS,
    MAX_PARTS_LIMIT,
    MESH_SUFFIXES,
    GraspabilityWarning,
    MeshError,
    ObjectModel,
    ObjectSetError,
    ObjectSetWarning,
)

# Smallest object MuJoCo simulates stably at the scene's 2 ms step (every body's mass and
# principal moments of inertia must stay far above mjMINVAL = 1e-15): a user mesh below any of
# these floors is rejected at load.
MIN_EXTENT_M = 0.002  # every side of the object's bounding box (m)
MIN_MASS_KG = 1e-6  # density x volume (kg)
MIN_INERTIA_KG_M2 = 1e-12  # smallest principal moment of inertia about the centre of mass (kg m^2)

LARGE_MESH_BYTES = 4 << 20  # mesh files at least this large (4 MiB, ~80k binary STL triangles) show progress
_OBJECT_CACHE_VERSION = "graspbench-object-v4"  # bump whenever what a file loads to changes
_CONVEX_TOL = 0.03  # a mesh within 3 % (volume) of its hull becomes one convex part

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


def _edge_counts(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges (E x 2, sorted pairs) of a triangle list and how many faces use each."""
    und = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(und, axis=0, return_counts=True)
    return edges, counts


def _components(n_vertices: int, f: np.ndarray) -> np.ndarray:
    """Connected body of each face (faces joined through shared vertices), labels 0..K-1."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    n_f = len(f)
    incidence = sp.coo_matrix((np.ones(3 * n_f), (f.reshape(-1), n_vertices + np.repeat(np.arange(n_f), 3))),
                              shape=(n_vertices + n_f, n_vertices + n_f))
    _, label = connected_components(incidence.tocsr(), directed=False)
    _, label = np.unique(label[n_vertices:], return_inverse=True)
    return label.reshape(-1)


def _defects(f: np.ndarray) -> str:
    """What keeps a surface from being a closed manifold, in words (for the warning)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    edges, counts = _edge_counts(f)
    n_nm = int(np.sum(counts > 2))
    open_edges = edges[counts == 1]
    n_loops = 0
    if len(open_edges):
        used, idx = np.unique(open_edges, return_inverse=True)
        idx = idx.reshape(-1, 2)
        g = sp.coo_matrix((np.ones(len(idx)), (idx[:, 0], idx[:, 1])), shape=(len(used), len(used)))
        n_loops = int(connected_components(g.tocsr(), directed=False)[0])
    what = [f"{n_nm} non-manifold edge{'s' if n_nm != 1 else ''}"]
    what.append(f"{n_loops} open boundary loop{'s' if n_loops != 1 else ''}")
    return ", ".join(what)


def _read_mesh(path: Path, scale: float, up_axis: str,
               progress=None) -> tuple[np.ndarray, np.ndarray, list[str], str | None]:
    """The file's triangles (m), repaired into a closed, outward-wound mesh if that is possible.

    Returns (vertices, faces, notes, defect): ``notes`` are the repairs made, for warnings
    (without the path); ``defect`` is None for a closed manifold, else what keeps the surface
    from being one (non-manifold edges, open boundary loops that cannot be filled, a surface
    that cannot be oriented), in words, and the triangles are returned as read (cleaned of
    degenerate and duplicate faces) for :func:`_broken_parts`.
    """
    import trimesh

    from graspbench.objects.primitives import is_closed_manifold, mesh_volume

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
    _, counts = _edge_counts(f)
    if np.any(counts > 2):
        return v, f, [], _defects(f)
    fixed = _fix_winding(f)
    if fixed is None:
        return v, f, [], f"{_defects(f)}, not orientable"
    f = fixed
    holes = 0
    if not is_closed_manifold(f):
        try:
            v2, f2, holes = _fill_holes(v, f)
        except ValueError:
            return v, f, [], _defects(f)
        if not is_closed_manifold(f2):
            return v, f, [], _defects(f)
        v, f = v2, f2
    # orient every closed piece outward
    label = _components(len(v), f)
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
    return v, f, notes, None


def _surface_voxels(v: np.ndarray, f: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The voxels (``resolution`` across the longest side) a triangle soup passes through.

    Returns (occupied bool grid, grid origin (m), voxel edge (m)); the surface is sampled at a
    third of a voxel, so a surface without holes leaves no face-connected gap.
    """
    lo, hi = v.min(axis=0), v.max(axis=0)
    h = float((hi - lo).max()) / resolution
    origin = lo - 1.5 * h  # one empty layer all round, for the flood fill
    shape = np.ceil((hi - lo) / h).astype(int) + 4
    tri = v[f]
    # each triangle: lines parallel to its longest edge AB, a third of a voxel apart, towards C
    edge_len = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2)  # |v0v1|, |v1v2|, |v2v0|
    k = np.argmax(edge_len, axis=1)
    A = tri[np.arange(len(tri)), k]
    B = tri[np.arange(len(tri)), (k + 1) % 3]
    C = tri[np.arange(len(tri)), (k + 2) % 3]
    longest = edge_len[np.arange(len(tri)), k]
    area2 = np.linalg.norm(np.cross(B - A, C - A), axis=1)
    n_l = np.ceil(3.0 * longest / h).astype(np.int64) + 1  # points per line
    n_s = np.ceil(3.0 * area2 / np.maximum(longest, 1e-300) / h).astype(np.int64) + 1  # lines
    counts = n_l * n_s
    grid = np.zeros(shape, dtype=bool)
    start = 0
    while start < len(tri):  # in chunks of about 4M points
        stop = start + max(1, int(np.searchsorted(np.cumsum(counts[start:]), 4_000_000)))
        sl = slice(start, stop)
        c = counts[sl]
        tid = np.repeat(np.arange(stop - start), c)
        local = np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c)
        nl = n_l[sl][tid]
        si = (local // nl) / np.maximum(n_s[sl][tid] - 1, 1)
        li = (local % nl) / np.maximum(nl - 1, 1)
        a_, b_, c_ = A[sl][tid], B[sl][tid], C[sl][tid]
        pts = a_ + si[:, None] * (c_ - a_) + (li * (1 - si))[:, None] * (b_ - a_)
        idx = np.floor((pts - origin) / h).astype(np.int64)
        grid[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        start = stop
    return grid, origin, h


def _enclosure(v: np.ndarray, f: np.ndarray, label: np.ndarray, resolution: int = 100) -> tuple[float, float]:
    """How much a surface that is not a closed manifold encloses, orientation-free.

    Returns (enclosed, covered): ``enclosed`` is the volume (m^3) of the voxels (``resolution``
    across) the surface walls off from the outside, not counting the surface's own voxels, after
    closing gaps under two voxels; ``covered`` is the fraction of the boundary of each connected
    body's convex hull that lies on the surface (area-weighted over the bodies): near 1 for a
    scan with holes, low for fins and sheets.
    """
    from scipy import ndimage
    from scipy.spatial import ConvexHull, QhullError

    surface, origin, h = _surface_voxels(v, f, resolution)
    thick = ndimage.binary_dilation(surface)
    solid = ndimage.binary_erosion(ndimage.binary_fill_holes(thick)) | surface
    enclosed = float((solid & ~thick).sum()) * h**3
    rng = np.random.default_rng(0)
    hits, total = 0.0, 0.0
    for k in range(int(label.max()) + 1):
        body = v[np.unique(f[label == k])]
        if len(body) > 20000:  # the hull of a subset: inside the hull, within a voxel of it
            body = body[rng.choice(len(body), 20000, replace=False)]
        try:
            hull = ConvexHull(body)
        except QhullError:
            continue  # a flat body: no hull boundary to cover
        tri = body[hull.simplices]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        pick = rng.choice(len(tri), size=2000, p=area / area.sum())
        r1, r2 = rng.random((2, 2000, 1))
        flip = r1 + r2 > 1
        r1, r2 = np.where(flip, 1 - r1, r1), np.where(flip, 1 - r2, r2)
        q = tri[pick, 0] + r1 * (tri[pick, 1] - tri[pick, 0]) + r2 * (tri[pick, 2] - tri[pick, 0])
        idx = np.clip(np.floor((q - origin) / h).astype(np.int64), 0, np.array(thick.shape) - 1)
        hits += area.sum() * float(thick[idx[:, 0], idx[:, 1], idx[:, 2]].mean())
        total += area.sum()
    return enclosed, (hits / total if total > 0 else 0.0)


def _overlap(v: np.ndarray, f: np.ndarray, resolution: int = 100) -> str | None:
    """Whether the closed bodies of an outward-wound mesh overlap, in words (None: they do not).

    Their summed volume is compared with the volume of the solid they fill together on a voxel
    grid (``resolution`` across, the surface voxels counted half), which is within about 4 % of
    the truth; a sum more than 8 % larger means bodies inside one another.
    """
    from scipy import ndimage

    from graspbench.objects.primitives import mesh_volume

    label = _components(len(v), f)
    n = int(label.max()) + 1
    if n < 2:
        return None
    surface, _, h = _surface_voxels(v, f, resolution)
    filled = float(ndimage.binary_fill_holes(surface).sum() - 0.5 * surface.sum()) * h**3
    summed = mesh_volume(v, f)
    if summed <= 1.08 * filled:
        return None
    return f"{n} closed bodies overlap by about {1 - filled / summed:.0%} of their summed volume"


def _hull_mesh(parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The convex parts as one closed, outward-wound triangle mesh (their hulls side by side)."""
    from scipy.spatial import ConvexHull

    vs, fs, n = [], [], 0
    for p in parts:
        hull = ConvexHull(p)
        tri = hull.simplices.copy()
        # scipy's facet normals point outward: wind each triangle to agree with its own
        e = p[tri]
        normal = np.cross(e[:, 1] - e[:, 0], e[:, 2] - e[:, 0])
        wrong = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
        tri[wrong] = tri[wrong][:, ::-1]
        vs.append(p)
        fs.append(tri + n)
        n += len(p)
    return np.concatenate(vs), np.concatenate(fs)


def _broken_parts(path: Path, v: np.ndarray, f: np.ndarray, defect: str, threshold: float, max_parts: int,
                  progress=None, overlapping: bool = False) -> tuple[list[np.ndarray], str]:
    """Convex parts of a surface that is not a closed manifold, and what was done, in words.

    Flat (the hull of all vertices has no volume) or walling off nothing while covering little
    of its own hull (fins, sheets): :class:`MeshError`. Walling off a volume: CoACD's manifold
    remesh of it, decomposed. Walling off nothing but wrapping its hull (a scan whose holes are
    too large or too tangled to fill): the convex hull of each connected body; also the
    fallback when CoACD fails, or when its coarser remesh (50 cells across) leaked through a gap
    and its parts hold under half the volume walled off here, if the surface covers at least
    half of its hull. Closed bodies that overlap (``overlapping``) fall back to one hull of them
    all, not a hull each (nested hulls would count their shared volume twice).
    """
    from scipy.spatial import QhullError

    from graspbench.objects.decomposition import hull_vertices, decompose
    from graspbench.objects.primitives import hull_volume

    extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
    try:
        hull_vol = hull_volume(v)
    except QhullError:  # all vertices in one plane (or on one line)
        hull_vol = 0.0
    if not hull_vol > 1e-6 * extent**3:
        raise MeshError(f"{path}: encloses no volume (flat: {defect}); a surface, not a solid")
    label = _components(len(v), f)
    n_bodies = int(label.max()) + 1
    enclosed, covered = _enclosure(v, f, label)
    how = ""
    if enclosed > 0.01 * hull_vol:
        def show(n):
            if progress is not None:
                progress.show(f"CoACD on the manifold remesh of {n} triangles")

        try:
            parts = decompose(v, f, threshold=threshold, max_convex_hull=max_parts, remesh=True, before_run=show)
        except RuntimeError as exc:  # CoACD returned no part with volume
            how = f"CoACD failed ({type(exc).__name__}: {exc}); "
        else:
            got = sum(hull_volume(p) for p in parts)
            if got >= 0.5 * enclosed or covered < 0.5:
                kept = "" if got >= 0.5 * enclosed else f" (its parts hold only {got / enclosed:.0%} of the volume walled off)"
                return parts, f"decomposed from CoACD's manifold remesh{kept}"
            # its coarser remesh leaked through a gap and kept only a skin
            how = f"CoACD's manifold remesh kept {got / enclosed:.0%} of the enclosed volume; "
    elif covered < 0.5:
        raise MeshError(f"{path}: encloses no volume ({defect}; walls nothing off and covers {covered:.0%} of its "
                        "convex hull); a surface, not a solid")
    else:
        how = f"walls nothing off, holes too large to close ({covered:.0%} of its hull covered); "
    if overlapping:
        return [hull_vertices(v)], f"{how}convex hull of its {n_bodies} overlapping bodies together"
    parts = []
    for k in range(n_bodies):
        pts = v[np.unique(f[label == k])]
        try:
            hv = hull_vertices(pts)
        except QhullError:
            continue  # a flat body: nothing to collide with
        if hull_volume(hv) > 1e-12:
            parts.append(hv)
    if not parts:
        raise MeshError(f"{path}: encloses no volume ({defect}); a surface, not a solid")
    if len(parts) > max_parts:  # a scan in fragments: the largest bodies make the object
        vols = np.array([hull_volume(p) for p in parts])
        order = np.argsort(-vols)
        left = float(vols[order[max_parts:]].sum() / vols.sum())
        parts = [parts[i] for i in np.sort(order[:max_parts])]
        how += f"the {n_bodies - max_parts} smallest bodies ({left:.1%} of the volume) left out; "
    word = "body" if n_bodies == 1 else f"of {n_bodies} connected bodies"
    return parts, f"{how}convex hull of {'the' if n_bodies == 1 else 'each'} {word}"


def default_rgba(name: str) -> tuple[float, float, float, float]:
    palette = ((0.85, 0.33, 0.1), (0.0, 0.45, 0.74), (0.93, 0.69, 0.13), (0.49, 0.18, 0.56),
               (0.47, 0.67, 0.19), (0.3, 0.75, 0.93), (0.64, 0.08, 0.18), (0.6, 0.6, 0.6))
    r, g, b = palette[int(hashlib.sha256(name.encode()).hexdigest(), 16) % len(palette)]
    return (r, g, b, 1.0)




class _Progress:
    """A tqdm bar over the steps of loading one mesh: from the start for large files, from the
    moment CoACD starts (:meth:`show`) for any other."""

    def __init__(self, path: Path, total: int, show: bool):
        self._name = path.name
        self._total = total
        self._bar = None
        self._started = False
        self._done = 0
        if show:
            self._open()

    def _open(self) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=self._total, initial=self._done, desc=self._name, unit="step", leave=False,
                         bar_format="{desc} | step {n_fmt}/{total_fmt} [{elapsed}]")

    def show(self, what: str) -> None:
        """Show the bar from now on (if it is not yet shown), describing the current step."""
        if self._bar is None:
            self._open()
        self._bar.set_description_str(f"{self._name}: {what}")

    def step(self, what: str) -> None:
        """The previous step is done; ``what`` starts now."""
        if self._started:
            self._done += 1
            if self._bar is not None:
                self._bar.update(1)
        self._started = True
        if self._bar is not None:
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


def _object_key(path: Path, scale: float, up_axis: str, threshold: float, max_parts: int) -> str:
    from graspbench.objects.decomposition import COACD_MAX_FACES, COACD_PARAMS

    h = hashlib.sha256()
    h.update(_OBJECT_CACHE_VERSION.encode())
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            h.update(chunk)
    params = {"scale": float(scale), "up_axis": up_axis, "coacd": COACD_PARAMS, "threshold": float(threshold),
              "max_parts": int(max_parts), "convex_tol": _CONVEX_TOL, "max_faces": COACD_MAX_FACES,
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
        atomic_write(path, lambda f: np.savez(
            f, n=len(entry["parts"]), volume_m3=entry["volume_m3"], inertia_m5=entry["inertia_m5"],
            notes=np.array(entry["notes"], dtype=str), **{f"part_{i}": p for i, p in enumerate(entry["parts"])}))
    except OSError:
        pass  # a read-only cache only costs time


def _set_down(path: Path, v: np.ndarray, com: np.ndarray, notes: list[str]) -> np.ndarray:
    """The rotation (3 x 3) that sets ``v`` down on its stable facet nearest to its own -z."""
    from graspbench.objects.rest_pose import rest_rotation

    try:
        R, margin = rest_rotation(v, com, min_margin=0.0)
    except ValueError as exc:
        raise MeshError(f"{path}: no facet it can rest on stably (does it roll?)") from exc
    turned = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
    if turned > 1.0:
        notes.append(f"set down on its nearest stable facet, turned {turned:.0f} deg")
    if margin < 0.002:
        notes.append(f"rests with only {margin * 1000:.1f} mm stability margin")
    return R


def _check_thickness(path: Path, v: np.ndarray, scale: float) -> None:
    size = v.max(axis=0) - v.min(axis=0)
    if float(size.min()) < MIN_EXTENT_M:
        raise MeshError(f"{path}: {' x '.join(f'{x * 1000:.3g}' for x in size)} mm (scale={scale}) is thinner "
                        f"than {MIN_EXTENT_M * 1000:g} mm, too small for MuJoCo to simulate; check the file's "
                        "units and scale")


def _compute_object(path: Path, scale: float, up_axis: str, threshold: float = DEFAULT_COACD_THRESHOLD,
                    max_parts: int = MAX_PARTS) -> dict:
    """Read, repair, set down and decompose one mesh file (the uncached path)."""
    from graspbench.objects.decomposition import convex_parts
    from graspbench.objects.primitives import mesh_centroid, mesh_volume

    progress = _Progress(path, 4, show=path.stat().st_size >= LARGE_MESH_BYTES)
    try:
        progress.step("reading")
        v, f, notes, defect = _read_mesh(path, scale, up_axis, progress)
        extent = v.max(axis=0) - v.min(axis=0)
        if float(extent.max()) > 1.0:
            raise MeshError(
                f"{path}: {float(extent.max()):.3g} m across after scale={scale}; if the file is in "
                "millimetres pass scale=0.001"
            )
        kind = "not a closed manifold"
        if defect is None:
            overlap = _overlap(v, f)
            if overlap is not None:  # closed bodies inside one another: their volumes cannot be summed
                kind, defect = "self-intersecting", overlap
                notes = [n for n in notes if "separate bodies" not in n]
        if defect is not None:
            # the parts are the solid; mass, inertia and rest pose follow them
            progress.step(f"decomposing {len(f)} triangles")
            parts, how = _broken_parts(path, v, f, defect, threshold, max_parts, progress,
                                       overlapping=kind == "self-intersecting")
            notes.append(f"{kind} ({defect}): {how}")
            hv, hf = _hull_mesh(parts)
            progress.step("finding its rest pose")
            R = _set_down(path, hv, mesh_centroid(hv, hf), notes)
            parts = [np.ascontiguousarray(p @ R.T) for p in parts]
            hv = hv @ R.T
            _check_thickness(path, hv, scale)
            volume = mesh_volume(hv, hf)
            inertia = _principal_inertia_per_density(hv, hf)
        else:
            progress.step("finding its rest pose")
            volume = mesh_volume(v, f)
            R = _set_down(path, v, mesh_centroid(v, f), notes)
            v = v @ R.T
            _check_thickness(path, v, scale)
            inertia = _principal_inertia_per_density(v, f)
            progress.step(f"decomposing {len(f)} triangles")
            parts = convex_parts(v, f, convex_tol=_CONVEX_TOL, threshold=threshold, max_parts=max_parts, cache=True,
                                 before_run=lambda n: progress.show(f"decomposing {n} triangles with CoACD"))
    finally:
        progress.close()
    return {"parts": parts, "volume_m3": float(volume), "inertia_m5": inertia, "notes": notes}


def check_decomposition(threshold: float, max_parts: int) -> tuple[float, int]:
    """``(threshold, max_parts)`` validated for user meshes; :class:`ObjectSetError` otherwise.

    ``threshold``: CoACD's concavity threshold, in (0, 1] (smaller: finer, more parts);
    ``max_parts``: most convex parts per object, an integer 1 to :data:`MAX_PARTS_LIMIT`.
    """
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not 0.0 < threshold <= 1.0:
        raise ObjectSetError(f"CoACD threshold must be a number in (0, 1], got {threshold!r}")
    if (isinstance(max_parts, bool) or not isinstance(max_parts, (int, np.integer))
            or not 1 <= max_parts <= MAX_PARTS_LIMIT):
        raise ObjectSetError(f"max_parts must be an integer 1-{MAX_PARTS_LIMIT}, got {max_parts!r}")
    return float(threshold), int(max_parts)


def load_mesh_object(
    path: str | Path,
    *,
    scale: float = 1.0,
    density_kg_m3: float = DEFAULT_DENSITY_KG_M3,
    friction: float = 0.8,
    category: str = "other",
    up_axis: str = "z",
    cache: bool = True,
    coacd_threshold: float = DEFAULT_COACD_THRESHOLD,
    max_parts: int = MAX_PARTS,
) -> ObjectModel:
    """One object from a mesh file (see the module docstring and :func:`load_object_set` for
    the rules and the keywords).

    ``cache``: reuse (and store) the loaded geometry under ``cache_dir()/objects``.
    """
    from graspbench.objects.decomposition import cache_dir
    from graspbench.objects.graspability import narrowest_grasp_width
    from graspbench.params import TABLE_CLEARANCE_M

    path = Path(path)
    coacd_threshold, max_parts = check_decomposition(coacd_threshold, max_parts)
    if not path.is_file():
        raise MeshError(f"{path}: no such mesh file")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: file is empty")
    if up_axis not in ("z", "y"):
        raise ValueError(f"up_axis must be 'z' or 'y', got {up_axis!r}")
    entry_path = _entry_path(cache_dir(), path, scale, up_axis, coacd_threshold, max_parts)
    entry = _load_cached(entry_path) if cache else None
    if entry is None:
        entry = _compute_object(path, scale, up_axis, coacd_threshold, max_parts)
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
    width, _, _ = narrowest_grasp_width(parts_t)
    if not np.isfinite(width):
        warnings.warn(GraspabilityWarning(f"{path}: {dims}: too low for the pads, whose fingertips stop "
                                          f"{TABLE_CLEARANCE_M * 1000:g} mm above the table"), stacklevel=2)
    elif width > GRIPPER_MAX_OPENING_M:
        warnings.warn(
            GraspabilityWarning(
                f"{path}: narrowest width the pads can close across is {width * 1000:.0f} mm, wider than the "
                f"{GRIPPER_MAX_OPENING_M * 1000:g} mm gripper opening ({dims})"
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
        rgba=default_rgba(path.stem),
        source=str(path),
        volume_m3=float(volume),
    )


def _entry_path(root: Path, path: Path, scale: float, up_axis: str, threshold: float, max_parts: int) -> Path:
    return root / "objects" / f"{_object_key(path, scale, up_axis, threshold, max_parts)}.npz"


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
    strict: bool = False,
    coacd_threshold: float = DEFAULT_COACD_THRESHOLD,
    max_parts: int = MAX_PARTS,
) -> dict[str, ObjectModel]:
    """Objects from every OBJ/STL/PLY/GLB (also glTF, OFF) file in ``folder``, keyed by file stem.

    ``scale`` converts file units to metres (0.001 for millimetres); mass is
    ``density_kg_m3`` (kg/m^3) x the volume; every object gets ``friction`` and ``category``.
    ``up_axis="y"`` reads y-up files (the glTF convention). ``coacd_threshold`` (CoACD's
    concavity threshold, (0, 1]) and ``max_parts`` (convex parts per object, 1-64) set the
    decomposition and are part of the cache key. Other files in the folder are ignored.

    A file that cannot be an object (the rules are in the module docstring) is left out: the
    others load and one :class:`ObjectSetWarning` lists every file left out and why; with
    ``strict=True`` a :class:`MeshError` naming every such file is raised instead. A folder
    with no usable mesh file raises a :class:`MeshError` (one line, every file and its reason).
    A tqdm bar counts the files when more than one must be decomposed (not when they all come
    from the cache).
    """
    from graspbench.objects.decomposition import cache_dir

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
    coacd_threshold, max_parts = check_decomposition(coacd_threshold, max_parts)
    files = mesh_files(folder)
    if not files:
        raise MeshError(f"{folder}: no mesh files ({', '.join(MESH_SUFFIXES)})")
    bad: list[str] = []
    stems: dict[str, Path] = {}
    todo: list[Path] = []
    for p in files:
        if p.stem in stems:
            bad.append(f"{p}: name {p.stem!r} is also used by {stems[p.stem]}")
        else:
            stems[p.stem] = p
            todo.append(p)
    root = cache_dir()
    uncached = [p for p in todo if p.stat().st_size > 0
                and not _entry_path(root, p, scale, up_axis, coacd_threshold, max_parts).is_file()]
    bar = None
    if len(uncached) > 1:
        from tqdm import tqdm

        bar = tqdm(total=len(uncached), desc=f"{folder.name}: meshes", unit="file", leave=False)
    out: dict[str, ObjectModel] = {}
    try:
        for p in todo:
            try:
                out[p.stem] = load_mesh_object(p, scale=scale, density_kg_m3=density_kg_m3, friction=friction,
                                               category=category, up_axis=up_axis, coacd_threshold=coacd_threshold,
                                               max_parts=max_parts)
            except MeshError as exc:
                bad.append(str(exc))
            if bar is not None and p in uncached:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if bad and not out:
        raise MeshError(f"{folder}: no usable mesh file: " + "; ".join(bad) if len(bad) > 1 else bad[0])
    if bad and strict:
        raise MeshError(f"{folder}: {len(bad)} of {len(files)} mesh files cannot be objects (strict): "
                        + "; ".join(bad))
    if bad:
        warnings.warn(ObjectSetWarning(f"{folder}: {len(bad)} of {len(files)} mesh files left out: " + "; ".join(bad)),
                      stacklevel=2)
    return out
