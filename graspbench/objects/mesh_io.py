"""User meshes: read, repair and set down a mesh file, then turn it into an :class:`ObjectModel`.

:func:`load_object_set` turns a folder of OBJ/STL/PLY/GLB files into objects, by these rules:

- A closed manifold, or one that becomes one by re-winding faces and fan-filling holes whose
  boundary is a set of simple loops, is used as it is (separate closed bodies are summed); its
  volume, centre of mass and inertia come from the surface, and it is decomposed with CoACD
  unless it is convex within 3 % (:mod:`graspbench.objects.decomposition`). Closed bodies that overlap
  (their summed volume over 8 % more than the solid they fill together,
  :func:`graspbench.objects.enclosure.overlapping_bodies`)
  are self-intersecting and are treated as below.
- Any other surface (non-manifold edges, open boundaries that cannot be filled, not orientable)
  is measured on a voxel grid (100 voxels across, :func:`graspbench.objects.enclosure.enclosure`). If it walls off a volume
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
import os
import warnings
from pathlib import Path

import numpy as np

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
from graspbench.objects.broken_mesh import broken_parts, hull_mesh
from graspbench.objects.decomposition import CONVEX_TOL
from graspbench.objects.enclosure import overlapping_bodies
from graspbench.objects.mesh_progress import LARGE_MESH_BYTES, MeshProgress
from graspbench.objects.mesh_repair import read_mesh
from graspbench.objects.object_cache import cache_entry_path, load_cached, save_cached


# Smallest object MuJoCo simulates stably at the scene's 2 ms step (every body's mass and
# principal moments of inertia must stay far above mjMINVAL = 1e-15): a user mesh below any of
# these floors is rejected at load.
MIN_EXTENT_M = 0.002  # every side of the object's bounding box (m)


MIN_MASS_KG = 1e-6  # density x volume (kg)


MIN_INERTIA_KG_M2 = 1e-12  # smallest principal moment of inertia about the centre of mass (kg m^2)


def default_rgba(name: str) -> tuple[float, float, float, float]:
    palette = ((0.85, 0.33, 0.1), (0.0, 0.45, 0.74), (0.93, 0.69, 0.13), (0.49, 0.18, 0.56),
               (0.47, 0.67, 0.19), (0.3, 0.75, 0.93), (0.64, 0.08, 0.18), (0.6, 0.6, 0.6))
    r, g, b = palette[int(hashlib.sha256(name.encode()).hexdigest(), 16) % len(palette)]
    return (r, g, b, 1.0)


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

    progress = MeshProgress(path, 4, show=path.stat().st_size >= LARGE_MESH_BYTES)
    try:
        progress.step("reading")
        v, f, notes, defect = read_mesh(path, scale, up_axis, progress)
        extent = v.max(axis=0) - v.min(axis=0)
        if float(extent.max()) > 1.0:
            raise MeshError(
                f"{path}: {float(extent.max()):.3g} m across after scale={scale}; if the file is in "
                "millimetres pass scale=0.001"
            )
        kind = "not a closed manifold"
        if defect is None:
            overlap = overlapping_bodies(v, f)
            if overlap is not None:  # closed bodies inside one another: their volumes cannot be summed
                kind, defect = "self-intersecting", overlap
                notes = [n for n in notes if "separate bodies" not in n]
        if defect is not None:
            # the parts are the solid; mass, inertia and rest pose follow them
            progress.step(f"decomposing {len(f)} triangles")
            parts, how = broken_parts(path, v, f, defect, threshold, max_parts, progress,
                                       overlapping=kind == "self-intersecting")
            notes.append(f"{kind} ({defect}): {how}")
            hv, hf = hull_mesh(parts)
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
            parts = convex_parts(v, f, convex_tol=CONVEX_TOL, threshold=threshold, max_parts=max_parts, cache=True,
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
    entry_path = cache_entry_path(cache_dir(), path, scale, up_axis, coacd_threshold, max_parts)
    entry = load_cached(entry_path) if cache else None
    if entry is None:
        entry = _compute_object(path, scale, up_axis, coacd_threshold, max_parts)
        if cache:
            save_cached(entry_path, entry)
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


def mesh_files(folder: str | Path) -> list[Path]:
    """The mesh files of ``folder`` (by suffix, sorted); other files are ignored."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)


def broken_links(folder: str | Path) -> list[Path]:
    """The links of ``folder`` named as mesh files whose target does not exist (sorted): left out
    with a word, never silently."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.is_symlink() and not p.exists() and p.suffix.lower() in MESH_SUFFIXES)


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
    broken = broken_links(folder)
    if not files and not broken:
        raise MeshError(f"{folder}: no mesh files ({', '.join(MESH_SUFFIXES)})")
    bad: list[str] = [f"{p}: a link to {os.readlink(p)}, which does not exist" for p in broken]
    files = files + broken  # counted among the folder's mesh files in the messages
    stems: dict[str, Path] = {}
    todo: list[Path] = []
    for p in files:
        if p in broken:
            continue
        if p.stem in stems:
            bad.append(f"{p}: name {p.stem!r} is also used by {stems[p.stem]}")
        else:
            stems[p.stem] = p
            todo.append(p)
    root = cache_dir()
    uncached = [p for p in todo if p.stat().st_size > 0
                and not cache_entry_path(root, p, scale, up_axis, coacd_threshold, max_parts).is_file()]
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
