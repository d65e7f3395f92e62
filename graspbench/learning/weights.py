"""Trained weights of a grasp-map network: the small file a learned policy loads (needs torch).

``graspbench export-weights --ckpt CKPT --out FILE`` turns a training checkpoint
(:func:`graspbench.learning.training.train`) into a weights file: the network's state dict without the
optimiser, the input spec, and where the weights came from. The ones graspbench ships, in
``graspbench/trained/`` (``make weights`` rebuilds them), are what the built-in learned
policies (:data:`graspbench.policies.registry.LEARNED`) load by default.

File (``torch.save`` of plain types, loaded with ``weights_only=True``): ``format``
("graspbench-weights"), ``format_version``, ``net`` (registry name), ``input_spec`` (channels,
size, multiple), ``frame`` (the network frame the network was trained in:
:func:`graspbench.learning.net_frame.frame_of`; absent in older files, which are "square"),
``view`` (the view the weights expect, "topdown" or "camera", where ``--view`` recorded one:
:func:`graspbench.learning.virtual_view.view_of`), ``maps`` (only in imported files:
:class:`graspbench.learning.grasp_maps.MapConvention`),
``provenance`` (only in imported files: :mod:`graspbench.learning.import_weights`), ``state_dict`` (CPU; floating tensors as ``dtype``: "float32", or "float16" where
``--half`` halved the file, or "int8" where ``--int8`` quartered it: see below), ``epoch`` (the epoch whose weights these are),
``pick`` ("best": the epoch of highest validation accuracy; "last": the final epoch), ``val``
(that epoch's validation metrics), ``trained`` (epochs and optimiser steps run, dataset name and
hash, git commit, training config, per-epoch loss / seconds / validation accuracy (and, in files
exported since it was recorded, the angle heads' validation error and magnitude), torch
version; ``planned_epochs``, the run's ``--epochs``, exceeds ``epochs`` for a run stopped early). No machine-local path is stored.

"int8" files (``format_version`` 2, which a graspbench that reads only version 1 refuses): each
floating tensor of two or more dimensions (convolution and linear weights, and the like) is
stored as int8 ``q`` with one float32 scale per slice of its first dimension (a convolution's or
linear layer's output channels, a transposed convolution's input channels) in ``scales``, the
value being ``q * scale`` with ``scale = max |w| / 127`` over the slice (symmetric, round to
nearest); the other floating tensors (biases, normalisation) stay float32. :func:`load_weights`
returns such a file with its state dict already float32 (``q * scale``); ``train --init``
refuses one (fine-tuning starts from a float32 or float16 export or a checkpoint).

:func:`load_weights` reads a weights file or a training checkpoint alike.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from graspbench.errors import GraspbenchError
from graspbench.renamed import current_net_name

WEIGHTS_FORMAT = "graspbench-weights"
WEIGHTS_VERSION = 1
WEIGHTS_VERSION_INT8 = 2  # the version of an int8 file (module docstring)
DTYPES = ("float32", "float16", "int8")
TRAINED_DIR = Path(__file__).resolve().parents[1] / "trained"


class WeightsError(GraspbenchError):
    """A weights file that is missing, unreadable or not of the network asked for."""


def export_weights(ckpt: str | os.PathLike, out: str | os.PathLike, pick: str = "best",
                   dtype: str = "float32", view: str | None = None) -> dict[str, Any]:
    """Write the weights of checkpoint ``ckpt`` to ``out``: those of its best-validation epoch
    (``pick="best"``) or of its last (``"last"``), their floating tensors stored as ``dtype``
    ("float32"; "float16" for half the file; "int8" for about a quarter, per-channel scaled as
    the module docstring says: a network loads them into its float32 parameters, so it computes
    on the rounded weights). ``view``: the view the weights expect, recorded for the policies
    ("topdown" or "camera": :mod:`graspbench.learning.virtual_view`; None records none). Returns
    the file's metadata (no state dict)."""
    from graspbench.errors import require_torch
    from graspbench.learning.training import save_torch_file, load_checkpoint

    torch = require_torch()
    if view is not None and view not in ("topdown", "camera"):
        raise WeightsError(f"view must be 'topdown' or 'camera', got {view!r}")
    if dtype not in DTYPES:
        raise WeightsError(f"dtype must be one of {', '.join(repr(d) for d in DTYPES)}, got {dtype!r}")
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
                "val_accuracy": None if h.get("val") is None else h["val"]["accuracy"],
                **{f"val_{k}": h["val"][k] for k in ("angle_error_deg", "angle_magnitude") if k in (h.get("val") or {})}}
               for h in ck["history"]]
    meta = {"format": WEIGHTS_FORMAT, "format_version": WEIGHTS_VERSION_INT8 if dtype == "int8" else WEIGHTS_VERSION,
            "net": ck["net"],
            "input_spec": dict(ck["input_spec"]), "frame": dict(ck.get("frame") or {"kind": "square"}),
            **({} if view is None else {"view": view}), "epoch": epoch, "pick": pick, "val": val, "dtype": dtype,
            "trained": {"epochs": int(ck["epoch"]), "planned_epochs": int(ck["epochs"]), "steps": int(ck["step"]),
                        "dataset": {"name": ck["dataset"]["name"], "hash": ck["dataset"]["hash"],
                                    "parts": ck["dataset"].get("parts", [])},
                        "git": ck["git"], "config": ck["config"], "history": history, "torch": ck["torch"]}}
    extra: dict[str, Any] = {}
    if dtype == "int8":
        stored, extra["scales"] = _quantise(torch, state)
    else:
        store = getattr(torch, dtype)
        stored = {k: v.detach().to(store).cpu().clone() if v.is_floating_point() else v.cpu().clone()
                  for k, v in state.items()}
    save_torch_file({**meta, **extra, "state_dict": stored}, Path(out))
    return meta


def _quantise(torch, state: dict) -> tuple[dict, dict]:
    """(state dict, scales) of an int8 file (module docstring)."""
    stored, scales = {}, {}
    for k, v in state.items():
        v = v.detach().cpu()
        if v.is_floating_point() and v.dim() >= 2:
            w = v.float()
            scale = w.abs().flatten(1).amax(dim=1) / 127.0
            scale = torch.where(scale > 0, scale, torch.ones_like(scale))  # an all-zero channel stays 0
            shape = (-1,) + (1,) * (w.dim() - 1)
            stored[k] = torch.round(w / scale.view(shape)).clamp(-127, 127).to(torch.int8)
            scales[k] = scale
        else:
            stored[k] = v.float().clone() if v.is_floating_point() else v.clone()
    return stored, scales


def _dequantise(torch, w: dict[str, Any], p: Path) -> dict[str, Any]:
    """An int8 file's dict with its state dict as float32 (``q * scale``)."""
    scales, state = w.get("scales"), dict(w["state_dict"])
    if not isinstance(scales, dict):
        raise WeightsError(f"{p}: a damaged int8 weights file (no scales)")
    quantised = {k for k, v in state.items() if isinstance(v, torch.Tensor) and v.dtype == torch.int8}
    if quantised != set(scales):
        raise WeightsError(f"{p}: a damaged int8 weights file (its int8 tensors and its scales differ)")
    for k, scale in scales.items():
        q = state[k]
        if not isinstance(scale, torch.Tensor) or scale.shape != q.shape[:1]:
            raise WeightsError(f"{p}: a damaged int8 weights file ({k!r} does not match its scales)")
        state[k] = q.float() * scale.float().view((-1,) + (1,) * (q.dim() - 1))
    return {**w, "state_dict": state}


def load_weights(path: str | os.PathLike) -> dict[str, Any]:
    """A weights file (or a training checkpoint) as a dict with at least ``net``, ``input_spec``
    and ``state_dict``; a one-line WeightsError when it is neither."""
    from graspbench.learning.training import CHECKPOINT_FORMAT, TrainingError, check_checkpoint, torch_file

    p = Path(path)
    w = torch_file(p, WeightsError, "weights")
    if isinstance(w, dict) and w.get("format") == CHECKPOINT_FORMAT:
        try:
            return check_checkpoint(w, p)
        except TrainingError as exc:
            raise WeightsError(str(exc)) from None
    if not isinstance(w, dict) or w.get("format") != WEIGHTS_FORMAT:
        raise WeightsError(f"{p} is neither a graspbench weights file nor a training checkpoint")
    if w.get("format_version") not in (WEIGHTS_VERSION, WEIGHTS_VERSION_INT8):
        raise WeightsError(f"{p}: weights version {w.get('format_version')!r}, this graspbench reads "
                           f"{WEIGHTS_VERSION} and {WEIGHTS_VERSION_INT8}")
    missing = [k for k in ("net", "input_spec", "state_dict", "epoch") if k not in w]
    if missing:
        raise WeightsError(f"{p}: a damaged weights file (no {', '.join(missing)})")
    if (w.get("dtype") == "int8") != (w["format_version"] == WEIGHTS_VERSION_INT8):
        raise WeightsError(f"{p}: a damaged weights file (dtype {w.get('dtype')!r} in a version "
                           f"{w['format_version']} file)")
    w = {**w, "net": current_net_name(w["net"])}
    if w.get("dtype") == "int8":
        from graspbench.errors import require_torch

        return _dequantise(require_torch(), w, p)
    return w


def net_from_weights(w: dict[str, Any], device: str = "cpu"):
    """The network of a :func:`load_weights` dict, its weights loaded, in eval mode on ``device``."""
    from graspbench.learning.nets import build_net

    spec = w["input_spec"]
    net = build_net(w["net"], channels=spec["channels"], size=spec["size"])
    try:
        net.load_state_dict(w["state_dict"])
    except RuntimeError as exc:
        raise WeightsError(f"weights do not fit network {w['net']!r}: {str(exc).splitlines()[0]}") from None
    return net.to(device).eval()
