"""The disk cache of loaded mesh objects: keyed by the file's bytes and every loading and
decomposition parameter, written atomically, a bad entry computed again.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from graspbench._io import atomic_write
from graspbench.objects.decomposition import CONVEX_TOL


OBJECT_CACHE_VERSION = "graspbench-object-v4"  # bump whenever what a file loads to changes


def object_key(path: Path, scale: float, up_axis: str, threshold: float, max_parts: int) -> str:
    from graspbench.objects.decomposition import COACD_MAX_FACES, COACD_PARAMS

    h = hashlib.sha256()
    h.update(OBJECT_CACHE_VERSION.encode())
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            h.update(chunk)
    params = {"scale": float(scale), "up_axis": up_axis, "coacd": COACD_PARAMS, "threshold": float(threshold),
              "max_parts": int(max_parts), "convex_tol": CONVEX_TOL, "max_faces": COACD_MAX_FACES,
              "suffix": path.suffix.lower()}
    h.update(json.dumps(params, sort_keys=True).encode())
    return h.hexdigest()


def load_cached(path: Path) -> dict | None:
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


def save_cached(path: Path, entry: dict) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda f: np.savez(
            f, n=len(entry["parts"]), volume_m3=entry["volume_m3"], inertia_m5=entry["inertia_m5"],
            notes=np.array(entry["notes"], dtype=str), **{f"part_{i}": p for i, p in enumerate(entry["parts"])}))
    except OSError:
        pass  # a read-only cache only costs time


def cache_entry_path(root: Path, path: Path, scale: float, up_axis: str, threshold: float, max_parts: int) -> Path:
    return root / "objects" / f"{object_key(path, scale, up_axis, threshold, max_parts)}.npz"
