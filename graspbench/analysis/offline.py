"""Offline evaluation of a grasp-map network: the rectangle metric on a dataset split (needs torch).

The top-1 grasp of every scene of a split (with at least one positive label) against its
positive rectangles, in the network's input frame (the same crop and resize as training's
validation, :mod:`graspbench.learning.net_frame`), by the rectangle metric (IoU > 0.25 and angle within
30 deg) and the DCSFC-Grasp paper's Table 2 sweeps (IoU 0.20-0.40, angle 10-30 deg).
"""

from __future__ import annotations

import os
from typing import Any

from graspbench.errors import require_torch
from graspbench.learning.rectangles import sweep
from graspbench.learning.training import TrainingError, rectangle_metrics, predict_split, split_indices, dataset_hash


def evaluate_offline(ckpt: str | os.PathLike, data_dir: str | os.PathLike, split: str = "test",
                     device: str = "cpu", angle_net: str | os.PathLike | None = None,
                     coarse_angles: bool = False) -> dict[str, Any]:
    """The rectangle metric (top-1, IoU > 0.25, angle 30 deg) and the DCSFC-Grasp paper's Table 2 sweeps of the
    network of ``ckpt`` (a training checkpoint or a :mod:`graspbench.learning.weights` file) on the scenes
    of ``split`` that have a positive label. For Weng et al.'s cascade, ``ckpt`` is the detector's
    and ``angle_net`` Angle-Net's weights: each top-1 grasp then has the cascade's angle
    (:func:`graspbench.policies.learned.cascade_angles`); ``coarse_angles`` scores the coarse
    class angles instead (no ``angle_net``). The angle-head diagnostics are then None (they
    describe a network's angle maps, which are not what the cascade scores)."""
    from graspbench.learning.dataset import Dataset
    from graspbench.learning.weights import load_weights, net_from_weights

    torch = require_torch()
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise TrainingError(f"device {device!r} asked for, but torch sees no CUDA device")
    if not (device == "cpu" or device.startswith("cuda")):
        raise TrainingError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
    w = load_weights(ckpt)
    ds = Dataset(data_dir)
    net = net_from_weights(w, device)
    idx = split_indices(ds, split)
    if not idx:
        raise TrainingError(f"{data_dir}: no {split} scene with a positive grasp label")
    post = None
    if angle_net is not None or coarse_angles:
        from graspbench.policies.learned import cascade_angles

        if w["net"] != "cascade-detector":
            raise TrainingError(f"{ckpt} holds {w['net']!r} weights; the cascade's angles need the cascade-detector's")
        an = None
        if angle_net is not None:
            wa = load_weights(angle_net)
            if wa["net"] != "angle-net":
                raise TrainingError(f"{angle_net} holds {wa['net']!r} weights, not angle-net's")
            an = net_from_weights(wa, device)

        def post(x, grasps):
            return cascade_angles(an, x[None], [grasps])[0]
    from graspbench.learning.grasp_maps import MapConvention
    from graspbench.learning.net_frame import frame_of

    preds, truths, angles = predict_split(net, ds, idx, int(w["input_spec"]["size"]), device, post,
                                          frame=frame_of(w), convention=MapConvention.of(w))
    if post is not None:  # the diagnostics describe the detector's maps, not the angles scored
        angles = {"angle_magnitude": None, "angle_error_deg": None, "angle_error_nearest_deg": None}
    trained = w.get("dataset") or w.get("trained", {}).get("dataset") or {}
    here = dataset_hash(data_dir)
    trained_on = here == trained.get("hash") or any(here == p.get("hash") for p in trained.get("parts", []))
    out = {"checkpoint": str(ckpt), "net": w["net"], "data": str(data_dir), "split": split,
           **rectangle_metrics(preds, truths, angles), "sweep": sweep(preds, truths),
           "no_prediction": sum(1 for p in preds if not p),
           "trained_on_this_dataset": bool(trained_on),
           "checkpoint_epoch": w["epoch"],
           "angles": "cascade, refined" if angle_net is not None else "cascade, coarse" if coarse_angles else "network"}
    return out
