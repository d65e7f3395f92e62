"""A progress bar over the steps of loading one mesh: from the start for large files, from the
moment CoACD starts for any other.
"""

from __future__ import annotations

from pathlib import Path




LARGE_MESH_BYTES = 4 << 20  # mesh files at least this large (4 MiB, ~80k binary STL triangles) show progress


class MeshProgress:
    """A tqdm bar over the steps of loading one mesh: from the start for large files, from the
    moment CoACD starts (:meth:`show`) for any other."""

    def __init__(self, path: Path, total: int, show: bool):
        self._name = path.name
        self._total = total
        self._bar = None
        self._started = False
        self._done = 0
        if show:
            self._open()

    def _open(self) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=self._total, initial=self._done, desc=self._name, unit="step", leave=False,
                         bar_format="{desc} | step {n_fmt}/{total_fmt} [{elapsed}]")

    def show(self, what: str) -> None:
        """Show the bar from now on (if it is not yet shown), describing the current step."""
        if self._bar is None:
            self._open()
        self._bar.set_description_str(f"{self._name}: {what}")

    def step(self, what: str) -> None:
        """The previous step is done; ``what`` starts now."""
        if self._started:
            self._done += 1
            if self._bar is not None:
                self._bar.update(1)
        self._started = True
        if self._bar is not None:
            self._bar.set_description_str(f"{self._name}: {what}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.update(self._bar.total - self._bar.n)
            self._bar.close()
