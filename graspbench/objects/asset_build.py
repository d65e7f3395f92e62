"""Building the committed built-in assets from the procedural catalogue.

``graspbench build-assets`` runs :func:`build_assets`: every
:class:`~graspbench.objects.catalogue.ObjectSpec` is built, set down on its stable facet, decomposed
(convex bodies become one hull, the others go through CoACD) and written to ``assets/objects/``
as ``index.json`` plus one ``<name>.json`` of convex parts per object, vertex coordinates stored
as integer micrometres (:mod:`graspbench.objects.asset_folder`). The build is deterministic; loading the
library only reads the files.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from graspbench.objects.asset_folder import build_each, quantise, write_index, write_parts_file
from graspbench.objects.catalogue import BUILTIN_SPECS, Body, ObjectSpec
from graspbench.objects.decomposition import COACD_PARAMS, hull_vertices, decompose
from graspbench.objects.model import (
    ASSET_FORMAT,
    ASSETS_DIR,
    CATEGORIES,
    MAX_PART_VERTICES,
    MAX_PARTS,
    UNIT_M,
)
from graspbench.objects.primitives import hull_volume, is_closed_manifold, mesh_centroid, mesh_volume
from graspbench.objects.rest_pose import rest_rotation, support_margin


def _build_builtin(name: str, cache: bool = True) -> tuple[dict, list[np.ndarray]]:
    """Build one catalogue object: (index entry, quantised parts in micrometres)."""
    spec = next(s for s in BUILTIN_SPECS if s.name == name)
    return build_bodies(spec, spec.build(), cache=cache)


def build_bodies(spec: ObjectSpec, bodies: list[Body], cache: bool = True) -> tuple[dict, list[np.ndarray]]:
    """Set ``bodies`` (design frame, m) down on their stable facet, decompose and check them.

    Convex bodies become one hull each, the others go through CoACD (cached); ``spec`` gives
    the name, category and physical constants (``spec.build`` is not called). Returns the index
    entry and the parts as integer micrometres; raises RuntimeError naming the object when it
    breaks the library's sizing rules. Shared by the catalogue and :mod:`graspbench.objects.procedural`.
    """
    name = spec.name
    vols, coms = [], []
    for i, b in enumerate(bodies):
        if not is_closed_manifold(b.faces):
            raise RuntimeError(f"{name}: body {i} is not a closed manifold")
        vols.append(mesh_volume(b.vertices, b.faces))
        coms.append(mesh_centroid(b.vertices, b.faces))
        if vols[-1] <= 0:
            raise RuntimeError(f"{name}: body {i} has non-positive volume")
    volume = float(sum(vols))
    com = np.sum([v * c for v, c in zip(vols, coms)], axis=0) / volume
    all_v = np.concatenate([b.vertices for b in bodies])
    R, _ = rest_rotation(all_v, com)
    rotated = [b.vertices @ R.T for b in bodies]
    all_v = np.concatenate(rotated)
    shift = 0.5 * (all_v.min(axis=0) + all_v.max(axis=0))
    com = R @ com - shift
    parts: list[np.ndarray] = []
    for b, v in zip(bodies, rotated):
        v = v - shift
        if b.convex:
            vol = mesh_volume(v, b.faces)
            if hull_volume(v) > 1.005 * vol:
                raise RuntimeError(f"{name}: a body marked convex is not ({hull_volume(v) / vol:.3f})")
            parts.append(hull_vertices(v))
        else:
            parts.extend(
                decompose(v, b.faces, threshold=spec.coacd_threshold, max_convex_hull=b.max_parts, cache=cache)
            )
    # CoACD's hulls approximate flat bottoms: settle the parts on their own nearest stable facet
    R2, _ = rest_rotation(np.concatenate(parts), com, min_margin=0.001)
    tilt = float(np.degrees(np.arccos(np.clip((np.trace(R2) - 1) / 2, -1, 1))))
    if tilt > 5.0:
        raise RuntimeError(f"{name}: collision parts rest {tilt:.1f} deg away from the mesh's pose")
    parts = [p @ R2.T for p in parts]
    com = R2 @ com
    q, ctr = quantise(parts)
    com = com - ctr * UNIT_M  # the parts were re-centred on their own box
    allq = np.concatenate(q)
    size = (allq.max(axis=0) - allq.min(axis=0)) * UNIT_M
    float_parts = [p * UNIT_M for p in q]
    entry = {
        "name": spec.name,
        "category": spec.category,
        "mass_kg": round(spec.density_kg_m3 * volume, 5),
        "friction": spec.friction,
        "rgba": list(spec.rgba),
        "size_m": [round(float(s), 6) for s in size],
        "volume_m3": float(f"{volume:.6g}"),
        "density_kg_m3": spec.density_kg_m3,
        "n_parts": len(q),
        "n_vertices": int(sum(len(p) for p in q)),
        "parts_volume_m3": float(f"{sum(hull_volume(p) for p in float_parts):.6g}"),
        "com_m": [round(float(c), 6) for c in com],
        "rest_margin_m": round(support_margin(float_parts, com), 5),
        "settle_deg": round(tilt, 3),
        "file": f"{spec.name}.json",
    }
    _check_entry(entry, q)
    return entry, q


def _build_or_report(name: str, cache: bool) -> tuple[dict | None, list[np.ndarray] | None, str]:
    """:func:`_build_builtin` for a worker process: failures come back as a message."""
    try:
        entry, q = _build_builtin(name, cache)
        return entry, q, ""
    except Exception as exc:
        msg = str(exc)
        return None, None, msg if msg.startswith(f"{name}:") else f"{name}: {type(exc).__name__}: {msg}"


def _check_entry(e: dict, q: list[np.ndarray]) -> None:
    """Fail the build loudly when an object breaks the library's sizing rules."""
    n, sx, sy, sz = e["name"], *e["size_m"]
    problems = []
    if e["category"] not in CATEGORIES:
        problems.append(f"category {e['category']!r}")
    if min(sx, sy) > 0.0705:
        problems.append(f"narrower horizontal side {min(sx, sy):.4f} m > 0.07 m")
    if sz < 0.015:
        problems.append(f"height {sz:.4f} m < 0.015 m")
    if not 0.03 <= max(sx, sy, sz) <= 0.25:
        problems.append(f"largest extent {max(sx, sy, sz):.3f} m outside 0.03-0.25 m")
    if not 0.02 <= e["mass_kg"] <= 1.0:
        problems.append(f"mass {e['mass_kg']} kg outside 0.02-1.0 kg")
    if not 0.5 <= e["friction"] <= 1.0:
        problems.append(f"friction {e['friction']} outside 0.5-1.0")
    if len(q) > MAX_PARTS or any(len(p) > MAX_PART_VERTICES for p in q):
        problems.append(f"{len(q)} parts, max {max(len(p) for p in q)} vertices")
    if e["rest_margin_m"] < 0.001:
        problems.append(f"rest margin {e['rest_margin_m']} m: would topple")
    if problems:
        raise RuntimeError(f"{n}: " + "; ".join(problems))


def build_assets(
    out_dir: str | Path | None = None, *, cache: bool = True, jobs: int | None = None, verbose: bool = True
) -> list[dict]:
    """Regenerate the committed built-in assets from the catalogue (deterministic).

    Writes ``<out_dir>/index.json`` and one ``<name>.json`` per object (default
    ``assets/objects``), deleting stale object files there. Returns the index entries.
    """
    out = Path(out_dir) if out_dir is not None else ASSETS_DIR
    out.mkdir(parents=True, exist_ok=True)
    names = [s.name for s in BUILTIN_SPECS]
    if len(set(names)) != len(names):
        raise RuntimeError("duplicate names in the catalogue")
    t0 = time.perf_counter()
    # minutes of CoACD without a cache: a bar over the objects as they finish
    results = build_each(_build_or_report, names, [cache] * len(names), jobs=jobs, desc="build-assets",
                         unit="object", show=verbose, leave=False)
    failures = [msg for _, _, msg in results if msg]
    if failures:
        raise RuntimeError("build-assets failed (nothing written):\n  " + "\n  ".join(failures))
    entries = []
    for entry, q, _ in results:
        write_parts_file(out / entry["file"], entry["name"], q)
        entries.append(entry)
        if verbose:
            print(
                f"{entry['name']:>16s} {entry['category']:>6s} size {entry['size_m']} m "
                f"mass {entry['mass_kg']:.3f} kg parts {entry['n_parts']}"
            )
    index = {
        "format": ASSET_FORMAT,
        "generator": "graspbench build-assets",
        "coacd": COACD_PARAMS,
        "objects": entries,
    }
    write_index(out, index)
    if verbose:
        print(f"{len(entries)} objects written to {out} in {time.perf_counter() - t0:.1f} s")
    return entries

