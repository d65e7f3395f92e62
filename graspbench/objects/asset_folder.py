"""Writing a committed asset folder (``assets/objects/``, ``assets/ycb/``), shared by the
built-in build (:mod:`graspbench.objects.asset_build`) and the YCB build (:mod:`graspbench.objects.ycb_assets`).

Each object is built in a worker process (:func:`build_each`, one progress bar over them) and
written as ``<name>.json``, its convex parts as integer micrometres (:func:`quantise`,
:func:`write_parts_file`); :func:`write_index` writes ``index.json`` and deletes the files of
objects the index no longer lists. Units: metres in, micrometres (:data:`UNIT_M`) stored.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from graspbench.objects.model import INDEX_NAME, UNIT_M


def quantise(parts: list[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray]:
    """Parts (m) as integer micrometres re-centred on their joint bounding box, and that centre (um)."""
    q = [np.round(p / UNIT_M).astype(np.int64) for p in parts]
    allq = np.concatenate(q)
    ctr = (allq.min(axis=0) + allq.max(axis=0)) // 2
    return [p - ctr for p in q], ctr


def write_parts_file(path: Path, name: str, q: list[np.ndarray]) -> None:
    """Write one object's parts (integer micrometres), one part a line."""
    lines = [
        "{",
        f'"name": {json.dumps(name)},',
        f'"unit_m": {UNIT_M},',
        '"parts": [',
        ",\n".join(json.dumps(p.reshape(-1).tolist(), separators=(",", ":")) for p in q),
        "]",
        "}",
    ]
    path.write_text("\n".join(lines) + "\n")


def build_each(work: Callable, names: Sequence[str], args: Sequence, *, jobs: int | None, desc: str, unit: str,
               show: bool = True, leave: bool = True) -> list:
    """``[work(name, arg) for name, arg in zip(names, args)]``, in worker processes.

    ``jobs`` processes (default: one per core), never more than there are names; with one,
    everything runs in this process. A tqdm bar on stderr (``desc``, counting ``unit``; hidden
    unless ``show``, kept after it ends if ``leave``) advances as each object finishes and names
    it. The results come back in the order of ``names``; ``work`` must be a module-level function.
    """
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    names = list(names)
    jobs = max(1, min(len(names), jobs or os.cpu_count() or 1))
    bar = tqdm(total=len(names), desc=desc, unit=unit, disable=not show, leave=leave, file=sys.stderr)
    results: list = [None] * len(names)

    def finished(i: int, result) -> None:
        results[i] = result
        bar.set_postfix_str(names[i])
        bar.update(1)

    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(work, n, a): i for i, (n, a) in enumerate(zip(names, args))}
            for future in as_completed(futures):
                finished(futures[future], future.result())
    else:
        for i, (n, a) in enumerate(zip(names, args)):
            finished(i, work(n, a))
    bar.close()
    return results


def write_index(out: Path, index: dict) -> None:
    """Write ``index`` as ``out/index.json``, first deleting every other ``*.json`` in ``out`` that
    no entry of ``index["objects"]`` names as its ``"file"`` (objects no longer built)."""
    keep = {e["file"] for e in index["objects"]} | {INDEX_NAME}
    for stale in out.glob("*.json"):
        if stale.name not in keep:
            stale.unlink()
    (out / INDEX_NAME).write_text(json.dumps(index, indent=1) + "\n")
