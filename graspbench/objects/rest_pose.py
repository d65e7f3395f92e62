"""Resting poses: the planar facets of a convex hull and how stably a body stands on each.

Facets come from one qhull convex hull of the vertices (O(n log n)); hull triangles within an
angle and a distance of one plane are merged into one facet with a k-d tree over the facet
normals, so the whole computation stays O(n log n) for meshes of a million faces. Units: metres,
radians; normals are unit vectors pointing out of the body.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

FACET_TOL_M = 5e-5  # hull triangles within this distance of one plane (m) ...
FACET_ANGLE_TOL_RAD = 1.5e-3  # ... and this angle of its normal (rad) form one facet


@dataclass(frozen=True)
class HullFacets:
    """The planar facets of a convex hull, most downward-facing (normal closest to -z) first.

    ``normals`` K x 3 (unit, outward); facet k's vertices are
    ``vertex_index[starts[k]:starts[k + 1]]`` (indices into the input points, ascending);
    ``n_triangles[k]`` is how many hull triangles it merged.
    """

    normals: np.ndarray
    starts: np.ndarray
    vertex_index: np.ndarray
    n_triangles: np.ndarray

    def __len__(self) -> int:
        return len(self.normals)

    def indices(self, k: int) -> np.ndarray:
        return self.vertex_index[self.starts[k]: self.starts[k + 1]]


def _greedy_planes(planes: np.ndarray, tol: float, angle_tol: float) -> np.ndarray:
    """Cluster ``planes`` (U x 4, rows already in processing order) into facets.

    Row j joins the earliest earlier representative within ``angle_tol`` (normals) and ``tol``
    (offsets); otherwise it becomes a representative itself. Candidate pairs come from a k-d
    tree query over the unit normals, so only near-parallel planes are ever compared. Returns
    the representative row of every row.
    """
    n = len(planes)
    rep = np.arange(n)
    if n < 2:
        return rep
    cos_tol = np.cos(angle_tol)
    # |a - b| < sqrt(2 - 2 cos) <=> a . b > cos for unit a, b; a little slack, then the exact test
    radius = float(np.sqrt(max(2.0 - 2.0 * cos_tol, 0.0))) * (1.0 + 1e-6) + 1e-12
    pairs = cKDTree(planes[:, :3]).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return rep
    a, b = pairs.min(axis=1), pairs.max(axis=1)  # a comes before b
    ok = (np.einsum("ij,ij->i", planes[a, :3], planes[b, :3]) > cos_tol) & (np.abs(planes[a, 3] - planes[b, 3]) < tol)
    a, b = a[ok], b[ok]
    if len(a) == 0:
        return rep
    order = np.lexsort((a, b))
    a, b = a[order].tolist(), b[order].tolist()
    is_rep = np.ones(n, dtype=bool)
    i, m = 0, len(a)
    while i < m:
        j = b[i]
        while i < m and b[i] == j:
            if is_rep[a[i]]:  # earliest earlier representative that matches
                rep[j] = a[i]
                is_rep[j] = False
                while i < m and b[i] == j:
                    i += 1
                break
            i += 1
    return rep


def hull_facet_table(
    vertices: np.ndarray, tol: float = FACET_TOL_M, angle_tol: float = FACET_ANGLE_TOL_RAD
) -> HullFacets:
    """The convex hull's planar facets as arrays (see :class:`HullFacets`).

    Hull triangles within ``angle_tol`` rad and ``tol`` m of a facet's first (most downward)
    triangle join that facet, so micrometre noise in decomposed parts does not split a flat
    bottom. O(n log n) in the number of vertices.
    """
    pts = np.asarray(vertices, dtype=np.float64)
    hull = ConvexHull(pts)
    eq = hull.equations
    simplices = hull.simplices
    order = np.argsort(eq[:, 2], kind="stable")
    rank = np.empty(len(eq), dtype=np.int64)
    rank[order] = np.arange(len(eq))
    # qhull triangulates a merged facet into triangles that share one exact plane: group them
    planes, inverse = np.unique(eq, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    first = np.full(len(planes), len(eq), dtype=np.int64)
    np.minimum.at(first, inverse, rank)
    porder = np.argsort(first, kind="stable")  # planes in the order their first triangle comes
    pos = np.empty(len(planes), dtype=np.int64)
    pos[porder] = np.arange(len(planes))
    rep_pos = _greedy_planes(planes[porder], tol, angle_tol)  # in processing positions
    reps = np.unique(rep_pos)  # facet k <-> k-th representative in processing order
    facet_of_pos = np.searchsorted(reps, rep_pos)
    facet_of_tri = facet_of_pos[pos[inverse]]
    normals = planes[porder[reps], :3]
    # row-wise dot products (matmul), as np.linalg.norm computes them for a single vector
    normals = normals / np.sqrt((normals[:, None, :] @ normals[:, :, None]).reshape(-1, 1))
    n_tri = np.bincount(facet_of_tri, minlength=len(reps))
    nv = len(pts)
    keys = np.unique(facet_of_tri[:, None].astype(np.int64) * nv + simplices)
    facet_of_key = keys // nv
    starts = np.searchsorted(facet_of_key, np.arange(len(reps) + 1))
    return HullFacets(normals, starts, keys % nv, n_tri)


def hull_facets(
    vertices: np.ndarray, tol: float = FACET_TOL_M, angle_tol: float = FACET_ANGLE_TOL_RAD
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Planar facets of the convex hull: (outward unit normal, indices of the facet's vertices).

    Hull triangles within ``angle_tol`` rad and ``tol`` m of one plane form one facet, so
    micrometre noise in decomposed parts does not split a flat bottom. Sorted from the most
    downward-facing (normal closest to -z) up. O(n log n); see :func:`hull_facet_table`.
    """
    t = hull_facet_table(vertices, tol, angle_tol)
    return [(t.normals[k], t.indices(k)) for k in range(len(t))]


def _support_margin(points_2d: np.ndarray, q: np.ndarray) -> float:
    """Signed distance (m) from ``q`` to the boundary of the convex hull of ``points_2d``.

    Positive inside. Degenerate supports (a line or a point) give the negative distance.
    """
    try:
        hull = ConvexHull(points_2d)
    except Exception:
        return -float(np.min(np.linalg.norm(points_2d - q, axis=1)))
    # equations: n . x + d <= 0 inside, n unit
    return float(-np.max(hull.equations[:, :2] @ q + hull.equations[:, 2]))


def _plane_basis(normal: np.ndarray) -> np.ndarray:
    a = np.cross(normal, [1.0, 0.0, 0.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(normal, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(normal, a)], axis=1)


def facet_margin(points: np.ndarray, normal: np.ndarray, com: np.ndarray) -> float:
    """How far (m) ``com`` projects inside the convex polygon ``points`` lying in a plane of
    unit ``normal`` (negative: outside, the body topples off that facet)."""
    basis = _plane_basis(normal)
    return _support_margin(points @ basis, com @ basis)


def _triangle_margins(tri: np.ndarray, q: np.ndarray) -> np.ndarray:
    """:func:`_support_margin` of many 2-D triangles at once (T x 3 x 2 points, T x 2 queries).

    NaN where a triangle is degenerate (callers fall back to the general routine there).
    """
    out = np.full(len(tri), -np.inf)
    for i in range(3):
        p0, p1, opp = tri[:, i], tri[:, (i + 1) % 3], tri[:, (i + 2) % 3]
        e = p1 - p0
        m = np.column_stack([e[:, 1], -e[:, 0]])
        length = np.linalg.norm(m, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            m = m / length[:, None]
            side = np.einsum("ij,ij->i", m, opp - p0)
            m = np.where((side > 0)[:, None], -m, m)  # outward: away from the opposite corner
            val = np.einsum("ij,ij->i", m, q - p0)
        out = np.maximum(out, val)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area2 = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    scale = np.max(np.abs(tri - tri[:, :1]), axis=(1, 2)) ** 2
    res = -out
    res[~(area2 > 1e-9 * scale) | ~np.isfinite(res)] = np.nan
    return res


def _single_triangle_margins(vertices: np.ndarray, facets: HullFacets, com: np.ndarray) -> np.ndarray:
    """:func:`facet_margin` of every facet that is one hull triangle (NaN for the others)."""
    margins = np.full(len(facets), np.nan)
    single = np.flatnonzero(facets.n_triangles == 1)
    single = single[facets.starts[single + 1] - facets.starts[single] == 3]
    if len(single):
        idx = facets.vertex_index[facets.starts[single][:, None] + np.arange(3)]
        n = facets.normals[single]
        a = np.cross(n, [1.0, 0.0, 0.0])
        small = np.linalg.norm(a, axis=1) < 1e-6
        a[small] = np.cross(n[small], [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        b = np.cross(n, a)
        p = vertices[idx]  # T x 3 x 3
        tri = np.stack([np.einsum("tkj,tj->tk", p, a), np.einsum("tkj,tj->tk", p, b)], axis=2)
        q = np.column_stack([a @ com, b @ com])
        margins[single] = _triangle_margins(tri, q)
    return margins


def facet_margins(vertices: np.ndarray, facets: HullFacets, com: np.ndarray) -> np.ndarray:
    """:func:`facet_margin` of every facet (m), single triangles vectorised."""
    pts = np.asarray(vertices, dtype=np.float64)
    com = np.asarray(com, dtype=np.float64)
    margins = _single_triangle_margins(pts, facets, com)
    for k in np.flatnonzero(np.isnan(margins)):
        margins[k] = facet_margin(pts[facets.indices(int(k))], facets.normals[k], com)
    return margins


def rest_facets(vertices: np.ndarray, com: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Every hull facet as (outward unit normal, stability margin in m), most downward first."""
    t = hull_facet_table(vertices)
    return list(zip(t.normals, facet_margins(vertices, t, com).tolist()))


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation matrix taking unit vector ``a`` onto unit vector ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c > 1 - 1e-12:
        return np.eye(3)
    if c < -1 + 1e-12:
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def rest_rotation(vertices: np.ndarray, com: np.ndarray, min_margin: float = 0.002) -> tuple[np.ndarray, float]:
    """Rotation that sets a body down on its stable facet closest to the designed "down" (-z).

    Returns (R, margin): apply ``x' = R x``; ``margin`` (m) is how far inside the support polygon
    the centre of mass ``com`` falls in that pose. Raises ValueError if no facet is stable by
    ``min_margin``.
    """
    pts = np.asarray(vertices, dtype=np.float64)
    com = np.asarray(com, dtype=np.float64)
    t = hull_facet_table(pts)
    margins = _single_triangle_margins(pts, t, com)
    for k in range(len(t)):  # most downward first; merged facets are measured only when reached
        m = margins[k]
        if np.isnan(m):
            m = facet_margin(pts[t.indices(k)], t.normals[k], com)
        if m >= min_margin:
            return rotation_between(t.normals[k], np.array([0.0, 0.0, -1.0])), float(m)
    raise ValueError("no stable resting facet")


def support_margin(parts: Iterable[np.ndarray], com: np.ndarray, tol: float = 1e-4) -> float:
    """How far (m) ``com`` projects inside the support polygon of ``parts`` resting on z = min.

    The support polygon is the convex hull (x, y) of every vertex within ``tol`` m of the lowest
    one; negative means the object would topple.
    """
    pts = np.concatenate(list(parts))
    base = pts[pts[:, 2] <= pts[:, 2].min() + tol][:, :2]
    return _support_margin(base, np.asarray(com, dtype=np.float64)[:2])
