"""The on-disk grasp dataset: RGB-D scenes with labelled image-plane grasp rectangles.

A dataset is a folder::

    DIR/dataset.json                       metadata (below)
    DIR/shards/shard-00000/scenes.parquet  one row per scene
    DIR/shards/shard-00000/grasps.parquet  one row per grasp label
    DIR/shards/shard-00000/rgb/<seed>.png  RGB, uint8, 8-bit 3-channel PNG (stored as RGB, exact)
    DIR/shards/shard-00000/depth/<seed>.npz  depth, float32 metres along the optical axis
                                           (key ``depth``; 0 or NaN = no reading; exact)
    DIR/shards/shard-00001/...

``dataset.json``: ``format`` ("graspbench-dataset"), ``format_version`` (1), ``name``,
``camera`` (the intrinsics convention: K is 3x3 in pixels of the stored image, pixel centres at
integer (u, v); T_world_camera is 4x4 in the OpenCV camera convention, x right, y down,
z forward, as ``graspbench.world.camera``; all-NaN K or T means "not known", e.g. for an imported
public dataset), ``split`` (object-wise: ``{"train": [names], "val": [...], "test": [...]}``;
every object belongs to one split and a scene's objects all belong to the scene's split, so a
test object never appears in a train scene), ``suite`` and ``seeds`` (what a generator ran;
null for an import), ``source`` (e.g. "cornell" for an import), ``counts`` (per split, refreshed
whenever a shard is completed; the shards are the truth, ``Dataset.info()`` recounts them) and
``metadata`` (free JSON).

``scenes.parquet`` columns: ``seed`` (int64, the scene's identity: unique in the dataset),
``split``, ``objects`` (list of object names), ``K`` (9 floats, row-major), ``T_world_camera``
(16 floats, row-major), ``height``, ``width``, ``source`` (the original file stem for an
import, else ""), ``rgb`` and ``depth`` (paths relative to the shard).

``grasps.parquet`` columns, one row per labelled grasp: ``seed`` (the scene), ``u``, ``v``
(centre, pixels: column, row), ``angle`` (radians, the jaw closing axis in the image measured
from +u towards +v, i.e. clockwise on screen, as ``graspbench.policies.api.ImageGrasp``; stored
wrapped to [-pi/2, pi/2): angle and angle + pi are the same grasp), ``opening`` (pixels, the
jaw travel along the closing axis; ImageGrasp's ``width_px``), ``jaw`` (pixels, the jaw's size
across the closing axis) and ``outcome`` (int8: 1 positive, 0 negative).

Shards are immutable once complete. ``DatasetWriter`` builds a shard in
``shards/.tmp-shard-NNNNN-<pid>/`` and renames it into place when it is complete, so a killed
writer leaves whole shards only; reopening a folder deletes leftover temporary folders and
continues after the last complete shard. One writer at a time (an advisory lock on
``DIR/.lock``, released by the OS if the writer dies).

A generator writes (and, run again, resumes) like this::

    meta = DatasetMeta(name="sim-v1", split={"train": [...], "val": [...], "test": [...]},
                       suite="ur5-wrist-single", seeds={"base": 0, "count": 1000})
    with DatasetWriter(out, meta) as w:
        for seed in scene_seeds:
            if seed in w:
                continue  # already in a complete shard
            w.add_scene(rgb, depth_m, K, T_world_camera, grasps, objects, seed=seed, split="train")

``grasps`` is an (N, 6) array [u, v, angle, opening, jaw, outcome] or a list of mappings with
those keys. ``Dataset(out)`` reads: ``len``, iteration (``Scene``: seed, split, objects, K,
T_world_camera, grasps, rgb, depth, source), ``scenes(split)``, ``split(name)``, ``info()``.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import re
import shutil
import signal
import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspbench.errors import GraspbenchError

FORMAT = "graspbench-dataset"
FORMAT_VERSION = 1
SPLITS = ("train", "val", "test")
GRASP_COLUMNS = ("u", "v", "angle", "opening", "jaw", "outcome")
CAMERA_CONVENTION = ("K: 3x3 pixels of the stored image, pixel centres at integer (u, v); "
                     "T_world_camera: 4x4, OpenCV camera frame (x right, y down, z forward); all NaN = unknown")
DEFAULT_SCENES_PER_SHARD = 64
_SHARD = re.compile(r"^shard-(\d{5,})$")
_TMP_PREFIX = ".tmp-shard-"


class DatasetError(GraspbenchError):
    """A folder that is not a dataset, a damaged shard, or bad input to the writer."""


class DamagedShardError(DatasetError):
    """A complete shard whose tables or images cannot be read."""


class SplitError(DatasetError):
    """An object in two splits, or a scene whose objects are not all in its split."""


def wrap_angle(angle):
    """An angle (float or array) wrapped to [-pi/2, pi/2) (a grasp is symmetric under a half turn)."""
    if isinstance(angle, np.ndarray):
        return (angle.astype(float) + math.pi / 2) % math.pi - math.pi / 2
    return float((float(angle) + math.pi / 2) % math.pi - math.pi / 2)


@dataclass
class DatasetMeta:
    """What ``dataset.json`` holds besides the counts."""

    name: str = "dataset"
    split: dict[str, list[str]] = field(default_factory=lambda: {s: [] for s in SPLITS})
    suite: str | None = None
    seeds: Any = None
    source: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "DatasetMeta":
        split = {s: [str(o) for o in (d.get("split") or {}).get(s, [])] for s in SPLITS}
        extra = set((d.get("split") or {})) - set(SPLITS)
        if extra:
            raise SplitError(f"unknown split name(s) {', '.join(sorted(extra))}; the splits are {', '.join(SPLITS)}")
        return cls(name=str(d.get("name", "dataset")), split=split, suite=d.get("suite"), seeds=d.get("seeds"),
                   source=d.get("source"), metadata=dict(d.get("metadata") or {}))

    def object_splits(self) -> dict[str, str]:
        """Object name -> its split; an object listed in two splits is a SplitError."""
        out: dict[str, str] = {}
        for s in SPLITS:
            for o in self.split.get(s, []):
                if out.get(o, s) != s:
                    raise SplitError(f"object {o!r} is in both the {out[o]} and the {s} split")
                out[o] = s
        return out


@dataclass
class Scene:
    """One RGB-D capture with its grasp labels (an (N, 6) float array, columns ``GRASP_COLUMNS``)."""

    seed: int
    split: str
    objects: list[str]
    K: np.ndarray
    T_world_camera: np.ndarray
    grasps: np.ndarray
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    source: str = ""

    @property
    def positives(self) -> np.ndarray:
        return self.grasps[self.grasps[:, 5] == 1]

    @property
    def negatives(self) -> np.ndarray:
        return self.grasps[self.grasps[:, 5] == 0]


def as_grasp_array(grasps: Any) -> np.ndarray:
    """Grasp labels as an (N, 6) float array [u, v, angle, opening, jaw, outcome], angle wrapped.

    Accepts an (N, 6) array-like, or a sequence of mappings / objects with those fields
    (``width_px`` is accepted for ``opening``; ``outcome`` may be a bool)."""
    items = grasps if isinstance(grasps, np.ndarray) else list(grasps)
    if len(items) and not isinstance(items, np.ndarray) and not isinstance(items[0], (list, tuple, np.ndarray)):
        rows = []
        for g in items:
            def get(key, g=g):
                return g.get(key) if isinstance(g, Mapping) else getattr(g, key, None)
            row = {k: get(k) for k in ("u", "v", "angle", "opening", "jaw", "outcome")}
            if row["opening"] is None:
                row["opening"] = get("width_px")
            missing = [k for k, val in row.items() if val is None]
            if missing:
                raise DatasetError(f"a grasp label has no {', '.join(missing)}")
            row["outcome"] = float(bool(row["outcome"]))
            rows.append([row[k] for k in GRASP_COLUMNS])
        items = rows
    try:
        arr = np.array(items, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"grasp labels are not numbers ({exc})") from None
    if arr.size == 0:
        arr = np.zeros((0, 6))
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise DatasetError(f"grasp labels must be (N, 6) [{', '.join(GRASP_COLUMNS)}], got shape {arr.shape}")
    arr = arr.copy()
    if not np.all(np.isfinite(arr)):
        raise DatasetError("a grasp label holds a non-finite number")
    if np.any((arr[:, 5] != 0) & (arr[:, 5] != 1)):
        raise DatasetError("a grasp outcome is neither 1 (positive) nor 0 (negative)")
    if np.any(arr[:, 3] < 0) or np.any(arr[:, 4] < 0):
        raise DatasetError("a grasp has a negative opening or jaw size")
    arr[:, 2] = wrap_angle(arr[:, 2])
    return arr


def _write_json_atomic(path: Path, obj: Any) -> None:
    from graspbench._io import atomic_write_bytes  # tmp file + fsync + rename + directory fsync

    atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode("utf-8"))


def _save_rgb(path: Path, rgb: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise DatasetError(f"could not write {path}")


def _load_rgb(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
    if img is None:
        raise FileNotFoundError(path)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _shard_dirs(root: Path) -> list[tuple[int, Path]]:
    d = root / "shards"
    if not d.is_dir():
        return []
    out = [(int(m.group(1)), p) for p in d.iterdir() if p.is_dir() and (m := _SHARD.match(p.name))]
    return sorted(out)


def _read_meta(root: Path) -> dict[str, Any]:
    path = root / "dataset.json"
    if not path.is_file():
        raise DatasetError(f"{root} is not a graspbench dataset (no dataset.json)")
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path} is not readable JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise DatasetError(f"{path} is not a graspbench dataset description (format is not {FORMAT!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{path}: format version {meta.get('format_version')!r}, this graspbench reads {FORMAT_VERSION}")
    return meta


class _Shard:
    """A complete shard's tables, read and checked (not its images)."""

    def __init__(self, path: Path):
        import pyarrow.parquet as pq

        self.path = path
        try:
            st = pq.read_table(path / "scenes.parquet").to_pydict()
            gt = pq.read_table(path / "grasps.parquet").to_pydict()
        except Exception as exc:  # a missing or truncated table
            raise DamagedShardError(f"damaged shard {path}: {type(exc).__name__}: {exc}") from None
        try:
            self.seeds = [int(s) for s in st["seed"]]
            self.rows = [{k: st[k][i] for k in st} for i in range(len(self.seeds))]
            g = np.column_stack([np.asarray(gt[c], dtype=float) for c in GRASP_COLUMNS]) if gt["seed"] else np.zeros((0, 6))
            gseeds = np.asarray(gt["seed"], dtype=np.int64)
        except KeyError as exc:
            raise DamagedShardError(f"damaged shard {path}: a table has no column {exc}") from None
        unknown = set(gseeds.tolist()) - set(self.seeds)
        if unknown:
            raise DamagedShardError(f"damaged shard {path}: grasps of scene seed(s) not in its scene table: "
                                    f"{sorted(unknown)[:5]}")
        for r in self.rows:
            for key in ("rgb", "depth"):
                if not (path / r[key]).is_file():
                    raise DamagedShardError(f"damaged shard {path}: scene {r['seed']} has no {key} file {r[key]}")
        order = np.argsort(gseeds, kind="stable")
        gseeds, g = gseeds[order], g[order]
        self.grasps = {s: g[gseeds == s] for s in self.seeds}

    def scene(self, i: int, images: bool = True) -> Scene:
        r = self.rows[i]
        rgb = depth = None
        if images:
            try:
                rgb = _load_rgb(self.path / r["rgb"])
                with np.load(self.path / r["depth"]) as z:
                    depth = z["depth"]
            except Exception as exc:
                raise DamagedShardError(f"damaged shard {self.path}: scene {r['seed']}: "
                                        f"{type(exc).__name__}: {exc}") from None
        return Scene(seed=int(r["seed"]), split=str(r["split"]), objects=list(r["objects"]),
                     K=np.asarray(r["K"], dtype=float).reshape(3, 3),
                     T_world_camera=np.asarray(r["T_world_camera"], dtype=float).reshape(4, 4),
                     grasps=self.grasps[int(r["seed"])], rgb=rgb, depth=depth, source=str(r["source"] or ""))


def _count(shards: Sequence[_Shard]) -> dict[str, dict[str, int]]:
    counts = {s: {"scenes": 0, "images": 0, "positives": 0, "negatives": 0} for s in SPLITS}
    for sh in shards:
        for r in sh.rows:
            c = counts[str(r["split"])]
            g = sh.grasps[int(r["seed"])]
            c["scenes"] += 1
            c["images"] += 1  # one RGB-D capture per scene
            c["positives"] += int(np.sum(g[:, 5] == 1))
            c["negatives"] += int(np.sum(g[:, 5] == 0))
    return counts


def _check_splits(meta: DatasetMeta, shards: Sequence[_Shard]) -> None:
    """Every scene's objects are in the scene's split; no object is seen in two splits."""
    assigned = meta.object_splits()
    seen: dict[str, str] = {}
    for sh in shards:
        for r in sh.rows:
            split = str(r["split"])
            if split not in SPLITS:
                raise DamagedShardError(f"damaged shard {sh.path}: scene {r['seed']} has split {split!r}")
            for o in r["objects"]:
                other = assigned.get(o, split) if assigned.get(o, split) != split else seen.get(o, split)
                if other != split:
                    raise SplitError(f"object {o!r} of {split} scene {r['seed']} (shard {sh.path.name}) "
                                     f"belongs to the {other} split")
                seen[o] = split


class Dataset:
    """A dataset folder, read: ``len``, iteration over scenes (with images), per-split access, ``info()``."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"{self.root} is not a graspbench dataset (no such folder)")
        self.raw_meta = _read_meta(self.root)
        self.meta = DatasetMeta.from_dict(self.raw_meta)
        self._shards = [_Shard(p) for _, p in _shard_dirs(self.root)]
        seen: dict[int, str] = {}
        for sh in self._shards:
            for s in sh.seeds:
                if s in seen:
                    raise DamagedShardError(f"damaged shard {sh.path}: scene seed {s} is also in {seen[s]}")
                seen[s] = sh.path.name
        self._index = [(sh, i) for sh in self._shards for i in range(len(sh.rows))]

    def __len__(self) -> int:
        return len(self._index)

    def __iter__(self) -> Iterator[Scene]:
        return self.scenes()

    def __getitem__(self, i: int) -> Scene:
        sh, j = self._index[i]
        return sh.scene(j)

    @property
    def seeds(self) -> list[int]:
        return [sh.seeds[i] for sh, i in self._index]

    def scenes(self, split: str | None = None, images: bool = True) -> Iterator[Scene]:
        """Scenes in shard order, optionally one split only; ``images=False`` skips the PNG/NPZ reads."""
        if split is not None and split not in SPLITS:
            raise DatasetError(f"unknown split {split!r}; the splits are {', '.join(SPLITS)}")
        for sh, i in self._index:
            if split is None or sh.rows[i]["split"] == split:
                yield sh.scene(i, images=images)

    def split(self, name: str) -> list[Scene]:
        return list(self.scenes(name))

    def info(self) -> dict[str, Any]:
        """Scene, image, positive and negative counts per split and in total, and the number of
        distinct objects in each split's scenes (recounted from the shards; also checks the
        object-wise split)."""
        _check_splits(self.meta, self._shards)
        counts = _count(self._shards)
        total = {k: sum(c[k] for c in counts.values()) for k in ("scenes", "images", "positives", "negatives")}
        seen: dict[str, set[str]] = {s: set() for s in SPLITS}
        for sh in self._shards:
            for r in sh.rows:
                seen[str(r["split"])].update(r["objects"])
        objects = {s: len(seen[s]) for s in SPLITS}  # objects that appear in the split's scenes
        return {"name": self.meta.name, "path": str(self.root), "format_version": FORMAT_VERSION,
                "shards": len(self._shards), "suite": self.meta.suite, "source": self.meta.source,
                "splits": {s: {**counts[s], "objects": objects[s]} for s in SPLITS}, "total": total}


@contextlib.contextmanager
def _interrupts_deferred():
    """Hold SIGINT and SIGTERM while the block runs (in the main thread; elsewhere signals do not
    reach Python code), then deliver the first that came to its own handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []

    def hold(signum, frame):
        caught.append(signum)

    previous = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        if caught:
            signal.raise_signal(caught[0])


class DatasetWriter:
    """Appends scenes to a dataset folder, a shard at a time, atomically.

    ``DatasetWriter(dir, meta)`` creates the folder (or reopens it: leftover temporary shards
    are deleted, the split lists are merged with ``meta``'s, the next shard follows the last
    complete one); ``add_scene(...)`` once per scene; ``close()`` (or a ``with`` block)
    completes the last, partly filled shard. A scene is identified by its seed: ``seed in
    writer`` tells whether it is already written (complete shards and the open one), and
    adding it again is a DatasetError. Objects not yet in a split are added to the split of
    the scene that first shows them.
    """

    def __init__(self, root: str | os.PathLike, meta: DatasetMeta | Mapping[str, Any] | None = None,
                 scenes_per_shard: int = DEFAULT_SCENES_PER_SHARD):
        if scenes_per_shard < 1:
            raise DatasetError(f"scenes_per_shard must be >= 1, got {scenes_per_shard}")
        self.root = Path(root)
        self.scenes_per_shard = scenes_per_shard
        new = meta if isinstance(meta, DatasetMeta) or meta is None else DatasetMeta.from_dict(meta)
        if self.root.exists() and not self.root.is_dir():
            raise DatasetError(f"{self.root} is a file, not a dataset folder")
        if self.root.is_dir() and not (self.root / "dataset.json").exists() and (
                any(p.name not in ("shards", ".lock") for p in self.root.iterdir()) or _shard_dirs(self.root)):
            raise DatasetError(f"{self.root} is not empty and holds no dataset.json: not writing a dataset into it")
        try:
            (self.root / "shards").mkdir(parents=True, exist_ok=True)
            self._lock = open(self.root / ".lock", "a")
        except OSError as exc:
            raise DatasetError(f"cannot write a dataset in {self.root}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock.close()
            raise DatasetError(f"another writer holds {self.root}") from None
        try:
            self._open(new)
        except BaseException:
            self._release()
            raise

    def _open(self, new: DatasetMeta | None) -> None:
        for p in (self.root / "shards").iterdir():
            if p.name.startswith(_TMP_PREFIX):
                shutil.rmtree(p, ignore_errors=True)  # a killed writer's unfinished shard
        if (self.root / "dataset.json").exists():
            self.meta = DatasetMeta.from_dict(_read_meta(self.root))
            if new is not None:
                self._merge(new)
        else:
            self.meta = new or DatasetMeta()
        self._assigned = self.meta.object_splits()
        self._shards = [_Shard(p) for _, p in _shard_dirs(self.root)]
        _check_splits(self.meta, self._shards)
        for sh in self._shards:  # objects of a shard completed just before a crash, not yet in dataset.json
            for r in sh.rows:
                for o in r["objects"]:
                    if o not in self._assigned:
                        self._assigned[o] = str(r["split"])
                        self.meta.split[str(r["split"])].append(o)
        self._seeds = {s for sh in self._shards for s in sh.seeds}
        self._next = (_shard_dirs(self.root)[-1][0] + 1) if self._shards else 0
        self._tmp: Path | None = None
        self._rows: list[dict[str, Any]] = []
        self._grasps: list[np.ndarray] = []
        self._closed = False
        self._write_meta()

    def _merge(self, new: DatasetMeta) -> None:
        m = self.meta
        if new.name != m.name:
            raise DatasetError(f"{self.root} holds dataset {m.name!r}, not {new.name!r}")
        if new.suite is not None and m.suite is not None and new.suite != m.suite:
            raise DatasetError(f"{self.root} was generated from suite {m.suite!r}, not {new.suite!r}")
        for s in SPLITS:
            m.split[s] = m.split[s] + [o for o in new.split.get(s, []) if o not in m.split[s]]
        m.object_splits()  # an object now in two splits
        m.suite = new.suite or m.suite
        m.seeds = new.seeds if new.seeds is not None else m.seeds
        m.source = new.source or m.source
        m.metadata.update(new.metadata)

    @property
    def seeds(self) -> frozenset[int]:
        """Seeds of the scenes written so far (complete shards and the open one)."""
        return frozenset(self._seeds)

    def __contains__(self, seed: int) -> bool:
        return int(seed) in self._seeds

    def __enter__(self) -> "DatasetWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:  # leave the unfinished shard to be cleaned up on reopening
            self._release()

    def add_scene(self, rgb: np.ndarray, depth_m: np.ndarray, K: np.ndarray, T_world_camera: np.ndarray | None,
                  grasps: Any, objects: Sequence[str], seed: int, split: str | None = None,
                  source: str = "") -> None:
        """Add one scene. ``rgb`` (H, W, 3) uint8; ``depth_m`` (H, W) metres (stored float32);
        ``K`` 3x3 (NaN = unknown); ``T_world_camera`` 4x4 OpenCV convention (None = unknown);
        ``grasps``: see ``as_grasp_array``; ``split``: None = the split its objects are in."""
        if self._closed:
            raise DatasetError("the writer is closed")
        seed = int(seed)
        if seed < 0:
            raise DatasetError(f"scene seeds are >= 0, got {seed}")
        if seed in self._seeds:
            raise DatasetError(f"scene seed {seed} is already in {self.root}")
        rgb = np.asarray(rgb)
        depth = np.asarray(depth_m, dtype=np.float32)
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise DatasetError(f"scene {seed}: rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
        if depth.shape != rgb.shape[:2]:
            raise DatasetError(f"scene {seed}: depth is {depth.shape}, the RGB image {rgb.shape[:2]}")
        K = np.asarray(K, dtype=float).reshape(3, 3)
        T = np.full((4, 4), np.nan) if T_world_camera is None else np.asarray(T_world_camera, dtype=float).reshape(4, 4)
        objects = [str(o) for o in objects]
        g = as_grasp_array(grasps)
        split = self._scene_split(seed, objects, split)
        if self._tmp is None:
            self._tmp = self.root / "shards" / f"{_TMP_PREFIX}{self._next:05d}-{os.getpid()}"
            (self._tmp / "rgb").mkdir(parents=True)
            (self._tmp / "depth").mkdir()
        rgb_rel, depth_rel = f"rgb/{seed}.png", f"depth/{seed}.npz"
        _save_rgb(self._tmp / rgb_rel, rgb)
        np.savez_compressed(self._tmp / depth_rel, depth=depth)
        for o in objects:
            if o not in self._assigned:
                self._assigned[o] = split
                self.meta.split[split].append(o)
        self._rows.append({"seed": seed, "split": split, "objects": objects, "K": K.ravel().tolist(),
                           "T_world_camera": T.ravel().tolist(), "height": int(rgb.shape[0]),
                           "width": int(rgb.shape[1]), "source": str(source), "rgb": rgb_rel, "depth": depth_rel})
        self._grasps.append(np.column_stack([np.full(len(g), seed, dtype=float), g]) if len(g) else np.zeros((0, 7)))
        self._seeds.add(seed)
        if len(self._rows) >= self.scenes_per_shard:
            self._flush()

    def _scene_split(self, seed: int, objects: list[str], split: str | None) -> str:
        known = {self._assigned[o] for o in objects if o in self._assigned}
        if split is None:
            if len(known) != 1:
                raise SplitError(f"scene {seed}: give its split (its objects are in "
                                 f"{', '.join(sorted(known)) or 'no split yet'})")
            split = known.pop()
        if split not in SPLITS:
            raise SplitError(f"scene {seed}: unknown split {split!r}; the splits are {', '.join(SPLITS)}")
        for o in objects:
            if self._assigned.get(o, split) != split:
                raise SplitError(f"scene {seed} is a {split} scene but its object {o!r} is in the "
                                 f"{self._assigned[o]} split")
        return split

    def _flush(self) -> None:
        if not self._rows:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = self._rows
        scenes = pa.table({
            "seed": pa.array([r["seed"] for r in rows], pa.int64()),
            "split": pa.array([r["split"] for r in rows], pa.string()),
            "objects": pa.array([r["objects"] for r in rows], pa.list_(pa.string())),
            "K": pa.array([r["K"] for r in rows], pa.list_(pa.float64())),
            "T_world_camera": pa.array([r["T_world_camera"] for r in rows], pa.list_(pa.float64())),
            "height": pa.array([r["height"] for r in rows], pa.int32()),
            "width": pa.array([r["width"] for r in rows], pa.int32()),
            "source": pa.array([r["source"] for r in rows], pa.string()),
            "rgb": pa.array([r["rgb"] for r in rows], pa.string()),
            "depth": pa.array([r["depth"] for r in rows], pa.string()),
        })
        g = np.concatenate(self._grasps) if self._grasps else np.zeros((0, 7))
        grasps = pa.table({"seed": pa.array(g[:, 0].astype(np.int64), pa.int64()),
                           **{c: pa.array(g[:, i + 1], pa.float64()) for i, c in enumerate(GRASP_COLUMNS[:5])},
                           "outcome": pa.array(g[:, 6].astype(np.int8), pa.int8())})
        assert self._tmp is not None
        with _interrupts_deferred():  # a Ctrl-C between the rename and the bookkeeping would flush twice
            pq.write_table(scenes, self._tmp / "scenes.parquet")
            pq.write_table(grasps, self._tmp / "grasps.parquet")
            final = self.root / "shards" / f"shard-{self._next:05d}"
            os.rename(self._tmp, final)  # the shard appears whole or not at all
            self._shards.append(_Shard(final))
            self._next += 1
            self._tmp, self._rows, self._grasps = None, [], []
            self._write_meta()

    def _write_meta(self) -> None:
        m = self.meta
        _write_json_atomic(self.root / "dataset.json", {
            "format": FORMAT, "format_version": FORMAT_VERSION, "name": m.name,
            "camera": {"convention": CAMERA_CONVENTION, "depth": "float32 metres along the optical axis (NPZ)",
                       "rgb": "uint8 RGB (PNG)"},
            "grasp_convention": {"angle": "radians, closing axis from +u towards +v, wrapped to [-pi/2, pi/2)",
                                 "opening": "pixels, jaw travel along the closing axis",
                                 "jaw": "pixels, jaw size across the closing axis", "outcome": "1 positive, 0 negative"},
            "split": {s: list(m.split[s]) for s in SPLITS}, "suite": m.suite, "seeds": m.seeds, "source": m.source,
            "counts": _count(self._shards), "metadata": m.metadata})

    def update_metadata(self, items: Mapping[str, Any]) -> None:
        """Merge ``items`` into the free ``metadata`` and rewrite dataset.json now."""
        if self._closed:
            raise DatasetError("the writer is closed")
        self.meta.metadata.update(items)
        self._write_meta()

    def close(self) -> None:
        """Complete the open shard and release the folder."""
        if self._closed:
            return
        try:
            self._flush()
        finally:
            self._release()

    def _release(self) -> None:
        self._closed = True
        if not self._lock.closed:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
