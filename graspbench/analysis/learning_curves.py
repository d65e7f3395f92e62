"""Learning curves of training checkpoints and weights files: a table and a picture.

``curve_rows`` reads the per-epoch record a checkpoint (``graspbench train``) or a weights file
(``graspbench export-weights``) carries: the mean training loss, the epoch's seconds, the
validation accuracy (rectangle metric, top-1) and, where recorded, the angle heads' mean error
on the validation labels (deg; 45 is chance) and their mean |(cos 2t, sin 2t)|. ``curves_markdown``
tabulates several; ``plot_curves`` draws them in three panels (loss, validation accuracy, angle
error) as a PNG (``graspbench curves``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from graspbench.errors import GraspbenchError

__all__ = ["Curve", "CurveError", "curve_rows", "curves_markdown", "plot_curves"]

#: The angle heads' mean error (deg) of a map that says nothing about the angle.
CHANCE_ANGLE_ERROR_DEG = 45.0


class CurveError(GraspbenchError, ValueError):
    """A file without a per-epoch record, or a bad request for curves."""


@dataclass(frozen=True)
class Curve:
    """One file's curve: ``label``, ``net``, ``best_epoch`` (the validated best, None where the
    file does not say) and ``rows``, one dict an epoch: epoch, loss, seconds, val_accuracy,
    angle_error_deg, angle_magnitude (None where not recorded)."""

    label: str
    net: str
    best_epoch: int | None
    rows: tuple[dict, ...]


def curve_rows(path: str | os.PathLike, label: str | None = None) -> Curve:
    """The learning curve of the checkpoint or weights file at ``path`` (needs torch)."""
    from graspbench.learning.weights import WeightsError, load_weights

    p = Path(path)
    try:
        ck = load_weights(p)
    except WeightsError as exc:
        raise CurveError(str(exc)) from None
    if "history" in ck:  # a training checkpoint
        history, best = ck["history"], (ck.get("best") or {}).get("epoch")
    else:  # a weights file: its training record
        history, best = (ck.get("trained") or {}).get("history", []), ck.get("epoch") if ck.get("pick") == "best" else None
    if not history:
        raise CurveError(f"{p}: no per-epoch record to draw")
    rows = []
    for h in history:
        val = h.get("val") or {}
        loss = float(h["loss"])
        rows.append({"epoch": int(h["epoch"]), "loss": loss if math.isfinite(loss) else None,
                     "seconds": float(h["seconds"]),
                     "val_accuracy": _get(h, val, "val_accuracy", "accuracy"),
                     "angle_error_deg": _get(h, val, "val_angle_error_deg", "angle_error_deg"),
                     "angle_magnitude": _get(h, val, "val_angle_magnitude", "angle_magnitude")})
    return Curve(label or p.stem, str(ck.get("net", "?")), None if best is None else int(best), tuple(rows))


def _get(h: dict, val: dict, flat: str, nested: str) -> float | None:
    v = h.get(flat, val.get(nested))
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def curves_markdown(curves: list[Curve]) -> str:
    """One row per file: epochs, hours, the best validation accuracy and its epoch, the last
    epoch's validation accuracy and angle error."""
    lines = ["| file | net | epochs | hours | best val (epoch) | last val | last angle error deg |",
             "|:---|:---|---:|---:|:---|---:|---:|"]
    for c in curves:
        vals = [(r["val_accuracy"], r["epoch"]) for r in c.rows if r["val_accuracy"] is not None]
        best = max(vals, key=lambda t: (t[0], -t[1])) if vals else None
        last = c.rows[-1]
        hours = sum(r["seconds"] for r in c.rows) / 3600
        lines.append(f"| {c.label} | {c.net} | {len(c.rows)} | {hours:.2f} | "
                     f"{'-' if best is None else f'{best[0]:.3f} ({best[1]})'} | "
                     f"{_fmt(last['val_accuracy'], 3)} | {_fmt(last['angle_error_deg'], 1)} |")
    return "\n".join(lines)


def _fmt(v: float | None, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def plot_curves(curves: list[Curve], out: str | os.PathLike, title: str = "") -> Path:
    """Training loss, validation accuracy and the angle heads' error against the epoch, one line
    and colour per curve, a star at each curve's best validated epoch (the angle panel shows the
    45 deg of chance; a non-finite loss is left out); written as a PNG at ``out``."""
    from graspbench._io import new_figure, save_figure

    if not curves:
        raise CurveError("no curves to draw")
    fig = new_figure(12, 3.6)
    axes = fig.subplots(1, 3, sharex=True)
    panels = (("loss", "training loss", False), ("val_accuracy", "validation accuracy (top-1)", True),
              ("angle_error_deg", "angle error on validation labels (deg)", True))
    for ax, (key, name, marks) in zip(axes, panels):
        drawn = False
        for i, c in enumerate(curves):
            colour = f"C{i % 10}"  # one colour a curve in every panel
            pts = [(r["epoch"], r[key]) for r in c.rows if r[key] is not None]
            if not pts:
                continue
            xs, ys = zip(*pts)
            ax.plot(xs, ys, marker="o" if marks else None, markersize=3, label=c.label, color=colour)
            if key == "val_accuracy" and c.best_epoch is not None:
                best = [y for x, y in pts if x == c.best_epoch]
                if best:
                    ax.plot([c.best_epoch], best, marker="*", markersize=12, color=colour)
            drawn = True
        if key == "angle_error_deg":
            ax.axhline(CHANCE_ANGLE_ERROR_DEG, color="grey", linestyle="--", linewidth=1)
            ax.annotate("chance", (0.99, CHANCE_ANGLE_ERROR_DEG), xycoords=("axes fraction", "data"), ha="right",
                        va="bottom", color="grey", fontsize=8)
        if not drawn:
            ax.text(0.5, 0.5, "not recorded", transform=ax.transAxes, ha="center", color="grey")
        ax.set_xlabel("epoch")
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    if axes[1].get_legend_handles_labels()[0]:
        axes[1].legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title, fontsize=11)
    return save_figure(fig, out)
