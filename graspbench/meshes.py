"""Procedural watertight meshes for the built-in object library.

All generators return ``(vertices, faces)``: ``vertices`` N x 3 float64 in metres, ``faces``
M x 3 int64 with outward (counter-clockwise seen from outside) winding. Every mesh is closed and
edge-manifold, so its volume follows from the divergence theorem (:func:`mesh_volume`).

Only numpy and scipy are used here (no trimesh), so the catalogue builds without optional
trimesh extras (shapely, networkx, manifold3d).

Frames: a generator's own frame is documented per function; z is "up" for everything that is
meant to stand, and :func:`rest_rotation` finds the stable resting pose closest to that intent.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

Mesh = tuple[np.ndarray, np.ndarray]  # (vertices N x 3 float64 m, faces M x 3 int64)


# ----------------------------------------------------------------------------- basic measures


def mesh_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume (m^3) of a closed triangle mesh; positive for outward winding."""
    tri = vertices[faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def mesh_centroid(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Centre of mass (m) of a closed mesh of uniform density (same frame as ``vertices``)."""
    tri = vertices[faces]
    vol6 = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))
    total = vol6.sum()
    if abs(total) < 1e-18:
        return vertices.mean(axis=0)
    return (vol6[:, None] * tri.sum(axis=1)).sum(axis=0) / (4.0 * total)


def is_closed_manifold(faces: np.ndarray) -> bool:
    """True when every undirected edge is shared by exactly two faces with opposite direction."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    directed, counts = np.unique(e, axis=0, return_counts=True)
    if np.any(counts != 1):
        return False
    und = np.sort(e, axis=1)
    _, ucounts = np.unique(und, axis=0, return_counts=True)
    return bool(np.all(ucounts == 2))


def orient_outward(vertices: np.ndarray, faces: np.ndarray) -> Mesh:
    """Flip the winding of a closed mesh when its signed volume is negative."""
    if mesh_volume(vertices, faces) < 0:
        faces = faces[:, ::-1]
    return vertices, np.ascontiguousarray(faces, dtype=np.int64)


def concatenate(meshes: list[Mesh]) -> Mesh:
    """One vertex/face array pair holding several meshes (bodies stay separate components)."""
    verts, faces, offset = [], [], 0
    for v, f in meshes:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.concatenate(verts), np.concatenate(faces).astype(np.int64)


def transform(mesh: Mesh, R: np.ndarray | None = None, t: np.ndarray | None = None) -> Mesh:
    """Apply x' = R x + t to the vertices (winding stays outward for proper rotations)."""
    v, f = mesh
    if R is not None:
        v = v @ np.asarray(R, dtype=np.float64).T
    if t is not None:
        v = v + np.asarray(t, dtype=np.float64)
    return v, f


def rot_x(angle: float) -> np.ndarray:
    """Rotation matrix about x by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def rot_y(angle: float) -> np.ndarray:
    """Rotation matrix about y by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


def rot_z(angle: float) -> np.ndarray:
    """Rotation matrix about z by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


# ----------------------------------------------------------------------------- primitives


def convex_hull_mesh(points: np.ndarray) -> Mesh:
    """Closed convex hull of ``points`` (m) with outward winding."""
    points = np.asarray(points, dtype=np.float64)
    hull = ConvexHull(points)
    used = np.unique(hull.simplices)
    remap = -np.ones(len(points), dtype=np.int64)
    remap[used] = np.arange(len(used))
    faces = remap[hull.simplices]
    verts = points[used]
    # qhull does not orient simplices; orient each face along its outward plane normal
    tri = verts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", n, hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    return verts, faces.astype(np.int64)


def box(size: tuple[float, float, float]) -> Mesh:
    """Axis-aligned box with full extents ``size`` (m), centred at the origin."""
    sx, sy, sz = (0.5 * float(s) for s in size)
    corners = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    return convex_hull_mesh(corners)


def chamfered_box(size: tuple[float, float, float], chamfer: float) -> Mesh:
    """Box of extents ``size`` (m) with all 12 edges cut at 45 degrees by ``chamfer`` (m)."""
    sx, sy, sz = (0.5 * float(s) for s in size)
    c = float(chamfer)
    pts = []
    for x in (-1, 1):
        for y in (-1, 1):
            for z in (-1, 1):
                pts += [
                    [x * (sx - c), y * (sy - c), z * sz],
                    [x * (sx - c), y * sy, z * (sz - c)],
                    [x * sx, y * (sy - c), z * (sz - c)],
                ]
    return convex_hull_mesh(np.array(pts))


def revolve(profile_rz: np.ndarray, sections: int = 24, angle_offset: float = 0.0) -> Mesh:
    """Surface of revolution about the z axis.

    ``profile_rz`` is a polyline of (radius, z) points in metres. If its first and last points
    lie on the axis (r == 0) the profile is an open curve closed by two poles (a solid such as a
    bottle or a cup with its cavity traced in the profile). Otherwise it is treated as a closed
    loop that never touches the axis (a ring such as a tape roll). Ring vertices sit at angles
    ``angle_offset + 2 pi k / sections`` about +z from +x.
    """
    prof = np.asarray(profile_rz, dtype=np.float64)
    ang = angle_offset + 2.0 * np.pi * np.arange(sections) / sections
    cs, sn = np.cos(ang), np.sin(ang)
    open_curve = prof[0, 0] == 0.0 and prof[-1, 0] == 0.0
    verts: list[np.ndarray] = []
    faces: list[list[int]] = []
    if open_curve:
        rings = prof[1:-1]
        if np.any(rings[:, 0] <= 0):
            raise ValueError("only the end points of an open profile may lie on the axis")
        verts.append(np.array([[0.0, 0.0, prof[0, 1]]]))
        for r, z in rings:
            verts.append(np.column_stack([r * cs, r * sn, np.full(sections, z)]))
        verts.append(np.array([[0.0, 0.0, prof[-1, 1]]]))
        n_rings = len(rings)
        first, last = 0, 1 + n_rings * sections

        def ring(i: int, k: int) -> int:
            return 1 + i * sections + (k % sections)

        for k in range(sections):
            faces.append([first, ring(0, k + 1), ring(0, k)])
            faces.append([last, ring(n_rings - 1, k), ring(n_rings - 1, k + 1)])
        for i in range(n_rings - 1):
            for k in range(sections):
                a, b = ring(i, k), ring(i, k + 1)
                c, d = ring(i + 1, k), ring(i + 1, k + 1)
                faces.append([a, b, d])
                faces.append([a, d, c])
    else:
        if np.any(prof[:, 0] <= 0):
            raise ValueError("a closed profile must stay off the axis (r > 0)")
        n_rings = len(prof)
        for r, z in prof:
            verts.append(np.column_stack([r * cs, r * sn, np.full(sections, z)]))

        def ring(i: int, k: int) -> int:
            return (i % n_rings) * sections + (k % sections)

        for i in range(n_rings):
            for k in range(sections):
                a, b = ring(i, k), ring(i, k + 1)
                c, d = ring(i + 1, k), ring(i + 1, k + 1)
                faces.append([a, b, d])
                faces.append([a, d, c])
    return orient_outward(np.concatenate(verts), np.array(faces, dtype=np.int64))


def _polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def triangulate_polygon(poly_xy: np.ndarray) -> np.ndarray:
    """Ear-clipping triangulation of a simple polygon (no holes); returns CCW index triples."""
    poly = np.asarray(poly_xy, dtype=np.float64)
    idx = list(range(len(poly)))
    if _polygon_area(poly) < 0:
        idx.reverse()
    tris: list[list[int]] = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    guard = 0
    while len(idx) > 3:
        guard += 1
        if guard > 10 * len(poly) ** 2:
            raise ValueError("polygon is not simple; ear clipping failed")
        n = len(idx)
        for j in range(n):
            i0, i1, i2 = idx[j - 1], idx[j], idx[(j + 1) % n]
            a, b, c = poly[i0], poly[i1], poly[i2]
            if cross(a, b, c) <= 1e-15:
                continue  # reflex or degenerate corner
            inside = False
            for k in idx:
                if k in (i0, i1, i2):
                    continue
                p = poly[k]
                if cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0:
                    inside = True
                    break
            if not inside:
                tris.append([i0, i1, i2])
                idx.pop(j)
                break
        else:
            raise ValueError("polygon is not simple; no ear found")
    tris.append(idx)
    return np.array(tris, dtype=np.int64)


def extrude(poly_xy: np.ndarray, height: float) -> Mesh:
    """Prism of a simple polygon (x, y in m) extruded from z = 0 to z = ``height`` (m)."""
    poly = np.asarray(poly_xy, dtype=np.float64)
    if _polygon_area(poly) < 0:
        poly = poly[::-1]
    n = len(poly)
    tris = triangulate_polygon(poly)
    bottom = np.column_stack([poly, np.zeros(n)])
    top = np.column_stack([poly, np.full(n, float(height))])
    verts = np.concatenate([bottom, top])
    faces = [tris[:, ::-1], tris + n]
    side = []
    for i in range(n):
        j = (i + 1) % n
        side += [[i, j, n + j], [i, n + j, n + i]]
    faces.append(np.array(side, dtype=np.int64))
    return orient_outward(verts, np.concatenate(faces))


def sweep(
    path: np.ndarray,
    section_uv: np.ndarray,
    binormal: tuple[float, float, float],
    scales: np.ndarray | None = None,
) -> Mesh:
    """Tube of a convex cross-section swept along a planar path, capped at both ends.

    ``path`` is P x 3 (m); ``section_uv`` is a convex polygon (m, counter-clockwise) whose u axis
    is the in-plane normal and v axis is ``binormal`` (the unit normal of the path's plane).
    ``scales`` (P,) scales the section along the path (tapering ends).
    """
    path = np.asarray(path, dtype=np.float64)
    sec = np.asarray(section_uv, dtype=np.float64)
    b = np.asarray(binormal, dtype=np.float64)
    b = b / np.linalg.norm(b)
    scales = np.ones(len(path)) if scales is None else np.asarray(scales, dtype=np.float64)
    tang = np.gradient(path, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    normal = np.cross(b, tang)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    m = len(sec)
    rings = [
        p + s * (sec[:, :1] * nrm + sec[:, 1:] * b) for p, s, nrm in zip(path, scales, normal)
    ]
    verts = np.concatenate(rings + [path[:1], path[-1:]])
    P = len(path)
    start, end = P * m, P * m + 1
    faces = []
    for i in range(P - 1):
        for k in range(m):
            a, c = i * m + k, i * m + (k + 1) % m
            d, e = (i + 1) * m + k, (i + 1) * m + (k + 1) % m
            faces += [[a, c, e], [a, e, d]]
    for k in range(m):
        faces.append([start, (k + 1) % m, k])
        faces.append([end, (P - 1) * m + k, (P - 1) * m + (k + 1) % m])
    return orient_outward(verts, np.array(faces, dtype=np.int64))


def icosphere(subdivisions: int = 3) -> Mesh:
    """Unit icosphere (radius 1 m) with outward winding."""
    t = (1.0 + 5.0**0.5) / 2.0
    v = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
        dtype=np.float64,
    )
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
        dtype=np.int64,
    )
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mids = v[uniq].mean(axis=1)
        mids /= np.linalg.norm(mids, axis=1, keepdims=True)
        m = inv.reshape(-1).reshape(3, -1).T + len(v)  # midpoint index of edges (01, 12, 20) per face
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        f = np.concatenate(
            [np.column_stack(x) for x in ([a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca])]
        )
        v = np.concatenate([v, mids])
    return orient_outward(v, f)


def radial_blob(radius_fn, center: tuple[float, float, float] = (0, 0, 0), subdivisions: int = 3) -> Mesh:
    """Star-shaped solid: the unit sphere's directions d mapped to ``center + radius_fn(d) d``.

    ``radius_fn`` takes D x 3 unit directions and returns D radii (m). Any star-shaped solid
    (every ray from ``center`` leaves it exactly once) comes out closed and non-intersecting.
    """
    v, f = icosphere(subdivisions)
    r = np.asarray(radius_fn(v), dtype=np.float64)
    return orient_outward(np.asarray(center, dtype=np.float64) + v * r[:, None], f)


def ray_exit_ellipsoid(dirs: np.ndarray, origin: np.ndarray, center: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Distance (m) from ``origin`` along unit ``dirs`` to where each ray leaves an ellipsoid.

    ``origin`` must lie inside the ellipsoid (semi-axes ``radii`` m, axis-aligned, at ``center``).
    """
    o = (np.asarray(origin, dtype=np.float64) - center) / radii
    d = dirs / radii
    a = np.einsum("ij,ij->i", d, d)
    b = 2.0 * d @ o
    c = float(o @ o) - 1.0
    return (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)


def superellipsoid_radius(dirs: np.ndarray, radii: tuple[float, float, float], power: float) -> np.ndarray:
    """Radius (m) along unit ``dirs`` of |x/a|^p + |y/b|^p + |z/c|^p = 1 (rounded box for p > 2)."""
    q = np.abs(dirs / np.asarray(radii, dtype=np.float64)) ** power
    return q.sum(axis=1) ** (-1.0 / power)


def circle(radius: float, n: int, phase: float = 0.0) -> np.ndarray:
    """Regular n-gon (m) of circumradius ``radius``, counter-clockwise, first vertex at ``phase`` rad."""
    a = phase + 2 * np.pi * np.arange(n) / n
    return radius * np.column_stack([np.cos(a), np.sin(a)])


def ellipse(ru: float, rv: float, n: int) -> np.ndarray:
    """Ellipse polygon (m) with semi-axes ``ru`` (u) and ``rv`` (v), counter-clockwise."""
    a = 2 * np.pi * np.arange(n) / n
    return np.column_stack([ru * np.cos(a), rv * np.sin(a)])


# ----------------------------------------------------------------------------- resting pose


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


def hull_facets(
    vertices: np.ndarray, tol: float = 5e-5, angle_tol: float = 1.5e-3
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Planar facets of the convex hull: (outward unit normal, indices of the facet's vertices).

    Hull triangles within ``angle_tol`` rad and ``tol`` m of one plane form one facet, so
    micrometre noise in decomposed parts does not split a flat bottom. Sorted from the most
    downward-facing (normal closest to -z) up.
    """
    hull = ConvexHull(vertices)
    eq = hull.equations
    order = np.argsort(eq[:, 2], kind="stable")
    cos_tol = np.cos(angle_tol)
    reps = np.empty((len(eq), 4))
    members: list[list[int]] = []
    for i in order:
        e = eq[i]
        k = len(members)
        if k:
            hit = np.flatnonzero((reps[:k, :3] @ e[:3] > cos_tol) & (np.abs(reps[:k, 3] - e[3]) < tol))
            if len(hit):
                members[int(hit[0])].append(int(i))
                continue
        reps[k] = e
        members.append([int(i)])
    return [
        (reps[k, :3] / np.linalg.norm(reps[k, :3]), np.unique(hull.simplices[m]))
        for k, m in enumerate(members)
    ]


def facet_margin(points: np.ndarray, normal: np.ndarray, com: np.ndarray) -> float:
    """How far (m) ``com`` projects inside the convex polygon ``points`` lying in a plane of
    unit ``normal`` (negative: outside, the body topples off that facet)."""
    a = np.cross(normal, [1.0, 0.0, 0.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(normal, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    basis = np.stack([a, np.cross(normal, a)], axis=1)
    return _support_margin(points @ basis, com @ basis)


def rest_facets(vertices: np.ndarray, com: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Every hull facet as (outward unit normal, stability margin in m), most downward first."""
    return [(n, facet_margin(vertices[idx], n, com)) for n, idx in hull_facets(vertices)]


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
    down = np.array([0.0, 0.0, -1.0])
    for n, idx in hull_facets(vertices):
        m = facet_margin(vertices[idx], n, com)
        if m >= min_margin:
            return rotation_between(n, down), m
    raise ValueError("no stable resting facet")


# ----------------------------------------------------------------------------- composite helpers


def cylinder(radius: float, height: float, sections: int = 16, angle_offset: float = 0.0) -> Mesh:
    """Solid cylinder about z from z = 0 to z = ``height`` (m)."""
    prof = np.array([(0.0, 0.0), (radius, 0.0), (radius, height), (0.0, height)])
    return revolve(prof, sections, angle_offset)


def extrude_xz(poly_xz: np.ndarray, depth_y: float) -> Mesh:
    """Prism of a polygon drawn in the x-z plane (m), extruded along y over +-depth_y/2."""
    v, f = extrude(poly_xz, depth_y)
    v = np.column_stack([v[:, 0], v[:, 2] - 0.5 * depth_y, v[:, 1]])  # reflection: re-orient
    return orient_outward(v, f[:, ::-1])


def scale(mesh: Mesh, factors: tuple[float, float, float]) -> Mesh:
    """Scale vertices per axis by positive ``factors`` (winding is unchanged)."""
    v, f = mesh
    return v * np.asarray(factors, dtype=np.float64), f


def arc_path(center: tuple[float, float], radii: tuple[float, float], a0: float, a1: float, n: int) -> np.ndarray:
    """n points (m) on an elliptical arc in the (first, second) coordinates from a0 to a1 rad."""
    a = np.linspace(a0, a1, n)
    return np.column_stack([center[0] + radii[0] * np.cos(a), center[1] + radii[1] * np.sin(a)])


# ----------------------------------------------------------------------------- the built-in catalogue


@dataclass(frozen=True)
class Body:
    """One closed, non-self-intersecting component of a built-in object (design frame, m).

    ``convex`` bodies become one convex hull; others go through CoACD with at most
    ``max_parts`` parts. Bodies of one object may touch or overlap by at most about a millimetre
    (a mug's handle ends sit 1-2 mm inside the wall); the object's volume is their sum.
    """

    vertices: np.ndarray
    faces: np.ndarray
    convex: bool
    max_parts: int = 1


@dataclass(frozen=True)
class ObjectSpec:
    """Design of one built-in object: geometry builder plus physical constants.

    ``density_kg_m3`` is an effective density: closed bottles, cans and boxes are modelled as
    solids, so their density is (contents + shell) mass over enclosed volume. Cups, bowls and the
    plate keep their cavity in the mesh and use the real material density.
    """

    name: str
    category: str
    density_kg_m3: float
    friction: float
    rgba: tuple[float, float, float, float]
    build: Callable[[], list[Body]]
    coacd_threshold: float = 0.05


def _convex(mesh: Mesh) -> Body:
    return Body(mesh[0], mesh[1], convex=True)


def _concave(mesh: Mesh, max_parts: int) -> Body:
    return Body(mesh[0], mesh[1], convex=False, max_parts=max_parts)


def _revolved(profile: list[tuple[float, float]], sections: int = 20, offset: float = 0.0) -> Mesh:
    return revolve(np.array(profile, dtype=np.float64), sections, offset)


# --- boxes


def _milk_carton() -> list[Body]:
    # gable-top 1 l carton, side profile in x-z, 66 x 66 mm footprint, fin on the ridge
    w, h, apex, fin_w, fin_h = 0.066, 0.160, 0.185, 0.006, 0.012
    slope = (apex - h) / (0.5 * w)
    fz = apex - slope * 0.5 * fin_w  # roof height where the fin starts
    prof = np.array([
        (-w / 2, 0.0), (w / 2, 0.0), (w / 2, h), (fin_w / 2, fz), (fin_w / 2, apex + fin_h),
        (-fin_w / 2, apex + fin_h), (-fin_w / 2, fz), (-w / 2, h),
    ])
    return [_concave(extrude_xz(prof, w), 3)]


def _cereal_box() -> list[Body]:
    return [_convex(box((0.14, 0.05, 0.20)))]


def _juice_box() -> list[Body]:
    return [_convex(chamfered_box((0.063, 0.040, 0.105), 0.003))]


def _cube_40() -> list[Body]:
    return [_convex(chamfered_box((0.04, 0.04, 0.04), 0.002))]


def _cube_60() -> list[Body]:
    return [_convex(chamfered_box((0.06, 0.06, 0.06), 0.003))]


def _tea_box() -> list[Body]:
    return [_convex(chamfered_box((0.125, 0.065, 0.07), 0.002))]


def _matchbox() -> list[Body]:
    return [_convex(box((0.06, 0.04, 0.02)))]


# --- bottles


def _water_bottle() -> list[Body]:
    prof = [(0, 0), (0.029, 0), (0.0325, 0.004), (0.0325, 0.145), (0.029, 0.160), (0.020, 0.175),
            (0.0135, 0.182), (0.0135, 0.192), (0.0155, 0.192), (0.0155, 0.212), (0, 0.212)]
    return [_concave(_revolved(prof), 5)]


def _spray_bottle() -> list[Body]:
    prof = [(0, 0), (0.027, 0), (0.030, 0.004), (0.030, 0.140), (0.024, 0.152), (0.012, 0.158),
            (0.012, 0.175), (0, 0.175)]
    body = _revolved(prof)
    head = transform(box((0.065, 0.028, 0.030)), t=(0.0125, 0.0, 0.190))  # z 0.175..0.205
    trigger = transform(box((0.010, 0.016, 0.020)), t=(0.035, 0.0, 0.165))  # hangs below nozzle
    return [_concave(body, 4), _convex(head), _convex(trigger)]


def _ketchup_bottle() -> list[Body]:
    prof = [(0, 0), (0.030, 0), (0.035, 0.010), (0.035, 0.130), (0.030, 0.150), (0.018, 0.160),
            (0.018, 0.190), (0, 0.190)]
    return [_concave(scale(_revolved(prof), (1.0, 0.7, 1.0)), 4)]


def _shampoo_bottle() -> list[Body]:
    prof = [(0, 0), (0.030, 0), (0.0325, 0.006), (0.0325, 0.150), (0.028, 0.158), (0.012, 0.162),
            (0.012, 0.165), (0.016, 0.165), (0.016, 0.185), (0, 0.185)]
    return [_concave(scale(_revolved(prof), (1.0, 0.55, 1.0)), 4)]


def _pill_bottle() -> list[Body]:
    prof = [(0, 0), (0.019, 0), (0.020, 0.002), (0.020, 0.060), (0.0215, 0.060), (0.0215, 0.078),
            (0, 0.078)]
    return [_concave(_revolved(prof), 3)]


def _beer_bottle() -> list[Body]:
    prof = [(0, 0), (0.027, 0), (0.030, 0.004), (0.030, 0.135), (0.027, 0.155), (0.016, 0.175),
            (0.0125, 0.195), (0.0125, 0.222), (0.0140, 0.222), (0.0140, 0.230), (0, 0.230)]
    return [_concave(_revolved(prof), 5)]


# --- cans (convex: 4 rings x 16 sections = 64 hull vertices)


def _can(r: float, h: float, bevel_r: float, bevel_h: float, top_r: float, top_h: float) -> list[Body]:
    prof = [(0, 0), (r - bevel_r, 0), (r, bevel_h), (r, h - top_h), (top_r, h), (0, h)]
    return [_convex(_revolved(prof, 16))]


def _soda_can() -> list[Body]:
    return _can(0.033, 0.122, 0.008, 0.010, 0.027, 0.014)


def _tall_can() -> list[Body]:
    return _can(0.0265, 0.134, 0.0055, 0.008, 0.0225, 0.009)


def _food_can() -> list[Body]:
    return _can(0.034, 0.110, 0.003, 0.004, 0.031, 0.004)


def _tuna_can() -> list[Body]:
    return _can(0.034, 0.035, 0.002, 0.003, 0.032, 0.003)


def _spray_can() -> list[Body]:
    prof = [(0, 0), (0.023, 0), (0.026, 0.005), (0.026, 0.160), (0.020, 0.172), (0.011, 0.178),
            (0.011, 0.186), (0.007, 0.186), (0.007, 0.196), (0, 0.196)]
    return [_concave(_revolved(prof), 4)]


# --- cups (cavity kept in the mesh)


def _cup_handle(x_wall: float, z_top: float, z_bot: float, reach: float, half_t: float, half_w: float) -> Mesh:
    """D-shaped handle in the x-z plane: ends at x = ``x_wall`` inside the cup wall (m)."""
    zc, rz = 0.5 * (z_top + z_bot), 0.5 * (z_top - z_bot)
    arc = arc_path((x_wall + 0.002, zc), (reach, rz), 0.5 * np.pi, -0.5 * np.pi, 15)
    pts2 = np.concatenate([[(x_wall, z_top)], arc, [(x_wall, z_bot)]])
    path = np.column_stack([pts2[:, 0], np.zeros(len(pts2)), pts2[:, 1]])
    # path runs clockwise in the x-z plane seen from -y; binormal -y keeps the section upright
    return sweep(path, ellipse(half_t, half_w, 10), binormal=(0.0, -1.0, 0.0))


def _mug() -> list[Body]:
    prof = [(0, 0), (0.032, 0), (0.034, 0.002), (0.034, 0.090), (0.030, 0.090), (0.030, 0.007),
            (0, 0.007)]
    handle = _cup_handle(0.0320, 0.075, 0.022, 0.022, 0.0045, 0.006)
    return [_concave(_revolved(prof, 24), 9), _concave(handle, 3)]


def _paper_cup() -> list[Body]:
    prof = [(0, 0), (0.0265, 0), (0.0350, 0.092), (0.0330, 0.092), (0.0246, 0.004), (0, 0.004)]
    return [_concave(_revolved(prof, 24), 12)]


def _espresso_cup() -> list[Body]:
    prof = [(0, 0), (0.025, 0), (0.030, 0.006), (0.030, 0.060), (0.026, 0.060), (0.026, 0.008),
            (0, 0.008)]
    handle = _cup_handle(0.0285, 0.050, 0.022, 0.015, 0.003, 0.0045)
    return [_concave(_revolved(prof, 24), 9), _concave(handle, 3)]


def _drinking_glass() -> list[Body]:
    prof = [(0, 0), (0.028, 0), (0.029, 0.002), (0.034, 0.110), (0.031, 0.110), (0.0265, 0.012),
            (0, 0.012)]
    return [_concave(_revolved(prof, 24), 12)]


# --- tools (long objects are designed along x, lying on a flat of their cross-section)


def _ballpoint_pen() -> list[Body]:
    R = 0.0155 / (2 * np.cos(np.pi / 6))  # hexagon, 15.5 mm across flats
    prof = [(0, 0), (0.0008, 0.0005), (R, 0.022), (R, 0.135), (0.007, 0.142), (0, 0.143)]
    return [_convex(transform(_revolved(prof, 6, np.pi / 6), R=rot_y(np.pi / 2)))]


def _screwdriver() -> list[Body]:
    prof = [(0, 0), (0.010, 0), (0.0135, 0.005), (0.0135, 0.085), (0.011, 0.092), (0.005, 0.097),
            (0.003, 0.100), (0.003, 0.175), (0.0012, 0.182), (0, 0.1825)]
    return [_concave(transform(_revolved(prof, 8, np.pi / 8), R=rot_y(np.pi / 2)), 4)]


def _pliers() -> list[Body]:
    outline = np.array([
        (0.085, 0.003), (0.085, -0.003), (0.050, -0.008), (0.030, -0.0125), (0.015, -0.011),
        (-0.085, -0.030), (-0.085, -0.018), (0.004, -0.0035), (0.004, 0.0035), (-0.085, 0.018),
        (-0.085, 0.030), (0.015, 0.011), (0.030, 0.0125), (0.050, 0.008),
    ])
    return [_concave(extrude(outline, 0.015), 6)]


def _wrench() -> list[Body]:
    c1, R1, c2, R2, hw, slot = 0.062, 0.017, -0.065, 0.0125, 0.007, 0.006
    a_slot = np.arcsin(slot / R1)
    a_h1 = np.arcsin(hw / R1)
    a_h2 = np.arcsin(hw / R2)
    top = arc_path((c1, 0.0), (R1, R1), a_slot, np.pi - a_h1, 12)
    box_end = arc_path((c2, 0.0), (R2, R2), a_h2, 2 * np.pi - a_h2, 16)
    bottom = arc_path((c1, 0.0), (R1, R1), np.pi + a_h1, 2 * np.pi - a_slot, 12)
    slot_pts = np.array([(c1 - 0.004, -slot), (c1 - 0.004, slot)])  # bottom of the jaw opening
    outline = np.concatenate([top, box_end, bottom, slot_pts])
    return [_concave(extrude(outline, 0.015), 6)]


def _hammer() -> list[Body]:
    head = transform(box((0.025, 0.070, 0.025)), t=(0.0975, 0.0, 0.0))  # x 0.085..0.11
    handle = transform(box((0.185, 0.024, 0.018)), t=(-0.0075, 0.0, 0.0))  # x -0.1..0.085
    return [_convex(head), _convex(handle)]


def _marker() -> list[Body]:
    prof = [(0, 0), (0.004, 0), (0.009, 0.010), (0.0095, 0.020), (0.0095, 0.130), (0.008, 0.135),
            (0, 0.135)]
    return [_convex(transform(_revolved(prof, 8, np.pi / 8), R=rot_y(np.pi / 2)))]


def _tape_measure() -> list[Body]:
    return [_convex(chamfered_box((0.065, 0.032, 0.065), 0.008))]


# --- toys


def _toy_duck() -> list[Body]:
    body_c, body_r = np.array([0.0, 0.0, 0.024]), np.array([0.040, 0.030, 0.024])
    head_c, head_r = np.array([0.022, 0.0, 0.058]), np.array([0.019, 0.019, 0.019])
    p = np.array([0.015, 0.0, 0.042])  # inside body and head: the union is star-shaped about p
    z_floor = 0.004
    beak_dir = np.array([1.0, 0.0, 0.35]) / np.linalg.norm([1.0, 0.0, 0.35])
    tail_dir = np.array([-1.0, 0.0, 0.25]) / np.linalg.norm([-1.0, 0.0, 0.25])

    def radius(d: np.ndarray) -> np.ndarray:
        r = np.maximum(ray_exit_ellipsoid(d, p, body_c, body_r), ray_exit_ellipsoid(d, p, head_c, head_r))
        with np.errstate(divide="ignore"):
            floor = np.where(d[:, 2] < 0, (p[2] - z_floor) / np.maximum(-d[:, 2], 1e-12), np.inf)
        r = np.minimum(r, floor)
        beak = 0.012 * np.exp(-((1 - d @ beak_dir) / 0.03))
        tail = 0.010 * np.exp(-((1 - d @ tail_dir) / 0.04))
        return r + beak + tail

    return [_concave(radial_blob(radius, tuple(p), 3), 4)]


def _banana() -> list[Body]:
    n, rc, half_angle, r = 25, 0.12, np.radians(36), 0.018
    t = np.linspace(0.0, 1.0, n)
    a = -half_angle + 2 * half_angle * t
    s = 0.22 + 0.78 * np.sin(np.pi * t) ** 0.6
    section = circle(r, 5, np.pi / 2)  # pentagon, vertex up: flat bottom edge
    z = s * r * np.cos(np.pi / 5)  # lift each section so its bottom edge is on z = 0
    path = np.column_stack([rc * np.sin(a), rc * np.cos(a), z])
    # section axes: u = b x tangent (in-plane), v = +z; bottoms stay coplanar
    return [_concave(sweep(path, section, binormal=(0.0, 0.0, 1.0), scales=s), 5)]


def _arch_block() -> list[Body]:
    arc = arc_path((0.0, 0.0), (0.02, 0.02), np.pi, 0.0, 13)
    prof = np.concatenate([[(-0.04, 0.0)], arc, [(0.04, 0.0), (0.04, 0.04), (-0.04, 0.04)]])
    return [_concave(extrude_xz(prof, 0.04), 6)]


def _toy_star() -> list[Body]:
    k = np.arange(10)
    rad = np.where(k % 2 == 0, 0.035, 0.015)
    ang = np.pi / 2 + k * np.pi / 5
    outline = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    return [_concave(extrude(outline, 0.025), 6)]


def _toy_brick() -> list[Body]:
    bodies = [_convex(transform(box((0.0638, 0.0318, 0.0192)), t=(0, 0, 0.0096)))]
    for x in (-0.024, -0.008, 0.008, 0.024):
        for y in (-0.008, 0.008):
            bodies.append(_convex(transform(cylinder(0.0047, 0.0045, 12), t=(x, y, 0.0192))))
    return bodies


def _toy_cylinder() -> list[Body]:
    return [_convex(cylinder(0.02, 0.06, 20))]


def _block_long() -> list[Body]:
    return [_convex(chamfered_box((0.12, 0.03, 0.03), 0.002))]


def _triangle_block() -> list[Body]:
    return [_convex(extrude_xz(np.array([(-0.03, 0.0), (0.03, 0.0), (0.0, 0.052)]), 0.03))]


def _toy_car() -> list[Body]:
    prof = np.array([(-0.05, 0.006), (0.05, 0.006), (0.05, 0.020), (0.022, 0.023), (0.012, 0.036),
                     (-0.025, 0.036), (-0.035, 0.024), (-0.05, 0.023)])
    bodies = [_concave(extrude_xz(prof, 0.035), 3)]
    wheel = transform(cylinder(0.009, 0.007, 12, np.radians(15)), R=rot_x(np.pi / 2))  # along -y
    for x in (-0.032, 0.032):
        bodies.append(_convex(transform(wheel, t=(x, 0.0245, 0.009))))  # y 0.0175..0.0245
        bodies.append(_convex(transform(wheel, t=(x, -0.0175, 0.009))))  # y -0.0245..-0.0175
    return bodies


# --- other


def _plate() -> list[Body]:
    # oval plate 160 x 70 mm, 20 mm tall at the rim (round design squeezed along y)
    prof = [(0, 0), (0.050, 0), (0.080, 0.018), (0.080, 0.020), (0.076, 0.020), (0.049, 0.0045),
            (0, 0.0045)]
    return [_concave(scale(_revolved(prof, 28), (1.0, 0.4375, 1.0)), 12)]


def _tape_roll() -> list[Body]:
    prof = [(0.019, 0.0), (0.033, 0.0), (0.033, 0.025), (0.019, 0.025)]
    return [_concave(_revolved(prof, 20), 10)]


def _bowl() -> list[Body]:
    prof = [(0, 0), (0.022, 0), (0.022, 0.004), (0.031, 0.016), (0.035, 0.040), (0.032, 0.040),
            (0.028, 0.018), (0.019, 0.008), (0, 0.008)]
    return [_concave(_revolved(prof, 24), 12)]


def _l_bracket() -> list[Body]:
    prof = np.array([(0, 0), (0.08, 0), (0.08, 0.005), (0.005, 0.005), (0.005, 0.05), (0, 0.05)])
    return [_concave(extrude_xz(prof, 0.03), 3)]


def u_bracket_mesh() -> Mesh:
    """Open-top steel channel, 50 x 40 x 30 mm, 4 mm walls (also a small CoACD test mesh)."""
    prof = np.array([(0, 0), (0.05, 0), (0.05, 0.03), (0.046, 0.03), (0.046, 0.004),
                     (0.004, 0.004), (0.004, 0.03), (0, 0.03)])
    return extrude_xz(prof, 0.04)


def _u_bracket() -> list[Body]:
    return [_concave(u_bracket_mesh(), 4)]


def _apple() -> list[Body]:
    prof = [(0, 0), (0.012, 0), (0.028, 0.010), (0.035, 0.032), (0.031, 0.055), (0.015, 0.066),
            (0, 0.067)]
    return [_convex(_revolved(prof, 12))]


def _pear() -> list[Body]:
    prof = [(0, 0), (0.012, 0), (0.026, 0.008), (0.032, 0.026), (0.028, 0.045), (0.019, 0.060),
            (0.016, 0.075), (0.012, 0.088), (0, 0.092)]
    return [_concave(_revolved(prof, 16), 3)]


def _soap_bar() -> list[Body]:
    def radius(d: np.ndarray) -> np.ndarray:
        r = superellipsoid_radius(d, (0.045, 0.028, 0.02), 3.0)
        with np.errstate(divide="ignore"):
            cap = 0.013 / np.maximum(np.abs(d[:, 2]), 1e-12)
        return np.minimum(r, cap)

    # the radially mapped tessellation dents slightly at the slab creases: keep its hull
    return [_convex(convex_hull_mesh(radial_blob(radius, (0, 0, 0), 2)[0]))]


def _rgb(r: int, g: int, b: int, a: float = 1.0) -> tuple[float, float, float, float]:
    return (round(r / 255, 3), round(g / 255, 3), round(b / 255, 3), a)


BUILTIN_SPECS: tuple[ObjectSpec, ...] = (
    # box
    ObjectSpec("milk_carton", "box", 600.0, 0.6, _rgb(235, 235, 225), _milk_carton),
    ObjectSpec("cereal_box", "box", 150.0, 0.6, _rgb(220, 160, 40), _cereal_box),
    ObjectSpec("juice_box", "box", 950.0, 0.6, _rgb(250, 140, 30), _juice_box),
    ObjectSpec("cube_40mm", "box", 600.0, 0.7, _rgb(200, 50, 50), _cube_40),
    ObjectSpec("cube_60mm", "box", 400.0, 0.7, _rgb(50, 110, 200), _cube_60),
    ObjectSpec("tea_box", "box", 200.0, 0.6, _rgb(40, 130, 80), _tea_box),
    ObjectSpec("matchbox", "box", 500.0, 0.6, _rgb(200, 60, 40), _matchbox),
    # bottle
    ObjectSpec("water_bottle", "bottle", 700.0, 0.5, _rgb(150, 200, 240, 0.8), _water_bottle),
    ObjectSpec("spray_bottle", "bottle", 600.0, 0.6, _rgb(90, 180, 220), _spray_bottle),
    ObjectSpec("ketchup_bottle", "bottle", 600.0, 0.6, _rgb(190, 30, 30), _ketchup_bottle),
    ObjectSpec("shampoo_bottle", "bottle", 650.0, 0.5, _rgb(240, 200, 220), _shampoo_bottle),
    ObjectSpec("pill_bottle", "bottle", 350.0, 0.6, _rgb(230, 140, 40), _pill_bottle),
    ObjectSpec("beer_bottle", "bottle", 1000.0, 0.5, _rgb(110, 70, 20), _beer_bottle),
    # can
    ObjectSpec("soda_can", "can", 850.0, 0.5, _rgb(200, 20, 30), _soda_can),
    ObjectSpec("tall_can", "can", 850.0, 0.5, _rgb(30, 60, 160), _tall_can),
    ObjectSpec("food_can", "can", 1000.0, 0.5, _rgb(190, 190, 195), _food_can),
    ObjectSpec("tuna_can", "can", 1100.0, 0.5, _rgb(60, 120, 180), _tuna_can),
    ObjectSpec("spray_can", "can", 500.0, 0.5, _rgb(240, 240, 240), _spray_can),
    # cup
    ObjectSpec("mug", "cup", 2300.0, 0.6, _rgb(245, 245, 240), _mug, 0.03),
    ObjectSpec("paper_cup", "cup", 900.0, 0.6, _rgb(250, 250, 250), _paper_cup, 0.03),
    ObjectSpec("espresso_cup", "cup", 2300.0, 0.6, _rgb(60, 60, 70), _espresso_cup, 0.03),
    ObjectSpec("drinking_glass", "cup", 2500.0, 0.5, _rgb(200, 230, 240, 0.6), _drinking_glass, 0.03),
    # tool
    ObjectSpec("ballpoint_pen", "tool", 1000.0, 0.6, _rgb(30, 60, 200), _ballpoint_pen),
    ObjectSpec("screwdriver", "tool", 1400.0, 0.7, _rgb(220, 40, 40), _screwdriver),
    ObjectSpec("pliers", "tool", 4500.0, 0.7, _rgb(200, 30, 30), _pliers),
    ObjectSpec("wrench", "tool", 7800.0, 0.5, _rgb(170, 170, 180), _wrench),
    ObjectSpec("hammer", "tool", 1800.0, 0.6, _rgb(150, 100, 60), _hammer),
    ObjectSpec("marker", "tool", 800.0, 0.6, _rgb(20, 20, 20), _marker),
    ObjectSpec("tape_measure", "tool", 900.0, 0.7, _rgb(250, 200, 0), _tape_measure),
    # toy
    ObjectSpec("toy_duck", "toy", 300.0, 0.9, _rgb(250, 210, 0), _toy_duck),
    ObjectSpec("banana", "toy", 900.0, 0.7, _rgb(240, 210, 60), _banana),
    ObjectSpec("arch_block", "toy", 600.0, 0.7, _rgb(220, 180, 120), _arch_block),
    ObjectSpec("toy_star", "toy", 700.0, 0.8, _rgb(150, 60, 200), _toy_star),
    ObjectSpec("toy_brick", "toy", 600.0, 0.6, _rgb(230, 30, 30), _toy_brick),
    ObjectSpec("toy_cylinder", "toy", 600.0, 0.7, _rgb(40, 160, 70), _toy_cylinder),
    ObjectSpec("block_long", "toy", 600.0, 0.7, _rgb(210, 170, 110), _block_long),
    ObjectSpec("triangle_block", "toy", 600.0, 0.7, _rgb(40, 90, 200), _triangle_block),
    ObjectSpec("toy_car", "toy", 500.0, 0.8, _rgb(30, 150, 230), _toy_car),
    # other
    ObjectSpec("plate", "other", 2300.0, 0.55, _rgb(240, 240, 235), _plate, 0.03),
    ObjectSpec("tape_roll", "other", 1200.0, 0.8, _rgb(200, 180, 130), _tape_roll, 0.03),
    ObjectSpec("bowl", "other", 2300.0, 0.55, _rgb(230, 120, 60), _bowl, 0.03),
    ObjectSpec("l_bracket", "other", 7800.0, 0.5, _rgb(160, 160, 165), _l_bracket),
    ObjectSpec("u_bracket", "other", 7800.0, 0.5, _rgb(150, 150, 160), _u_bracket),
    ObjectSpec("apple", "other", 800.0, 0.7, _rgb(200, 30, 40), _apple),
    ObjectSpec("pear", "other", 900.0, 0.7, _rgb(180, 200, 60), _pear),
    ObjectSpec("soap_bar", "other", 1100.0, 0.5, _rgb(240, 230, 200), _soap_bar),
)
