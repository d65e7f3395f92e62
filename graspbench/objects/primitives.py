"""Watertight triangle-mesh primitives and measures (numpy and scipy only, no trimesh).

All generators return ``(vertices, faces)``: ``vertices`` N x 3 float64 in metres, ``faces``
M x 3 int64 with outward (counter-clockwise seen from outside) winding. Every mesh is closed and
edge-manifold, so its volume follows from the divergence theorem (:func:`mesh_volume`).

Only numpy and scipy are used here, so the procedural catalogue (:mod:`graspbench.objects.catalogue`)
builds without optional trimesh extras (shapely, networkx, manifold3d).

Frames: a generator's own frame is documented per function; z is "up" for everything that is
meant to stand.
"""

from __future__ import annotations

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
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return False
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    n = int(e.max()) + 1
    _, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)  # one int64 key per edge
    if np.any(counts != 1):
        return False
    und = np.sort(e, axis=1)
    _, ucounts = np.unique(und[:, 0] * n + und[:, 1], return_counts=True)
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


# ----------------------------------------------------------------------------- primitives


def hull_volume(points: np.ndarray) -> float:
    """Volume (m^3) of the convex hull of ``points`` (m)."""
    return float(ConvexHull(points).volume)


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


