"""Import and export of the Cornell and Jacquard grasp datasets' folder layouts.

Angles: graspbench stores the closing axis from +u towards +v (clockwise on screen,
``ImageGrasp``). The reference conventions (``shared/reference/networks.md``) measure their
angle counter-clockwise on screen, so each conversion is one sign flip:

Cornell (``pcdNNNNcpos.txt`` / ``pcdNNNNcneg.txt``): 4 lines "x y" per rectangle, x = column
  (u), y = row (v); corners p0..p3 in order. Reference angle = atan2(-dy, dx) of the edge
  p0 -> p1, wrapped to [-pi/2, pi/2); graspbench angle = wrap(-that) = wrap(atan2(dy, dx)).
  Opening = |p1 - p0| (the edge p0 -> p1 is the closing axis), jaw = |p2 - p1|, centre = the
  mean of the four corners. cpos rectangles are positives, cneg negatives (cneg may be absent).
  A rectangle with a NaN coordinate (the public files hold a few) is skipped and counted;
  any other non-number, a line that is not two numbers, a count of lines that is not a multiple
  of 4 or a zero-length closing edge is a MalformedFileError naming the file and line.
  Export writes exact rectangles p0 = c - d w/2 - n h/2, p1 = p0 + d w, p2 = p1 + n h,
  p3 = p2 - d w with d = (cos a, sin a), n = (-sin a, cos a) (a = graspbench angle, w =
  opening, h = jaw), so a general quadrilateral comes back as its rectangle of the same centre,
  closing edge and jaw edge.
  Layout: ``NN/pcdNNNNr.png`` (RGB) beside the depth, as ``pcdNNNNd.tiff`` (float32 metres,
  what the usual pre-processing writes; a 16-bit integer TIFF is read as millimetres) or, where
  no TIFF is there, the point cloud ``pcdNNNN.txt`` (PCD ASCII: header lines up to
  ``DATA ascii``, a ``FIELDS`` line naming x y z ... index; one point a line, x y z in
  millimetres in the camera frame, index = row * width + column). The reference gives no depth
  convention for Cornell; we take depth = z (along the optical axis, graspbench's depth, not the
  range |xyz|) and fit K to the points (u = fx x/z + cx, v = fy y/z + cy, least squares; kept
  when every point is within 0.5 px, else K is unknown). Object names: the scene stem
  (Cornell's files do not name the object), so the object-wise split is image-wise for Cornell.
  Export numbers scenes pcd0100, pcd0101, ... in folders 01, 02, ... (an imported dataset keeps
  its pcdNNNN names) and writes the depth TIFF; ``point_clouds=True`` also writes pcdNNNN.txt
  from the depth and K.

Jacquard (per-object folders ``OBJECT/I_OBJECT_RGB.png``, ``I_OBJECT_perfect_depth.tiff``
  and/or ``I_OBJECT_stereo_depth.tiff`` (float32 metres), ``I_OBJECT_grasps.txt``): one grasp a
  line "x;y;theta_deg;w;h", x = u, y = v; reference angle = -theta * pi / 180, so the graspbench
  angle is wrap(+theta * pi / 180); opening = w, jaw = h. Every line is a positive (Jacquard
  stores no negatives). The object name is the folder's name. The import reads the perfect
  depth, else the stereo depth (``depth="stereo"`` prefers the stereo one). The reference states
  Jacquard coordinates are in a 1024x1024 image: the import takes any size and the export
  writes each image at its stored size without resampling (the geometry stays exact), or, with
  ``size=1024`` (``--size 1024``), scales and centre-pads every image to 1024x1024, moving the
  grasps and K with it (``resample_square``). Export writes positives
  only (negatives are counted as dropped); a scene with several objects goes to a folder named
  by its objects joined with "+".

Both exports also write ``graspbench-export.json`` (scene stem -> seed, objects, split, K,
T_world_camera), ignored by other tools; an import that finds it restores those, so
graspbench -> Cornell/Jacquard -> graspbench keeps the object-wise split and the camera.

A failed import (a malformed file) removes what it wrote to the destination.

Pixel coordinates are used as they are: pixel centres at integer (u, v) in every format.
Imported scenes get seeds 0, 1, ... in sorted file order; their objects are split
object-wise by ``split`` fractions (train, val, test), ordered by a hash of the name.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from graspbench.learning.dataset import SPLITS, Dataset, DatasetError, DatasetMeta, DatasetWriter, Scene, wrap_angle

FORMATS = ("cornell", "jacquard")
EXPORT_MANIFEST = "graspbench-export.json"
_NAN_K = np.full((3, 3), np.nan)


class MalformedFileError(DatasetError):
    """A Cornell or Jacquard file that does not hold what its format says (named in the message)."""


# ---------------------------------------------------------------- geometry

def rectangle_from_corners(p: np.ndarray) -> tuple[float, float, float, float, float]:
    """(u, v, angle, opening, jaw) of Cornell corners p (4, 2) in graspbench's convention."""
    d, e = p[1] - p[0], p[2] - p[1]
    u, v = p.mean(axis=0)
    return float(u), float(v), wrap_angle(math.atan2(d[1], d[0])), float(np.hypot(*d)), float(np.hypot(*e))


def corners_from_rectangle(u: float, v: float, angle: float, opening: float, jaw: float) -> np.ndarray:
    """The four Cornell corners (4, 2) of a graspbench rectangle; p0 -> p1 is the closing axis."""
    d = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-math.sin(angle), math.cos(angle)])
    p0 = np.array([u, v]) - d * opening / 2 - n * jaw / 2
    p1 = p0 + d * opening
    p2 = p1 + n * jaw
    return np.array([p0, p1, p2, p2 - d * opening])


def cornell_angle(angle: float) -> float:
    """The reference's Cornell angle (atan2(-dy, dx), [-pi/2, pi/2)) of a graspbench angle."""
    return wrap_angle(-angle)


def jacquard_theta_deg(angle: float) -> float:
    """Jacquard's theta (degrees) of a graspbench angle: reference angle -theta = -angle."""
    return math.degrees(wrap_angle(angle))


# ---------------------------------------------------------------- file readers

def _fmt(x: float) -> str:
    return f"{x:.10g}"


def read_cornell_rectangles(path: Path) -> tuple[np.ndarray, int]:
    """Rectangles (N, 5: u, v, angle, opening, jaw) of a cpos/cneg file, and how many were
    skipped for a NaN corner."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise MalformedFileError(f"{path}: not readable ({exc})") from None
    lines = [(i + 1, ln.strip()) for i, ln in enumerate(text.splitlines()) if ln.strip()]
    if len(lines) % 4:
        start = lines[len(lines) - len(lines) % 4][0]
        raise MalformedFileError(f"{path}: the rectangle from line {start} has {len(lines) % 4} corner line(s), "
                                 f"not 4 ('x y' per corner)")
    pts = np.zeros((len(lines), 2))
    for k, (n, ln) in enumerate(lines):
        parts = ln.split()
        try:
            if len(parts) != 2:
                raise ValueError
            pts[k] = [float(parts[0]), float(parts[1])]
        except ValueError:
            raise MalformedFileError(f"{path} line {n}: expected 'x y' (two numbers), got {ln!r}") from None
        if np.any(np.isinf(pts[k])):
            raise MalformedFileError(f"{path} line {n}: infinite coordinate {ln!r}")
    out, skipped = [], 0
    for r in range(len(lines) // 4):
        p = pts[4 * r: 4 * r + 4]
        if np.any(np.isnan(p)):
            skipped += 1
            continue
        rect = rectangle_from_corners(p)
        if rect[3] == 0:
            raise MalformedFileError(f"{path} line {lines[4 * r][0]}: the rectangle's closing edge p0 -> p1 has zero length")
        out.append(rect)
    return np.asarray(out, dtype=float).reshape(-1, 5), skipped


def read_jacquard_grasps(path: Path) -> np.ndarray:
    """Grasps (N, 5: u, v, angle, opening, jaw) of a Jacquard *_grasps.txt file."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise MalformedFileError(f"{path}: not readable ({exc})") from None
    out = []
    for n, ln in enumerate(text.splitlines(), 1):
        if not ln.strip():
            continue
        parts = ln.strip().split(";")
        try:
            if len(parts) != 5:
                raise ValueError
            x, y, theta, w, h = (float(p) for p in parts)
            if not all(math.isfinite(t) for t in (x, y, theta, w, h)):
                raise ValueError
        except ValueError:
            raise MalformedFileError(f"{path} line {n}: expected 'x;y;theta_deg;w;h' (five numbers), got {ln.strip()!r}") from None
        if w < 0 or h < 0:
            raise MalformedFileError(f"{path} line {n}: negative opening or jaw size in {ln.strip()!r}")
        out.append((x, y, wrap_angle(math.radians(theta)), w, h))
    return np.asarray(out, dtype=float).reshape(-1, 5)


def _read_rgb(path: Path) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise MalformedFileError(f"missing image {path}")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint8:
        raise MalformedFileError(f"{path}: not an 8-bit image that can be read")
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)


def _read_depth_tiff(path: Path, shape: tuple[int, int]) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2:
        raise MalformedFileError(f"{path}: not a one-channel depth image that can be read")
    depth = img.astype(np.float32) if img.dtype.kind == "f" else (img.astype(np.float32) / 1000.0)
    if depth.shape != shape:
        raise MalformedFileError(f"{path}: depth is {depth.shape[1]}x{depth.shape[0]}, the RGB image {shape[1]}x{shape[0]}")
    return depth


def _write_depth_tiff(path: Path, depth: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), depth.astype(np.float32)):
        raise DatasetError(f"could not write {path}")


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise DatasetError(f"could not write {path}")


def read_cornell_point_cloud(path: Path, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(depth (H, W) float32 metres = z, K fitted to the points or all NaN) of a Cornell PCD text file."""
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MalformedFileError(f"{path}: not readable ({exc})") from None
    fields, start = None, None
    for i, ln in enumerate(lines):
        head = ln.split()
        if head and head[0] == "FIELDS":
            fields = head[1:]
        if head and head[0] == "DATA":
            if head[1:] != ["ascii"]:
                raise MalformedFileError(f"{path} line {i + 1}: only 'DATA ascii' point clouds are read, got {ln!r}")
            start = i + 1
            break
    if start is None or fields is None or not {"x", "y", "z", "index"} <= set(fields):
        raise MalformedFileError(f"{path}: not a PCD ASCII point cloud (needs a FIELDS line with x y z index "
                                 f"and a 'DATA ascii' line)")
    col = [fields.index(f) for f in ("x", "y", "z", "index")]
    H, W = shape
    numbered = [(n + 1, ln) for n, ln in enumerate(lines[start:], start) if ln.strip()]
    try:
        data = np.array([ln.split() for _, ln in numbered], dtype=float).reshape(-1, len(fields))
        if data.shape[0] != len(numbered):
            raise ValueError
    except ValueError:  # ragged or not numbers: find the first bad line to name it
        for n, ln in numbered:
            parts = ln.split()
            try:
                if len(parts) != len(fields):
                    raise ValueError
                [float(t) for t in parts]
            except ValueError:
                raise MalformedFileError(f"{path} line {n}: expected {len(fields)} numbers ({' '.join(fields)}), "
                                         f"got {ln.strip()!r}") from None
        raise
    x, y, z, index = (data[:, c] for c in col)
    bad = np.nonzero(~np.isfinite(index) | (index < 0) | (index >= H * W) | (index != np.round(index)))[0]
    if len(bad):
        n, ln = numbered[bad[0]]
        raise MalformedFileError(f"{path} line {n}: index {ln.split()[col[3]]} is not a pixel of the {W}x{H} image")
    ok = np.isfinite(z) & (z > 0) & np.isfinite(x) & np.isfinite(y)
    r, c = np.divmod(index[ok].astype(np.int64), W)
    depth = np.zeros(shape, np.float32)
    depth[r, c] = (z[ok] / 1000.0).astype(np.float32)
    uv = np.column_stack([c, r]).astype(float)
    return depth, _fit_intrinsics(uv, np.column_stack([x[ok], y[ok], z[ok]]))


def _fit_intrinsics(uv: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    if len(uv) < 10:
        return _NAN_K.copy()
    K = np.eye(3)
    for axis in (0, 1):
        a = np.column_stack([xyz[:, axis] / xyz[:, 2], np.ones(len(uv))])
        if np.linalg.matrix_rank(a) < 2:
            return _NAN_K.copy()
        (f, c), *_ = np.linalg.lstsq(a, uv[:, axis], rcond=None)
        if np.max(np.abs(a @ [f, c] - uv[:, axis])) > 0.5 or f <= 0:
            return _NAN_K.copy()
        K[axis, axis], K[axis, 2] = f, c
    return K


def write_cornell_point_cloud(path: Path, depth: np.ndarray, K: np.ndarray, rgb: np.ndarray) -> int:
    """A Cornell-style PCD ASCII file (x y z in mm, packed rgb, index = row * W + col); the number of points."""
    H, W = depth.shape
    r, c = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[r, c].astype(float) * 1000.0
    x = (c - K[0, 2]) * z / K[0, 0]
    y = (r - K[1, 2]) * z / K[1, 1]
    px = rgb[r, c].astype(np.uint32)
    packed = ((px[:, 0] << 16) | (px[:, 1] << 8) | px[:, 2]).astype(np.uint32).view(np.float32)
    header = ["# .PCD v.7 - Point Cloud Data file format", "FIELDS x y z rgb index", "SIZE 4 4 4 4 4",
              "TYPE F F F F U", "COUNT 1 1 1 1 1", f"WIDTH {len(z)}", "HEIGHT 1", f"POINTS {len(z)}", "DATA ascii"]
    body = [f"{_fmt(a)} {_fmt(b)} {_fmt(d)} {float(p):.9g} {int(i)}"
            for a, b, d, p, i in zip(x, y, z, packed, r * W + c)]
    path.write_text("\n".join(header + body) + "\n")
    return len(z)


# ---------------------------------------------------------------- split of imported objects

def assign_splits(objects: list[str], fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)) -> dict[str, list[str]]:
    """Objects split object-wise by (train, val, test) fractions, in the order of a hash of the
    name (deterministic, independent of file order). A non-zero fraction gets at least one
    object when there are enough objects."""
    if len(fractions) != 3 or any(f < 0 for f in fractions) or sum(fractions) <= 0:
        raise DatasetError(f"split fractions must be three numbers >= 0 (train, val, test), got {fractions}")
    total = sum(fractions)
    names = sorted(set(objects), key=lambda o: hashlib.sha256(o.encode()).hexdigest())
    n = len(names)
    want = [round(n * f / total) for f in fractions]
    for i in (1, 2):
        if fractions[i] > 0 and want[i] == 0 and n >= sum(1 for f in fractions if f > 0):
            want[i] = 1
    n_test = min(want[2], n)
    n_val = min(want[1], n - n_test)
    while fractions[0] > 0 and n_test + n_val >= n > 0:  # keep one train object
        if n_val:
            n_val -= 1
        else:
            n_test -= 1
    out = {"test": names[:n_test], "val": names[n_test:n_test + n_val], "train": names[n_test + n_val:]}
    return {s: sorted(out[s]) for s in SPLITS}


def parse_split(text: str) -> tuple[float, float, float]:
    """'0.8,0.1,0.1' -> (0.8, 0.1, 0.1)."""
    try:
        parts = tuple(float(t) for t in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3 or any(not math.isfinite(p) or p < 0 for p in parts) or sum(parts) <= 0:
        raise DatasetError(f"--split takes three fractions train,val,test (e.g. 0.8,0.1,0.1), got {text!r}")
    return parts  # type: ignore[return-value]


# ---------------------------------------------------------------- import

def _manifest(src: Path) -> dict[str, Any]:
    path = src / EXPORT_MANIFEST
    if not path.is_file():
        return {}
    try:
        return dict(json.loads(path.read_text()).get("scenes", {}))
    except (OSError, ValueError, AttributeError) as exc:
        raise MalformedFileError(f"{path}: not readable JSON ({exc})") from None


def _new_writer(dst: Path, name: str, source: str, split: dict[str, list[str]], src: Path,
                scenes_per_shard: int) -> DatasetWriter:
    if (dst / "dataset.json").exists():
        raise DatasetError(f"{dst} already holds a dataset: import into a new folder")
    if dst.exists() and (not dst.is_dir() or any(dst.iterdir())):
        raise DatasetError(f"{dst} exists and is not an empty folder")
    meta = DatasetMeta(name=name, split=split, source=source, metadata={"imported_from": str(src)})
    return DatasetWriter(dst, meta, scenes_per_shard=scenes_per_shard)


def _import(fmt: str, entries: list[dict[str, Any]], src: Path, dst: Path, fractions, K, name, scenes_per_shard,
            load) -> dict[str, Any]:
    manifest = _manifest(src)
    for e in entries:
        m = manifest.get(e["stem"])
        if m:
            e["objects"] = [str(o) for o in m.get("objects", e["objects"])]
    split = assign_splits([o for e in entries for o in e["objects"]], fractions)
    fixed = {}
    for e in entries:
        m = manifest.get(e["stem"]) or {}
        if m.get("split") in SPLITS:
            for o in e["objects"]:
                fixed[o] = m["split"]
    for s in SPLITS:
        split[s] = sorted({o for o in split[s] if o not in fixed} | {o for o, t in fixed.items() if t == s})
    summary = {"format": fmt, "scenes": 0, "positives": 0, "negatives": 0, "skipped_rectangles": 0}
    seeds = [(manifest.get(e["stem"]) or {}).get("seed") for e in entries]
    if not all(isinstance(x, int) and x >= 0 for x in seeds) or len(set(seeds)) != len(seeds):
        seeds = list(range(len(entries)))
    created = not dst.exists()
    w = _new_writer(dst, name or f"{fmt}-import", fmt, split, src, scenes_per_shard)
    try:
        for seed, e in zip(seeds, entries):
            rgb, depth, grasps, K_file, skipped = load(e)
            m = manifest.get(e["stem"]) or {}
            K_scene = np.asarray(K if K is not None else (m.get("K") or K_file), dtype=float).reshape(3, 3)
            T = np.asarray(m["T_world_camera"], dtype=float).reshape(4, 4) if m.get("T_world_camera") else None
            w.add_scene(rgb, depth, K_scene, T, grasps, e["objects"], seed=seed, source=e["stem"])
            summary["scenes"] += 1
            summary["positives"] += int(np.sum(grasps[:, 5] == 1))
            summary["negatives"] += int(np.sum(grasps[:, 5] == 0))
            summary["skipped_rectangles"] += skipped
        w.close()
    except BaseException:  # a failed import leaves no half dataset behind
        w._release()
        if created:
            shutil.rmtree(dst, ignore_errors=True)
        else:  # it was an empty folder: empty it again
            for p in dst.iterdir():
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink()
        raise
    summary["objects"] = {s: len(split[s]) for s in SPLITS}
    return summary


def _labels(rects: np.ndarray, outcome: int) -> np.ndarray:
    return np.column_stack([rects, np.full(len(rects), float(outcome))]) if len(rects) else np.zeros((0, 6))


def import_cornell(src: str | Path, dst: str | Path, split: tuple[float, float, float] = (0.8, 0.1, 0.1),
                   K: np.ndarray | None = None, name: str | None = None, scenes_per_shard: int = 64) -> dict[str, Any]:
    """A Cornell folder (see the module docstring) into a new graspbench dataset at ``dst``."""
    src, dst = Path(src), Path(dst)
    if not src.is_dir():
        raise DatasetError(f"{src} is not a folder")
    files = sorted(src.rglob("pcd*cpos.txt"))
    if not files:
        raise DatasetError(f"{src} holds no pcdNNNNcpos.txt file: not a Cornell folder")
    entries, seen = [], {}
    for f in files:
        stem = f.name[: -len("cpos.txt")]
        if stem in seen:
            raise DatasetError(f"{f} and {seen[stem]} are two scenes named {stem}")
        seen[stem] = f
        entries.append({"stem": stem, "dir": f.parent, "objects": [stem]})

    def load(e):
        d, stem = e["dir"], e["stem"]
        rgb = _read_rgb(d / f"{stem}r.png")
        K_file = _NAN_K
        if (d / f"{stem}d.tiff").is_file():
            depth = _read_depth_tiff(d / f"{stem}d.tiff", rgb.shape[:2])
        elif (d / f"{stem}.txt").is_file():
            depth, K_file = read_cornell_point_cloud(d / f"{stem}.txt", rgb.shape[:2])
        else:
            raise MalformedFileError(f"missing depth for {d / stem}: neither {stem}d.tiff nor the point cloud {stem}.txt")
        pos, s1 = read_cornell_rectangles(d / f"{stem}cpos.txt")
        neg, s2 = read_cornell_rectangles(d / f"{stem}cneg.txt") if (d / f"{stem}cneg.txt").is_file() else (np.zeros((0, 5)), 0)
        return rgb, depth, np.concatenate([_labels(pos, 1), _labels(neg, 0)]), K_file, s1 + s2

    return _import("cornell", entries, src, dst, split, K, name, scenes_per_shard, load)


def import_jacquard(src: str | Path, dst: str | Path, split: tuple[float, float, float] = (0.8, 0.1, 0.1),
                    K: np.ndarray | None = None, name: str | None = None, scenes_per_shard: int = 64,
                    depth: str = "perfect") -> dict[str, Any]:
    """A Jacquard folder (see the module docstring) into a new graspbench dataset at ``dst``."""
    src, dst = Path(src), Path(dst)
    if depth not in ("perfect", "stereo"):
        raise DatasetError(f"depth is 'perfect' or 'stereo', got {depth!r}")
    if not src.is_dir():
        raise DatasetError(f"{src} is not a folder")
    files = sorted(src.rglob("*_grasps.txt"))
    if not files:
        raise DatasetError(f"{src} holds no *_grasps.txt file: not a Jacquard folder")
    entries, seen = [], {}
    for f in files:
        stem = f.name[: -len("_grasps.txt")]
        key = f"{f.parent.name}/{stem}"
        if key in seen:
            raise DatasetError(f"{f} and {seen[key]} are two scenes named {key}")
        seen[key] = f
        entries.append({"stem": stem, "dir": f.parent, "objects": [f.parent.name]})
    order = ("perfect", "stereo") if depth == "perfect" else ("stereo", "perfect")

    def load(e):
        d, stem = e["dir"], e["stem"]
        rgb = _read_rgb(d / f"{stem}_RGB.png")
        for kind in order:
            if (d / f"{stem}_{kind}_depth.tiff").is_file():
                dep = _read_depth_tiff(d / f"{stem}_{kind}_depth.tiff", rgb.shape[:2])
                break
        else:
            raise MalformedFileError(f"missing depth for {d / stem}: no {stem}_perfect_depth.tiff or {stem}_stereo_depth.tiff")
        return rgb, dep, _labels(read_jacquard_grasps(d / f"{stem}_grasps.txt"), 1), _NAN_K, 0

    return _import("jacquard", entries, src, dst, split, K, name, scenes_per_shard, load)


# ---------------------------------------------------------------- export

def _prepare_dst(dst: Path) -> None:
    if dst.exists() and (not dst.is_dir() or any(dst.iterdir())):
        raise DatasetError(f"{dst} exists and is not an empty folder: export into a new folder")
    dst.mkdir(parents=True, exist_ok=True)


def _manifest_entry(sc) -> dict[str, Any]:
    finite = lambda a: a.ravel().tolist() if np.all(np.isfinite(a)) else None  # noqa: E731
    return {"seed": sc.seed, "objects": sc.objects, "split": sc.split, "K": finite(sc.K),
            "T_world_camera": finite(sc.T_world_camera)}


def export_cornell(src: str | Path, dst: str | Path, point_clouds: bool = False) -> dict[str, Any]:
    """A graspbench dataset as a Cornell folder (see the module docstring)."""
    ds, dst = Dataset(src), Path(dst)
    _prepare_dst(dst)
    sources = [sc.source for sc in ds.scenes(images=False)]
    keep = all(re.fullmatch(r"pcd\d{4,}", s) for s in sources) and len(set(sources)) == len(sources)
    summary = {"format": "cornell", "scenes": 0, "positives": 0, "negatives": 0, "point_clouds": 0}
    manifest = {}
    for i, sc in enumerate(ds.scenes()):
        stem = sc.source if keep else f"pcd{100 + i:04d}"
        folder = dst / f"{int(stem[3:]) // 100:02d}"
        folder.mkdir(exist_ok=True)
        _write_rgb(folder / f"{stem}r.png", sc.rgb)
        _write_depth_tiff(folder / f"{stem}d.tiff", sc.depth)
        if point_clouds and np.all(np.isfinite(sc.K)):
            write_cornell_point_cloud(folder / f"{stem}.txt", sc.depth, sc.K, sc.rgb)
            summary["point_clouds"] += 1
        for outcome, suffix in ((1, "cpos"), (0, "cneg")):
            rows = sc.grasps[sc.grasps[:, 5] == outcome]
            lines = [f"{_fmt(x)} {_fmt(y)}" for g in rows for x, y in corners_from_rectangle(*g[:5])]
            (folder / f"{stem}{suffix}.txt").write_text("".join(ln + "\n" for ln in lines))
        summary["scenes"] += 1
        summary["positives"] += len(sc.positives)
        summary["negatives"] += len(sc.negatives)
        manifest[stem] = _manifest_entry(sc)
    (dst / EXPORT_MANIFEST).write_text(json.dumps({"dataset": ds.meta.name, "scenes": manifest}, indent=1) + "\n")
    return summary


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+-]", "_", name) or "_"


def resample_square(sc: Scene, size: int) -> Scene:
    """The scene scaled so its longer side is ``size`` px and padded (centred, RGB 0, depth 0 =
    no reading) to size x size: RGB bilinear (area when shrinking), depth nearest; K and the
    grasps follow (pixel centres map as u' = sx (u + 0.5) - 0.5 + pad; each rectangle's corners
    are mapped and the rectangle re-read from them)."""
    import cv2

    if size < 1:
        raise DatasetError(f"the image size must be >= 1 px, got {size}")
    h, w = sc.depth.shape
    scale = size / max(h, w)
    nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
    sx, sy = nw / w, nh / h
    px, py = (size - nw) // 2, (size - nh) // 2
    rgb = np.zeros((size, size, 3), np.uint8)
    depth = np.zeros((size, size), np.float32)
    rgb[py:py + nh, px:px + nw] = cv2.resize(sc.rgb, (nw, nh), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    depth[py:py + nh, px:px + nw] = cv2.resize(sc.depth, (nw, nh), interpolation=cv2.INTER_NEAREST)

    def warp(p):
        return np.column_stack([sx * (p[:, 0] + 0.5) - 0.5 + px, sy * (p[:, 1] + 0.5) - 0.5 + py])

    grasps = np.array([[*rectangle_from_corners(warp(corners_from_rectangle(*g[:5]))), g[5]] for g in sc.grasps]
                      ).reshape(-1, 6)
    K = sc.K.copy()
    K[0, 0], K[0, 2] = sx * K[0, 0], sx * (K[0, 2] + 0.5) - 0.5 + px
    K[1, 1], K[1, 2] = sy * K[1, 1], sy * (K[1, 2] + 0.5) - 0.5 + py
    return replace(sc, rgb=rgb, depth=depth, K=K, grasps=grasps)


def export_jacquard(src: str | Path, dst: str | Path, size: int | None = None) -> dict[str, Any]:
    """A graspbench dataset as a Jacquard folder (see the module docstring); positives only.
    ``size`` (e.g. 1024, Jacquard's image size) resamples every scene to size x size
    (``resample_square``); by default images keep their stored size."""
    ds, dst = Dataset(src), Path(dst)
    if size is not None and size < 1:
        raise DatasetError(f"the image size must be >= 1 px, got {size}")
    _prepare_dst(dst)
    summary = {"format": "jacquard", "scenes": 0, "positives": 0, "dropped_negatives": 0}
    used: set[str] = set()
    counters: dict[str, int] = {}
    manifest = {}
    for sc in ds.scenes():
        if size is not None:
            sc = resample_square(sc, size)
        folder_name = _safe("+".join(sorted(sc.objects)) or "scene")
        m = re.fullmatch(r"(\d+)_(.+)", sc.source or "")
        stem = sc.source if m and m.group(2) == folder_name and f"{folder_name}/{sc.source}" not in used else None
        while stem is None or f"{folder_name}/{stem}" in used:
            counters[folder_name] = counters.get(folder_name, -1) + 1
            stem = f"{counters[folder_name]}_{folder_name}"
        used.add(f"{folder_name}/{stem}")
        folder = dst / folder_name
        folder.mkdir(exist_ok=True)
        _write_rgb(folder / f"{stem}_RGB.png", sc.rgb)
        _write_depth_tiff(folder / f"{stem}_perfect_depth.tiff", sc.depth)
        pos = sc.positives
        (folder / f"{stem}_grasps.txt").write_text("".join(
            f"{_fmt(g[0])};{_fmt(g[1])};{_fmt(jacquard_theta_deg(g[2]))};{_fmt(g[3])};{_fmt(g[4])}\n" for g in pos))
        summary["scenes"] += 1
        summary["positives"] += len(pos)
        summary["dropped_negatives"] += len(sc.negatives)
        manifest[stem] = _manifest_entry(sc)
    (dst / EXPORT_MANIFEST).write_text(json.dumps({"dataset": ds.meta.name, "scenes": manifest}, indent=1) + "\n")
    return summary


def import_dataset(fmt: str, src: str | Path, dst: str | Path, **kw) -> dict[str, Any]:
    if fmt not in FORMATS:
        raise DatasetError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    return (import_cornell if fmt == "cornell" else import_jacquard)(src, dst, **kw)


def export_dataset(fmt: str, src: str | Path, dst: str | Path, **kw) -> dict[str, Any]:
    if fmt not in FORMATS:
        raise DatasetError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    return (export_cornell if fmt == "cornell" else export_jacquard)(src, dst, **kw)
