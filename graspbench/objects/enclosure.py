"""What a surface that is not a closed manifold walls off, measured on a voxel grid, and
whether closed bodies overlap (self-intersection).
"""

from __future__ import annotations


import numpy as np

from graspbench.objects.mesh_repair import components


def surface_voxels(v: np.ndarray, f: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray, float]:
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


def enclosure(v: np.ndarray, f: np.ndarray, label: np.ndarray, resolution: int = 100) -> tuple[float, float]:
    """How much a surface that is not a closed manifold encloses, orientation-free.

    Returns (enclosed, covered): ``enclosed`` is the volume (m^3) of the voxels (``resolution``
    across) the surface walls off from the outside, not counting the surface's own voxels, after
    closing gaps under two voxels; ``covered`` is the fraction of the boundary of each connected
    body's convex hull that lies on the surface (area-weighted over the bodies): near 1 for a
    scan with holes, low for fins and sheets.
    """
    from scipy import ndimage
    from scipy.spatial import ConvexHull, QhullError

    surface, origin, h = surface_voxels(v, f, resolution)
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


def overlapping_bodies(v: np.ndarray, f: np.ndarray, resolution: int = 100) -> str | None:
    """Whether the closed bodies of an outward-wound mesh overlap, in words (None: they do not).

    Their summed volume is compared with the volume of the solid they fill together on a voxel
    grid (``resolution`` across, the surface voxels counted half), which is within about 4 % of
    the truth; a sum more than 8 % larger means bodies inside one another.
    """
    from scipy import ndimage

    from graspbench.objects.primitives import mesh_volume

    label = components(len(v), f)
    n = int(label.max()) + 1
    if n < 2:
        return None
    surface, _, h = surface_voxels(v, f, resolution)
    filled = float(ndimage.binary_fill_holes(surface).sum() - 0.5 * surface.sum()) * h**3
    summed = mesh_volume(v, f)
    if summed <= 1.08 * filled:
        return None
    return f"{n} closed bodies overlap by about {1 - filled / summed:.0%} of their summed volume"
