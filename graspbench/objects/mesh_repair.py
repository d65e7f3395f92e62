"""Reading a mesh file and repairing its surface: scale and up axis, face winding, holes whose
boundary is a set of simple loops, connected bodies, and the defects that remain.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from graspbench.objects.model import (
    MeshError,
)


def fix_winding(faces: np.ndarray) -> np.ndarray | None:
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


def fill_holes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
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


def edge_counts(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges (E x 2, sorted pairs) of a triangle list and how many faces use each."""
    und = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(und, axis=0, return_counts=True)
    return edges, counts


def components(n_vertices: int, f: np.ndarray) -> np.ndarray:
    """Connected body of each face (faces joined through shared vertices), labels 0..K-1."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    n_f = len(f)
    incidence = sp.coo_matrix((np.ones(3 * n_f), (f.reshape(-1), n_vertices + np.repeat(np.arange(n_f), 3))),
                              shape=(n_vertices + n_f, n_vertices + n_f))
    _, label = connected_components(incidence.tocsr(), directed=False)
    _, label = np.unique(label[n_vertices:], return_inverse=True)
    return label.reshape(-1)


def defects(f: np.ndarray) -> str:
    """What keeps a surface from being a closed manifold, in words (for the warning)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    edges, counts = edge_counts(f)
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


def read_mesh(path: Path, scale: float, up_axis: str,
               progress=None) -> tuple[np.ndarray, np.ndarray, list[str], str | None]:
    """The file's triangles (m), repaired into a closed, outward-wound mesh if that is possible.

    Returns (vertices, faces, notes, defect): ``notes`` are the repairs made, for warnings
    (without the path); ``defect`` is None for a closed manifold, else what keeps the surface
    from being one (non-manifold edges, open boundary loops that cannot be filled, a surface
    that cannot be oriented), in words, and the triangles are returned as read (cleaned of
    degenerate and duplicate faces) for :func:`broken_parts`.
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
    _, counts = edge_counts(f)
    if np.any(counts > 2):
        return v, f, [], defects(f)
    fixed = fix_winding(f)
    if fixed is None:
        return v, f, [], f"{defects(f)}, not orientable"
    f = fixed
    holes = 0
    if not is_closed_manifold(f):
        try:
            v2, f2, holes = fill_holes(v, f)
        except ValueError:
            return v, f, [], defects(f)
        if not is_closed_manifold(f2):
            return v, f, [], defects(f)
        v, f = v2, f2
    # orient every closed piece outward
    label = components(len(v), f)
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
