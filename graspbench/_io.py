"""I/O helpers any layer may use: the durable atomic write, the git state of a folder, the usable
cores, figures as PNG.

``atomic_write`` is the result store's write, used for every file graspbench replaces whole
(manifests, dataset metadata, checkpoints and weights, the CoACD and mesh caches): the data goes
to a temporary file beside the target, which is flushed and fsynced, renamed onto the target,
and then the folder is fsynced, so the file is there whole or not at all, after a crash too.
``new_figure`` / ``save_figure`` make matplotlib figures without pyplot (no global backend) and
write them as PNG.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


def fsync_dir(path: Path) -> None:
    """Make a new directory entry durable (best effort: not every platform allows it)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> None:
    """Write a file whole or not at all, durably: ``write(f)`` fills ``f``, a temporary file
    beside ``path`` opened for binary writing; it is flushed and fsynced, renamed onto ``path``,
    and the folder is fsynced."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (:func:`atomic_write`)."""
    atomic_write(path, lambda f: f.write(data))


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity; the CPU count where that is unknown)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def git_state(repo_dir: Path) -> dict[str, Any]:
    """Commit and dirty flag of the git tree holding ``repo_dir``; nulls when unavailable.

    Read-only: GIT_OPTIONAL_LOCKS=0 keeps ``git status`` from rewriting the index.
    """
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", *args],
                cwd=repo_dir,
                env=env,
                capture_output=True,
                text=True,
                timeout=10,
                check=True,
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    status = git("status", "--porcelain")
    return {"commit": commit.strip(), "dirty": None if status is None else bool(status.strip())}


def new_figure(width_in: float, height_in: float):
    """A Figure bound to its own Agg canvas (no pyplot, no global backend change)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png", dpi=150)
    return out
