"""A trial as a video: frames of the cell at a fixed simulated frame rate, written as MP4.

:class:`TrialVideo` is an ``on_step`` callback of :func:`graspbench.trial.run.run_trial`: after
every physics step it advances its own simulated clock by the model's timestep and, every
``1 / fps`` simulated seconds, renders the cell from the keyframes' camera
(:func:`graspbench.analysis.render.trial_view`) and appends the frame to an OpenCV ``VideoWriter``
(``mp4v`` codec). The video's time is simulated time: played at ``fps`` it runs as fast as the
simulated arm moves, whatever the host's speed. Only the physics steps of the attempts are
filmed (the motions home -> grasp -> lift -> hold -> place -> home); the capture and the
policy's prediction take no simulated time and add no frame.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import cv2

from graspbench.analysis.render import CellCamera, trial_view
from graspbench.errors import GraspbenchError

DEFAULT_FPS = 25.0  # frames per simulated second
DEFAULT_SIZE = (640, 480)  # width, height (px)
FOURCC = "mp4v"


#: Frames per simulated second at most: a frame is taken after a physics step (2 ms), so a
#: higher rate could not keep the video's clock simulated time.
MAX_FPS = 240


class VideoError(GraspbenchError):
    """A video that cannot be written: a bad frame rate or size, or no writer for the path."""


class TrialVideo:
    """Frames of one trial's simulation every ``1 / fps`` simulated seconds, into an MP4 file.

    ``path``: the file (its folder is created); ``fps``: frames per simulated second (0 < fps <= 240);
    ``size``: (width, height) in pixels, each at least 16. Pass the instance as ``on_step`` to
    ``run_trial`` and call :meth:`close` afterwards; ``frames`` counts what was written and
    ``duration_s`` the simulated seconds filmed.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float = DEFAULT_FPS,
                 size: tuple[int, int] = DEFAULT_SIZE) -> None:
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= MAX_FPS):
            raise VideoError(f"the video's frame rate must be a number in (0, {MAX_FPS}], got {fps!r}")
        width, height = size
        if not all(isinstance(v, int) and v >= 16 for v in (width, height)):
            raise VideoError(f"the video's size must be two integers >= 16 (width, height), got {size!r}")
        self.path, self.fps, self.size = Path(path), float(fps), (width, height)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*FOURCC), self.fps, self.size)
        if not self._writer.isOpened():
            raise VideoError(f"cannot write a video to {self.path} (OpenCV has no {FOURCC} writer for it)")
        self._camera: CellCamera | None = None
        self._world = None
        self._t = 0.0  # simulated seconds filmed
        self._next = 0.0  # simulated time of the next frame
        self.frames = 0

    @property
    def duration_s(self) -> float:
        """Simulated seconds of the steps seen so far."""
        return self._t

    def __call__(self, world) -> None:
        """One physics step of ``world`` has been taken: add a frame when one is due."""
        if world is not self._world:  # the first step (a trial builds its world itself)
            if self._camera is not None:
                self._camera.close()
            width, height = self.size
            self._camera = CellCamera(world.model, height, width, **trial_view(world))
            self._world = world
        self._t += float(world.model.opt.timestep)
        if self._t + 1e-9 >= self._next:
            rgb = self._camera.render(world.data)
            self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            self.frames += 1
            self._next += 1.0 / self.fps

    def close(self) -> int:
        """Finish the file and free the renderer; returns the frames written. A video with no
        frame (the trial moved nothing) is removed rather than left as an unplayable file."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if self._camera is not None:
            self._camera.close()
            self._camera = None
        if self.frames == 0 and self.path.exists():
            self.path.unlink()
        return self.frames
