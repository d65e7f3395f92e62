"""Training and offline evaluation of the grasp-map networks (needs torch: ``graspbench[learned]``).

Samples. Each scene of a split with at least one positive label gives one sample (scenes without a
positive are skipped in training; negatives are never drawn: the targets are those of
:func:`graspbench.learning.grasp_maps.grasp_targets` from the POSITIVE rectangles). A sample is made in
image pixels only, so the camera intrinsics are not used: a scene whose K is unknown (an imported
Cornell or Jacquard image) is handled exactly like a simulated one. The geometry (centred square
crop of side zoom x min(H, W), network input, resize to the network's size S, k quarter turns; the
rectangles through the same map, those whose centre leaves the crop dropped) is
:mod:`graspbench.learning.net_frame`'s, the one the learned policies run; the targets are rasterised from
the transformed rectangles at S x S.

Augmentation (training only, the reference's): k uniform in {0, 1, 2, 3} and zoom ~ U(0.5, 1.0),
drawn from ``numpy.random.default_rng([seed, epoch])``, which also draws the epoch's order of
the scenes; validation and evaluation use k = 0, zoom = 1.

Optimisation: Adam (``lr`` 1e-3, PyTorch's default; ``optimizer="adamw"``: AdamW, its decoupled
weight decay at PyTorch's default 0.01, as TF-Grasp's authors trained), batches of ``batch_size``
(8) in the epoch's order (the last batch may be smaller), the network's own loss
(:meth:`GraspNet.compute_loss`);
``map_loss="region"`` fits a four-map network's angle and width maps on the grasp region only,
``"nearest"`` fits every pixel but, inside the grasp region, against the label nearest the
prediction, ``"nearest-region"`` those targets on the grasp region only, ``"agree"`` every
pixel against the drawn targets but the angle only where the labels covering a pixel agree on it,
``"bins"`` every pixel against the drawn targets but the grasp region's angle as an angle-bin
cross-entropy in which any of the labels covering a pixel is right (the last four's samples carry
:data:`~graspbench.learning.nets.base.NEAREST_SLOTS` label slots, :func:`graspbench.learning.grasp_maps.label_slots`);
see :func:`graspbench.learning.nets.base.grasp_loss` ("full", the reference's, every pixel against the
drawn targets). Validation also scores the angle heads against the nearest label
(:func:`angle_diagnostics`), whatever the loss.
``max_steps`` caps the batches of one epoch (None: one pass over the training scenes).
A batch whose loss or gradient is not finite takes no optimiser step (the epoch's
``nonfinite_batches`` counts them); an epoch of nothing else stops the training in one line,
the checkpoint at the epoch before.
``precision="bfloat16"`` runs the forward pass under a bfloat16 autocast (the weights, the
losses and Adam stay float32; validation runs in float32), ``channels_last`` keeps the network
and its batches in the channels-last memory format, and ``loader_workers`` processes make the
batches ahead of the training (:class:`_Loader`; the batches are the inline ones).

Determinism: ``torch.manual_seed(seed)`` before the network is built (its initialisation) and
the torch RNG state (dropout) saved in every checkpoint and restored on resume; the sample order
and augmentation of epoch e depend on (seed, e) only. On one machine and device a run stopped
after epoch e and resumed gives the same weights as an uninterrupted one (tested).

Checkpoint (``torch.save`` of plain types, written to a temporary file and ``os.replace``-d, at
the end of every epoch): ``format``, ``format_version``, ``net`` (registry name), ``input_spec``
(channels, size, multiple), ``state_dict``, ``optimizer``, ``epoch`` (epochs completed),
``step`` (optimiser steps), ``epochs`` (planned), ``rng`` (torch CPU state, and CUDA states when
used), ``dataset`` (paths, name, sha256 of dataset.json and every shard's two tables; for several folders
the sha256 of their hashes, each listed in ``parts``), ``best`` (the epoch of highest validation
accuracy, its metrics and weights; what ``graspbench export-weights`` ships by default), ``git``
(commit, dirty), ``config`` (batch_size, lr, seed, val_split, max_steps, device, map_loss), ``history``
(per epoch: mean training loss, seconds, validation metrics: rectangle-metric accuracy, top-1,
IoU > 0.25, angle 30 deg, on the ``val_split`` scenes), ``torch`` (version).

Patch networks (a net whose ``family`` is "patches": Weng et al.'s Angle-Net) train in the same
loop on the same samples, cut into patches: each scene's network input and positive rectangles
(zoom and rotation as above) give up to ``PATCHES_PER_IMAGE`` rotated patches and their residual
angles (:func:`patch_sample`, :mod:`graspbench.learning.angle_patches`; the patches and reference
offsets drawn from ``default_rng([seed, epoch, scene position])``); a batch holds the patches
of ``batch_size`` scenes; validation is :func:`_validate_patches`. Adam's weight decay is the
network's ``weight_decay`` (0 for the grasp-map networks).

Offline evaluation of a trained network is :mod:`graspbench.analysis.offline`'s.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from graspbench._io import atomic_write
from graspbench.errors import GraspbenchError, require_torch
from graspbench.learning.grasp_maps import grasp_targets, label_slots
from graspbench.learning.grasp_maps import GRASPBENCH_MAPS, MapConvention
from graspbench.learning.net_frame import SQUARE, NetFrame, image_to_net, mask_to_net, rects_to_net
from graspbench.learning.rectangles import ANGLE_THRESHOLD, IOU_THRESHOLD, GraspRectangle, accuracy, angle_difference

CHECKPOINT_FORMAT = "graspbench-checkpoint"
CHECKPOINT_VERSION = 1
ZOOM_RANGE = (0.5, 1.0)


class TrainingError(GraspbenchError):
    """A checkpoint that does not fit the run (another net or dataset), or data that cannot train."""


def _first_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message (torch's load errors run to pages)."""
    return next((ln.strip() for ln in str(exc).splitlines() if ln.strip()), "")


# ------------------------------------------------------------------------------------------ samples


def scene_rectangles(grasps: np.ndarray) -> list[GraspRectangle]:
    """GraspRectangles of label rows [u, v, angle, opening, jaw, outcome]."""
    return [GraspRectangle(float(g[0]), float(g[1]), float(g[2]), float(g[3]), float(g[4])) for g in grasps]


def transform_rectangles(rects, image_shape: tuple[int, int], size: int, zoom: float = 1.0,
                         rot: int = 0, frame: NetFrame = SQUARE) -> list[GraspRectangle]:
    """The rectangles of an H x W image in the frame of :func:`make_sample`'s S x S output."""
    return rects_to_net(rects, image_shape, size, zoom, rot, frame)


def make_sample(depth: np.ndarray, rgb: np.ndarray | None, grasps: np.ndarray, channels: str, size: int,
                zoom: float = 1.0, rot: int = 0, objects: bool = False,
                slots: int = 0, frame: NetFrame = SQUARE) -> tuple[np.ndarray, np.ndarray, list[GraspRectangle]]:
    """(C x S x S input, 4 x S x S targets, transformed positive rectangles) of one scene (see the
    module docstring); ``grasps`` the scene's label rows (negatives are ignored). ``objects``
    (a net whose ``object_targets`` is true: the RGB-D fusion paper's) appends the three object-box target maps
    (:func:`graspbench.learning.object_boxes.box_targets`) of the regions standing on the image's support
    plane (:func:`graspbench.learning.support_plane.object_mask`), through the same crop, zoom and turns;
    ``slots`` > 0 appends the 4 x ``slots`` maps of :func:`graspbench.learning.grasp_maps.label_slots`
    after them. ``frame``: the network frame the crop is (:mod:`graspbench.learning.net_frame`)."""
    x = image_to_net(depth, rgb, channels, size, zoom, rot, frame)
    pos = grasps[grasps[:, 5] == 1] if len(grasps) else grasps
    rects = rects_to_net(scene_rectangles(pos), depth.shape, size, zoom, rot, frame)
    y = grasp_targets(rects, (size, size)).stack()
    if objects:
        from graspbench.learning.object_boxes import box_targets, boxes_of_mask
        from graspbench.learning.support_plane import object_mask

        boxes = boxes_of_mask(mask_to_net(object_mask(depth), size, zoom, rot, frame))
        y = np.concatenate([y, box_targets(boxes, size)])
    if slots:
        y = np.concatenate([y, label_slots(rects, (size, size), slots)])
    return x, y, rects


def patch_sample(depth: np.ndarray, rgb: np.ndarray | None, grasps: np.ndarray, net, size: int, zoom: float,
                 rot: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(K x C x P x P patches, K residual targets) of one scene for a patch network (Angle-Net):
    the scene's network input and positive rectangles as :func:`make_sample` makes them, then
    :func:`graspbench.learning.angle_patches.angle_pairs` with ``rng``."""
    from graspbench.learning.angle_patches import angle_pairs

    x = image_to_net(depth, rgb, net.spec.channels, size, zoom, rot)
    pos = grasps[grasps[:, 5] == 1] if len(grasps) else grasps
    rects = rects_to_net(scene_rectangles(pos), depth.shape, size, zoom, rot)
    patches, targets, _ = angle_pairs(x, rects, rng, PATCHES_PER_IMAGE, net.window, net.patch)
    return patches, targets


#: Positive rectangles a scene gives a patch network per epoch (at most).
PATCHES_PER_IMAGE = 8
#: A patch network's validation accuracy counts residuals within this many degrees.
PATCH_ACCURACY_DEG = 10.0


def _validate_patches(net, ds, indices, size: int, device) -> dict[str, Any]:
    """A patch network's validation: the patches of every listed scene (unaugmented, reference
    offsets drawn from ``default_rng([0, scene index])``); mean |residual error| in degrees, the
    error of the reference angles themselves, and ``accuracy``: the fraction within
    ``PATCH_ACCURACY_DEG``."""
    torch = require_torch()
    errs, ref_errs = [], []
    was_training = net.training
    net.eval()
    with torch.no_grad():
        for i in indices:
            sc = ds[i]
            x, y = patch_sample(sc.depth, sc.rgb, sc.grasps, net, size, 1.0, 0, np.random.default_rng([0, i]))
            if not len(x):
                continue
            pred = net(torch.from_numpy(x).to(device)).float().cpu().numpy()
            errs.append(np.abs(pred - y))
            ref_errs.append(np.abs(y))
    net.train(was_training)
    if not errs:
        return {"patches": 0, "accuracy": None, "angle_error_deg": None, "reference_error_deg": None}
    e = np.degrees(np.concatenate(errs))
    return {"patches": int(e.size), "accuracy": float(np.mean(e <= PATCH_ACCURACY_DEG)),
            "accuracy_within_deg": PATCH_ACCURACY_DEG, "angle_error_deg": round(float(e.mean()), 2),
            "reference_error_deg": round(float(np.degrees(np.concatenate(ref_errs)).mean()), 2)}


def validate(net, ds, indices, size: int, device, frame: NetFrame = SQUARE) -> dict[str, Any]:
    """Validation metrics of ``net`` on the listed scenes: the rectangle metric and angle
    diagnostics of a grasp-map network, :func:`_validate_patches` of a patch network; both hold
    ``accuracy`` (higher is better), which picks the best epoch."""
    if getattr(net, "family", "maps") == "patches":
        return _validate_patches(net, ds, indices, size, device)
    return rectangle_metrics(*predict_split(net, ds, indices, size, device, frame=frame))


def split_indices(ds, split: str) -> list[int]:
    """Dataset indices of a split's scenes that have at least one positive label."""
    return [i for i, s in enumerate(ds.scenes(images=False)) if s.split == split and len(s.positives)]


def dataset_hash(data_dir: str | os.PathLike) -> str:
    """sha256 of dataset.json and every complete shard's scenes.parquet and grasps.parquet."""
    root = Path(data_dir)
    h = hashlib.sha256()
    files = [root / "dataset.json"] + [p / t for p in sorted((root / "shards").glob("shard-*")) if p.is_dir()
                                       for t in ("scenes.parquet", "grasps.parquet")]
    for f in files:
        h.update(str(f.relative_to(root)).encode() + b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()


class _Datasets:
    """Several dataset folders read as one: scene indices run through the folders in the order given."""

    def __init__(self, dirs: list[Path]):
        from graspbench.learning.dataset import Dataset

        self.parts = [Dataset(d) for d in dirs]
        self._starts = np.cumsum([0] + [len(p) for p in self.parts])
        self.name = "+".join(p.meta.name for p in self.parts)
        hashes = [dataset_hash(d) for d in dirs]
        self.hashes = hashes
        self.hash = hashes[0] if len(hashes) == 1 else hashlib.sha256("\n".join(hashes).encode()).hexdigest()

    def __len__(self) -> int:
        return int(self._starts[-1])

    def __getitem__(self, k: int):
        j = int(np.searchsorted(self._starts, k, side="right")) - 1
        return self.parts[j][int(k - self._starts[j])]

    def scenes(self, images: bool = False):
        for p in self.parts:
            yield from p.scenes(images=images)


def _data_dirs(data_dir) -> list[Path]:
    dirs = [Path(data_dir)] if isinstance(data_dir, (str, os.PathLike)) else [Path(d) for d in data_dir]
    if not dirs:
        raise TrainingError("no dataset folder given")
    if len(set(d.resolve() for d in dirs)) != len(dirs):
        raise TrainingError("a dataset folder is given twice")
    return dirs


# ------------------------------------------------------------------------------------------ metrics


def predict_split(net, ds, indices, size: int, device, post=None, frame: NetFrame = SQUARE,
                  convention: MapConvention = GRASPBENCH_MAPS) -> tuple[list, list, dict[str, Any]]:
    """Top-1 predictions and ground truths (network frame) of the listed scenes, and the angle
    heads' diagnostics (:func:`angle_diagnostics`) over the same images. ``post(x, grasps)``,
    if given, turns each image's predictions (with its C x S x S input) into the ones scored.
    ``frame`` and ``convention``: how the weights crop the image and what their maps mean (a weights
    file's, :func:`graspbench.learning.net_frame.frame_of`, :meth:`MapConvention.of`)."""
    torch = require_torch()
    from graspbench.learning.nets.base import NEAREST_SLOTS

    preds, truths, maps, targets, slots = [], [], [], [], []
    was_training = net.training
    net.eval()
    with torch.no_grad():
        for i in indices:
            sc = ds[i]
            x, y, rects = make_sample(sc.depth, sc.rgb, sc.grasps, net.spec.channels, size, slots=NEAREST_SLOTS,
                                      frame=frame)
            m = convention.to_graspbench(net.predict_maps(torch.from_numpy(x).to(device))[0])
            g = net.grasps_from_maps(*m, num_grasps=1)
            preds.append(post(x, g) if post is not None else g)
            truths.append(rects)
            maps.append(m[1:3])
            targets.append(y[:3])
            slots.append(y[-4 * NEAREST_SLOTS:])
    net.train(was_training)
    return preds, truths, angle_diagnostics(maps, targets, slots)


def _doubled_angle_error_deg(c, s, tc, ts) -> np.ndarray:
    """|grasp angle of (c, s) - grasp angle of (tc, ts)| in degrees (0-90), from doubled-angle
    vectors (:func:`~graspbench.learning.rectangles.angle_difference` of their grasp angles)."""
    return np.degrees(angle_difference(np.arctan2(s, c) / 2, np.arctan2(ts, tc) / 2))


def angle_diagnostics(maps: list[np.ndarray], targets: list[np.ndarray],
                      slots: list[np.ndarray] | None = None) -> dict[str, Any]:
    """How much the angle heads say, over the pixels inside the target rectangles.

    ``maps`` are 2 x H x W predicted (cos 2 theta, sin 2 theta), ``targets`` 3 x H x W target
    (pos, cos, sin) maps. Returns ``angle_magnitude``: the mean length of the predicted (cos, sin)
    vector (targets have length 1; near 0 means the heads predict no angle, and the post-processed
    angle is then set by the heads' biases: the same angle everywhere), and ``angle_error_deg``:
    the mean difference between the predicted and the target grasp angle (0-90 deg; 45 is chance).
    With ``slots`` (4 K x H x W label slots per image, :func:`graspbench.learning.grasp_maps.label_slots`)
    also ``angle_error_nearest_deg``: the mean difference to the nearest of the labels covering
    each pixel (the target's angle is only the last one drawn there; a network that picks another
    label's grasp is right by this figure and wrong by the first).
    """
    mags, errs, near = [], [], []
    for n, (m, y) in enumerate(zip(maps, targets)):
        inside = y[0] > 0
        if not inside.any():
            continue
        c, s = m[0][inside], m[1][inside]
        mags.append(np.hypot(c, s))
        errs.append(_doubled_angle_error_deg(c, s, y[1][inside], y[2][inside]))
        if slots is not None:
            cs, ss, _, valid = np.split(slots[n], 4)
            e = _doubled_angle_error_deg(c[None], s[None], cs[:, inside], ss[:, inside])
            near.append(np.where(valid[:, inside] > 0, e, np.inf).min(axis=0))
    out = {"angle_magnitude": None, "angle_error_deg": None}
    if mags:
        out = {"angle_magnitude": round(float(np.concatenate(mags).mean()), 4),
               "angle_error_deg": round(float(np.concatenate(errs).mean()), 2)}
    if slots is not None:
        out["angle_error_nearest_deg"] = round(float(np.concatenate(near).mean()), 2) if near else None
    return out


def rectangle_metrics(preds, truths, angles: dict[str, Any] | None = None) -> dict[str, Any]:
    acc = accuracy(preds, truths) if preds else None
    return {"images": len(preds), "accuracy": acc, "top_k": 1, "iou_threshold": IOU_THRESHOLD,
            "angle_threshold_deg": round(math.degrees(ANGLE_THRESHOLD), 9), **(angles or {})}


# ------------------------------------------------------------------------------------------ training


#: Training precisions: float32, or float32 weights with a bfloat16 autocast of the forward pass
#: (torch.autocast; the losses and the optimiser stay float32).
PRECISIONS = ("float32", "bfloat16")

#: Optimisers: Adam (the networks' own weight decay), or AdamW (decoupled weight decay).
OPTIMIZERS = ("adam", "adamw")

#: AdamW's decoupled weight decay (PyTorch's default).
ADAMW_WEIGHT_DECAY = 0.01


def _gradients_finite(net) -> bool:
    """Whether every gradient of ``net`` is finite (a bfloat16 forward pass can overflow)."""
    torch = require_torch()
    grads = [p.grad for p in net.parameters() if p.grad is not None]
    return not grads or bool(torch.stack([torch.isfinite(g).all() for g in grads]).all())


class _TrainBatches:
    """The training batches, by key (epoch, position): batch ``b`` of epoch ``e`` is the samples of
    positions ``b * batch_size`` on of the epoch's order, with their zooms and turns, all drawn from
    ``default_rng([seed, e])`` (:meth:`draws`; :func:`make_sample`, :func:`patch_sample`). A batch
    depends on its key only, so batches made in loader processes equal those made inline."""

    def __init__(self, ds, train_idx, batch_size: int, seed: int, augment: bool, net, size: int, patches: bool,
                 objects: bool, slots: int, frame: NetFrame):
        self.ds, self.train_idx, self.batch_size, self.seed, self.augment = ds, train_idx, batch_size, seed, augment
        self.net = net if patches else None  # a patch network cuts its patches with its own window
        self.channels, self.size, self.patches, self.objects, self.slots = net.spec.channels, size, patches, objects, slots
        self.frame = frame
        self._draws: tuple[int, Any] | None = None

    def draws(self, epoch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(order, quarter turns, zooms) of the epoch's training scenes."""
        if self._draws is None or self._draws[0] != epoch:
            n = len(self.train_idx)
            rng = np.random.default_rng([self.seed, epoch])
            order, rots, zooms = rng.permutation(n), rng.integers(0, 4, size=n), rng.uniform(*ZOOM_RANGE, size=n)
            if not self.augment:
                rots, zooms = np.zeros(n, int), np.ones(n)
            self._draws = (epoch, (order, rots, zooms))
        return self._draws[1]

    def __getitem__(self, key: tuple[int, int]):
        torch = require_torch()
        epoch, b = key
        order, rots, zooms = self.draws(epoch)
        xs, ys = [], []
        for j in order[b * self.batch_size:(b + 1) * self.batch_size]:
            sc = self.ds[self.train_idx[j]]
            if self.patches:
                x, y = patch_sample(sc.depth, sc.rgb, sc.grasps, self.net, self.size, float(zooms[j]), int(rots[j]),
                                    np.random.default_rng([self.seed, epoch, int(j)]))
            else:
                x, y, _ = make_sample(sc.depth, sc.rgb, sc.grasps, self.channels, self.size, float(zooms[j]),
                                      int(rots[j]), objects=self.objects, slots=self.slots, frame=self.frame)
                x, y = x[None], y[None]
            xs.append(x)
            ys.append(y)
        return torch.from_numpy(np.concatenate(xs)), torch.from_numpy(np.concatenate(ys))


class _EpochKeys:
    """The keys of one epoch's batches, in order (a loader's sampler; ``epoch`` set before each pass)."""

    def __init__(self, steps: int):
        self.steps, self.epoch = steps, 0

    def __iter__(self):
        return iter([(self.epoch, b) for b in range(self.steps)])

    def __len__(self) -> int:
        return self.steps


def _loader_init(_worker: int) -> None:
    import cv2

    cv2.setNumThreads(1)  # a loader process decodes on its own core (a fresh process: no pool inherited)


class _Loader:
    """The batches of each epoch in order: made inline (``workers`` 0) or by that many loader
    processes, two batches ahead each, while the network trains. The processes are started once
    (spawned, not forked: a fork inherits other threads' locks, OpenCV's pool among them) and
    ended by :meth:`close`."""

    def __init__(self, batches: _TrainBatches, steps: int, workers: int):
        self.batches, self.keys, self.loader = batches, _EpochKeys(steps), None
        if workers > 0:
            torch = require_torch()
            import multiprocessing

            self.loader = torch.utils.data.DataLoader(
                batches, batch_size=None, sampler=self.keys, num_workers=workers, prefetch_factor=2,
                persistent_workers=True, worker_init_fn=_loader_init,
                multiprocessing_context=multiprocessing.get_context("spawn"))

    def epoch(self, epoch: int):
        self.keys.epoch = epoch
        if self.loader is None:
            return (self.batches[key] for key in self.keys)
        return self._loaded()

    def _loaded(self):
        try:
            yield from self.loader
        except GraspbenchError as exc:  # torch re-raises it with the loader's traceback; its last line is the error
            last, prefix = str(exc).strip().splitlines()[-1], type(exc).__name__ + ": "  # "module.Class: message"
            raise type(exc)(last[last.find(prefix) + len(prefix):] if prefix in last else last) from None

    def close(self) -> None:
        it = getattr(self.loader, "_iterator", None)
        if it is not None:
            it._shutdown_workers()
        self.loader = None


def _git() -> dict[str, Any]:
    from graspbench._io import git_state

    return git_state(Path(__file__).resolve().parents[1])


def save_torch_file(obj: dict, path: Path) -> None:
    """``torch.save`` of ``obj`` to ``path``, whole or not at all (:func:`graspbench._io.atomic_write`)."""
    torch = require_torch()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: torch.save(obj, f))


def torch_file(path: str | os.PathLike, error: type[GraspbenchError], what: str) -> Any:
    """``torch.load`` of a file of plain types on the CPU; ``error`` (one line) when the file is
    missing or unreadable, ``what`` naming the kind of file in the message."""
    torch = require_torch()
    p = Path(path)
    if not p.is_file():
        raise error(f"no {what} at {p}")
    try:
        return torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise error(f"{p} is not a readable {what} file ({type(exc).__name__}: {_first_line(exc)})") from None


def _read_init(init: str | os.PathLike) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the weights, what they are) of a fine-tuning start: a weights file of ``graspbench
    export-weights`` or a training checkpoint; ``info`` holds the file's name, sha256, net,
    epoch and datasets. One-line TrainingError for a missing or foreign file."""
    p = Path(init)
    w = torch_file(p, TrainingError, "weights")
    if isinstance(w, dict) and w.get("format") == CHECKPOINT_FORMAT:
        w = check_checkpoint(w, p)
    if not (isinstance(w, dict) and all(k in w for k in ("net", "input_spec", "state_dict", "epoch"))):
        raise TrainingError(f"--init {p}: neither a graspbench weights file nor a training checkpoint")
    from graspbench.renamed import current_net_name

    w = {**w, "net": current_net_name(w["net"])}  # a file written under a network's old name
    if w.get("dtype") == "int8":
        raise TrainingError(f"--init {p}: an int8 weights file; start from a float32 or float16 export "
                            f"(export-weights without --int8) or the checkpoint")
    trained = w.get("trained", {}).get("dataset") or w.get("dataset") or {}
    info = {"file": p.name, "sha256": hashlib.sha256(p.read_bytes()).hexdigest(), "net": w["net"],
            "epoch": None if w["epoch"] is None else int(w["epoch"]), "dataset": trained.get("name"), "dataset_hash": trained.get("hash")}
    return w, info


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """A checkpoint written by :func:`train`, on the CPU (a TrainingError if it is not one)."""
    return check_checkpoint(torch_file(path, TrainingError, "checkpoint"), path)


def check_checkpoint(ck: Any, path: str | os.PathLike) -> dict[str, Any]:
    """``ck`` (loaded from ``path``) if it is a checkpoint this graspbench reads, else a TrainingError."""
    p = Path(path)
    if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
        raise TrainingError(f"{p} is not a graspbench checkpoint")
    if ck.get("format_version") != CHECKPOINT_VERSION:
        raise TrainingError(f"{p}: checkpoint version {ck.get('format_version')!r}, this graspbench reads "
                            f"{CHECKPOINT_VERSION}")
    from graspbench.renamed import current_net_name

    return {**ck, "net": current_net_name(ck["net"])} if "net" in ck else ck


def net_from_checkpoint(ck: dict[str, Any], device: str = "cpu"):
    """The checkpoint's network with its weights, in eval mode, on ``device``."""
    from graspbench.learning.nets import build_net

    spec = ck["input_spec"]
    net = build_net(ck["net"], channels=spec["channels"], size=spec["size"])
    net.load_state_dict(ck["state_dict"])
    return net.to(device).eval()


def train(net_name: str, data_dir: str | os.PathLike | list[str | os.PathLike], out_ckpt: str | os.PathLike, epochs: int,
          batch_size: int = 8, lr: float = 1e-3, device: str = "cpu", resume: bool = False, seed: int = 0,
          val_split: str = "val", progress: bool = True, max_steps: int | None = None,
          input_size: int | None = None, augment: bool = True,
          init: str | os.PathLike | None = None, map_loss: str = "full", frame: str = "square",
          precision: str = "float32", channels_last: bool = False, loader_workers: int = 0,
          optimizer: str = "adam") -> dict[str, Any]:
    """Train ``net_name`` on the train split of ``data_dir`` (a dataset folder, or a list of them read
    as one: their train scenes train, their ``val_split`` scenes validate) for ``epochs`` epochs (in all, counting
    those of a resumed checkpoint), writing ``out_ckpt`` after every epoch. ``input_size``
    overrides the network's design size (a positive multiple of its ``spec.multiple``; small for
    tests); ``resume=True`` continues from ``out_ckpt`` when it exists (refusing one of another net,
    dataset or input size) and starts afresh when it does not; ``augment=False`` trains on the
    unaugmented samples (zoom 1, no rotation); ``init`` starts from the weights of a weights file
    or checkpoint of the same network and input size (fine-tuning; the optimiser starts afresh; its
    file name, sha256, epoch and datasets are recorded, and a resumed run must name the same
    file). ``map_loss``: one of :data:`~graspbench.learning.nets.base.MAP_LOSSES` (module docstring; a
    net with a loss of its own takes "full" only). ``frame``: the network frame the images are cropped
    to, "square" or "native" (:mod:`graspbench.learning.net_frame`; the exported weights record it).
    ``precision``: one of :data:`PRECISIONS` (validation runs in float32 either way);
    ``channels_last``: the network and its batches in the channels-last memory format (faster
    convolutions on the CPU; the weights differ from a contiguous run's by rounding only); both are
    part of the run (a resume must keep them). ``loader_workers``: processes that make the batches
    while the network trains (0: inline); the batches, and so the weights, do not depend on it.
    ``optimizer``: one of :data:`OPTIMIZERS` (a resume must keep it).
    Returns a summary (net, epochs, steps, last loss, history, checkpoint path)."""
    torch = require_torch()
    from graspbench.learning.nets import build_net, net_info
    from graspbench.learning.nets.base import MAP_LOSSES, NEAREST_SLOTS, SLOT_LOSSES, GraspNet

    if epochs < 1 or batch_size < 1:
        raise TrainingError(f"epochs and batch size must be >= 1 (got {epochs}, {batch_size})")
    if precision not in PRECISIONS:
        raise TrainingError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if optimizer not in OPTIMIZERS:
        raise TrainingError(f"optimizer must be one of {', '.join(OPTIMIZERS)}, got {optimizer!r}")
    if loader_workers < 0:
        raise TrainingError(f"loader workers must be >= 0 (got {loader_workers})")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise TrainingError(f"device {device!r} asked for, but torch sees no CUDA device")
    info = net_info(net_name)
    if map_loss not in MAP_LOSSES:
        raise TrainingError(f"map loss must be one of {', '.join(MAP_LOSSES)}, got {map_loss!r}")
    if map_loss != "full" and info.cls.compute_loss is not GraspNet.compute_loss:
        raise TrainingError(f"{net_name} has a loss of its own: map loss {map_loss!r} applies to the four-map "
                            f"networks' loss only")
    dirs = _data_dirs(data_dir)
    ds = _Datasets(dirs)
    dhash = ds.hash
    out = Path(out_ckpt)
    train_idx = split_indices(ds, "train")
    if not train_idx:
        raise TrainingError(f"{', '.join(map(str, dirs))}: no train scene with a positive grasp label")
    val_idx = split_indices(ds, val_split) if val_split else []

    ck = None
    if resume and out.is_file():
        ck = load_checkpoint(out)
        if ck["net"] != net_name:
            raise TrainingError(f"{out} is a checkpoint of {ck['net']!r}, not {net_name!r}: not resuming")
        if ck["dataset"]["hash"] != dhash:
            raise TrainingError(f"{out} was trained on another dataset (hash {ck['dataset']['hash'][:12]}, "
                                f"{ds.name} is {dhash[:12]}): not resuming")
        size = int(ck["input_spec"]["size"])
        was = ck["config"]
        for key, now in (("seed", seed), ("batch_size", batch_size), ("max_steps", max_steps), ("augment", augment),
                         ("val_split", val_split), ("map_loss", map_loss), ("frame", frame), ("precision", precision),
                         ("channels_last", channels_last), ("optimizer", optimizer)):
            # the defaults before the options
            then = was.get(key, {"map_loss": "full", "frame": "square", "precision": "float32",
                                 "channels_last": False, "optimizer": "adam"}.get(key))
            if then != now:
                raise TrainingError(f"{out} was trained with {key} {then!r}, not {now!r}: not resuming "
                                    f"(the run would not be the one it continues)")
        if input_size is not None and int(input_size) != size:
            raise TrainingError(f"{out} was trained at {size} px, not {input_size}: not resuming")
    else:
        size = int(input_size or info.input_size)

    init_w, init_info = _read_init(init) if init is not None else (None, None)
    if ck is not None and ck["config"].get("init") != init_info:
        raise TrainingError(f"{out} was started from {(ck['config'].get('init') or {}).get('file', 'random weights')}, "
                            f"not {(init_info or {}).get('file', 'random weights')}: not resuming")
    try:
        net_frame = NetFrame(frame)
    except ValueError as exc:
        raise TrainingError(str(exc)) from None
    torch.manual_seed(seed)
    net = build_net(net_name, size=size)
    m = net.spec.multiple
    if size < m or size % m:
        raise TrainingError(f"{net_name}: input size {size} px is not a positive multiple of {m}")
    if init_w is not None and ck is None:
        w = init_w
        if w["net"] != net_name or int(w["input_spec"]["size"]) != size:
            raise TrainingError(f"--init {init}: holds {w['net']!r} weights at {w['input_spec']['size']} px, not "
                                f"{net_name!r} at {size} px")
        net.load_state_dict(w["state_dict"])
    net.to(device).train()
    if channels_last:
        net.to(memory_format=torch.channels_last)
    device_type = "cuda" if device.startswith("cuda") else "cpu"
    if optimizer == "adamw":
        opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=ADAMW_WEIGHT_DECAY)
    else:
        opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=getattr(net, "weight_decay", 0.0))
    patches = getattr(net, "family", "maps") == "patches"
    if patches and net_frame != SQUARE:
        raise TrainingError(f"{net_name} cuts its patches from graspbench's square frame; --frame {frame} is for "
                            f"grasp-map networks")
    objects = bool(getattr(net, "object_targets", False))
    slots = NEAREST_SLOTS if map_loss in SLOT_LOSSES else 0
    history: list[dict[str, Any]] = []
    best: dict[str, Any] | None = None  # the epoch of highest validation accuracy and its weights
    start_epoch, step = 0, 0
    if ck is not None:
        net.load_state_dict(ck["state_dict"])
        opt.load_state_dict(ck["optimizer"])
        start_epoch, step, history = int(ck["epoch"]), int(ck["step"]), list(ck["history"])
        best = ck.get("best")
        torch.set_rng_state(ck["rng"]["torch"])
        if device.startswith("cuda") and ck["rng"].get("cuda"):
            torch.cuda.set_rng_state_all(ck["rng"]["cuda"])

    n = len(train_idx)
    steps_per_epoch = math.ceil(n / batch_size)
    if max_steps is not None:
        steps_per_epoch = max(1, min(steps_per_epoch, int(max_steps)))
    spec = {"channels": net.spec.channels, "size": size, "multiple": m}
    config = {"batch_size": batch_size, "lr": lr, "seed": seed, "augment": augment, "val_split": val_split,
              "max_steps": max_steps, "device": device, "init": init_info, "map_loss": map_loss, "frame": frame,
              "precision": precision, "channels_last": channels_last, "optimizer": optimizer}
    git = _git()

    def checkpoint(epoch: int) -> None:
        rng = {"torch": torch.get_rng_state()}
        if device.startswith("cuda"):
            rng["cuda"] = torch.cuda.get_rng_state_all()
        save_torch_file({
            "format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, "net": net_name, "input_spec": spec,
            "frame": net_frame.to_dict(),
            "state_dict": {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()},
            "optimizer": opt.state_dict(), "epoch": epoch, "step": step, "epochs": epochs, "rng": rng,
            "dataset": {"path": [str(d.resolve()) for d in dirs], "name": ds.name, "hash": dhash,
                        "parts": [{"name": p.meta.name, "hash": h} for p, h in zip(ds.parts, ds.hashes)]},
            "git": git, "config": config, "history": history, "best": best, "torch": str(torch.__version__)}, out)

    from tqdm import tqdm

    bar = tqdm(total=epochs * steps_per_epoch, initial=min(start_epoch, epochs) * steps_per_epoch,
               desc=f"train {net_name}", unit="batch", disable=not progress, file=sys.stderr, dynamic_ncols=True)
    loss_value = float("nan")
    batches = _TrainBatches(ds, train_idx, batch_size, seed, augment, net, size, patches, objects, slots, net_frame)
    loader = _Loader(batches, steps_per_epoch, loader_workers if start_epoch < epochs else 0)
    try:
        for epoch in range(start_epoch, epochs):
            t0 = time.perf_counter()
            losses, skipped = [], 0
            for xb, yb in loader.epoch(epoch):
                xb, yb = xb.to(device), yb.to(device)
                if channels_last:
                    xb = xb.contiguous(memory_format=torch.channels_last)
                if not len(xb):  # a patch batch whose scenes lost every rectangle to the zoom
                    bar.update(1)
                    continue
                opt.zero_grad(set_to_none=True)
                # nets with a loss of their own take no map_loss (refused above unless "full")
                with torch.autocast(device_type, dtype=torch.bfloat16, enabled=precision == "bfloat16"):
                    loss, _ = net.compute_loss(xb, yb, map_loss) if map_loss != "full" else net.compute_loss(xb, yb)
                loss.backward()
                loss_value = float(loss.detach())
                if not (math.isfinite(loss_value) and _gradients_finite(net)):
                    skipped += 1  # the weights keep their last finite values: no step
                    bar.update(1)
                    continue
                opt.step()
                step += 1
                losses.append(loss_value)
                bar.set_postfix(epoch=f"{epoch + 1}/{epochs}", loss=f"{loss_value:.4f}")
                bar.update(1)
            if skipped and not losses:
                raise TrainingError(f"epoch {epoch + 1}: the loss or its gradient was not finite in every one of its "
                                    f"{skipped} batches; {out} holds epoch {epoch} (a lower --lr, or float32, may train)")
            rng_state = torch.get_rng_state()  # validation draws nothing, but keep the stream exact
            val = validate(net, ds, val_idx, size, device, net_frame) if val_idx else None
            torch.set_rng_state(rng_state)
            history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)) if losses else float("nan"),
                            "steps": len(losses),
                            "seconds": time.perf_counter() - t0, "images": int(min(n, steps_per_epoch * batch_size)),
                            "loader_workers": loader_workers, "nonfinite_batches": skipped,
                            "val": val})
            if val is not None and val["accuracy"] is not None and (best is None or val["accuracy"] > best["val"]["accuracy"]):
                best = {"epoch": epoch + 1, "val": val,
                        "state_dict": {k: v.detach().cpu().contiguous().clone() for k, v in net.state_dict().items()}}
            checkpoint(epoch + 1)
    finally:
        loader.close()
        bar.close()
    return {"net": net_name, "checkpoint": str(out), "epochs": len(history), "steps": step, "last_loss": loss_value,
            "train_scenes": n, "val_scenes": len(val_idx), "input_size": size, "dataset_hash": dhash,
            "history": history}
