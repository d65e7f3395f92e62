"""Convex parts of a surface that is not a closed manifold: decomposed from CoACD's manifold
remesh where it walls off a volume, else each connected body's convex hull.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from graspbench.objects.model import (
    MeshError,
)
from graspbench.objects.enclosure import enclosure
from graspbench.objects.mesh_repair import components


def hull_mesh(parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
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


def broken_parts(path: Path, v: np.ndarray, f: np.ndarray, defect: str, threshold: float, max_parts: int,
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
    label = components(len(v), f)
    n_bodies = int(label.max()) + 1
    enclosed, covered = enclosure(v, f, label)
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
