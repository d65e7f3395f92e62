"""Trained weights of a grasp-map network: the small file a learned policy loads (needs torch).

``graspbench export-weights --ckpt CKPT --out FILE`` turns a training checkpoint
(:func:`graspbench.training.train`) into a weights file: the network's state dict without the
optimiser, the input spec, and where the weights came from. The ones graspbench ships, in
``graspbench/trained/`` (``make weights`` rebuilds them), are what the policies ``ggcnn``,
``ggcnn2`` and ``grconvnet`` load by default.

File (``torch.save`` of plain types, loaded with ``weights_only=True``): ``format``
("graspbench-weights"), ``format_version``, ``net`` (registry name), ``input_spec`` (channels,
size, multiple), ``state_dict`` (CPU; floating tensors as ``dtype``: "float32", or "float16" where
``--half`` halved the file), ``epoch`` (the epoch whose weights these are),
``pick`` ("best": the epoch of highest validation accuracy; "last": the final epoch), ``val``
(that epoch's validation metrics), ``trained`` (epochs and optimiser steps run, dataset name and
hash, git commit, training config, per-epoch loss / seconds / validation accuracy, torch
version; ``planned_epochs``, the run's ``--epochs``, exceeds ``epochs`` for a run stopped early). No machine-local path is stored.

:func:`load_weights` reads a weights file or a training checkpoint alike.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from graspbench.errors import GraspbenchError

WEIGHTS_FORMAT = "graspbench-weights"
WEIGHTS_VERSION = 1
TRAINED_DIR = Path(__file__).resolve().parent / "trained"


class WeightsError(GraspbenchError):
    """A weights file that is missing, unreadable or not of the network asked for."""


def export_weights(ckpt: str | os.PathLike, out: str | os.PathLike, pick: str = "best",
                   dtype: str = "float32") -> dict[str, Any]:
    """Write the weights of checkpoint ``ckpt`` to ``out``: those of its best-validation epoch
    (``pick="best"``) or of its last (``"last"``), their floating tensors stored as ``dtype``
    ("float32", or "float16" for half the file: a network loads them into its float32
    parameters, so it computes on the rounded weights). Returns the file's metadata (no state dict)."""
    from graspbench.training import _save_atomic, _torch, load_checkpoint

    torch = _torch()
    if dtype not in ("float32", "float16"):
        raise WeightsError(f"dtype must be 'float32' or 'float16', got {dtype!r}")
    store = getattr(torch, dtype)
    ck = load_checkpoint(ckpt)
    if pick == "best":
        best = ck.get("best")
        if not best:
            raise WeightsError(f"{ckpt}: no epoch was validated (a dataset without val scenes?); use --pick last")
        state, epoch, val = best["state_dict"], int(best["epoch"]), best["val"]
    elif pick == "last":
        state, epoch = ck["state_dict"], int(ck["epoch"])
        val = ck["history"][-1]["val"] if ck["history"] else None
    else:
        raise WeightsError(f"pick must be 'best' or 'last', got {pick!r}")
    history = [{"epoch": h["epoch"], "loss": round(float(h["loss"]), 6), "seconds": round(float(h["seconds"]), 1),
                "val_accuracy": None if h.get("val") is None else h["val"]["accuracy"]} for h in ck["history"]]
    meta = {"format": WEIGHTS_FORMAT, "format_version": WEIGHTS_VERSION, "net": ck["net"],
            "input_spec": dict(ck["input_spec"]), "epoch": epoch, "pick": pick, "val": val, "dtype": dtype,
            "trained": {"epochs": int(ck["epoch"]), "planned_epochs": int(ck["epochs"]), "steps": int(ck["step"]),
                        "dataset": {"name": ck["dataset"]["name"], "hash": ck["dataset"]["hash"],
                                    "parts": ck["dataset"].get("parts", [])},
                        "git": ck["git"], "config": ck["config"], "history": history, "torch": ck["torch"]}}
    _save_atomic({**meta, "state_dict": {k: v.detach().to(store).cpu().clone() if v.is_floating_point()
                                         else v.cpu().clone() for k, v in state.items()}}, Path(out))
    return meta


def load_weights(path: str | os.PathLike) -> dict[str, Any]:
    """A weights file (or a training checkpoint) as a dict with at least ``net``, ``input_spec``
    and ``state_dict``; a one-line WeightsError when it is neither."""
    from graspbench.training import CHECKPOINT_FORMAT, TrainingError, check_checkpoint, torch_file

    p = Path(path)
    w = torch_file(p, WeightsError, "weights")
    if isinstance(w, dict) and w.get("format") == CHECKPOINT_FORMAT:
        try:
            return check_checkpoint(w, p)
        except TrainingError as exc:
            raise WeightsError(str(exc)) from None
    if not isinstance(w, dict) or w.get("format") != WEIGHTS_FORMAT:
        raise WeightsError(f"{p} is neither a graspbench weights file nor a training checkpoint")
    if w.get("format_version") != WEIGHTS_VERSION:
        raise WeightsError(f"{p}: weights version {w.get('format_version')!r}, this graspbench reads {WEIGHTS_VERSION}")
    missing = [k for k in ("net", "input_spec", "state_dict", "epoch") if k not in w]
    if missing:
        raise WeightsError(f"{p}: a damaged weights file (no {', '.join(missing)})")
    return w


def net_from_weights(w: dict[str, Any], device: str = "cpu"):
    """The network of a :func:`load_weights` dict, its weights loaded, in eval mode on ``device``."""
    from graspbench.nets import build_net

    spec = w["input_spec"]
    net = build_net(w["net"], channels=spec["channels"], size=spec["size"])
    try:
        net.load_state_dict(w["state_dict"])
    except RuntimeError as exc:
        raise WeightsError(f"weights do not fit network {w['net']!r}: {str(exc).splitlines()[0]}") from None
    return net.to(device).eval()
