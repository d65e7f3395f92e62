"""One trial of a run re-run from its seed, with its pictures: the keyframes ``graspbench
render-trial`` writes, and optionally a video of the same simulation.

Keyframes: the capture the policy saw with the grasp about to be executed drawn on it
("observation", beside its depth image), then the cell after each stage of the execution
("approach", "close", "lift" (taken at the end of the hold), "place", "home"), from the camera
of :func:`graspbench.analysis.render.trial_view`; ``keyframes.png`` puts approach, close, lift and place
side by side. The video (:class:`graspbench.analysis.video.TrialVideo`) films the same physics steps.

A trial is a pure function of (suite, trial seed, policy): re-running it gives the records the
run wrote, all but the host-measured times. :func:`outcome_differences` says where a re-run
differs from a recorded outcome (e.g. the suite file or the policy changed since the run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from graspbench.record import TrialRecord

#: The stages side by side in keyframes.png.
SHEET_STAGES = ("approach", "close", "lift", "place")


@dataclass
class TrialPictures:
    """A re-run trial: its records and the keyframes of each attempt that executed a grasp.

    ``attempts[i]`` maps a frame name ("observation", "approach", "close", "lift", "place",
    "home") to an RGB uint8 image, for the i-th executed attempt of the round (one in single
    mode). An attempt that executed nothing (no grasp, invalid, unreachable) has no frames.
    """

    records: list[TrialRecord]
    attempts: list[dict[str, np.ndarray]] = field(default_factory=list)

    def frames_of(self, attempt: int) -> dict[str, np.ndarray]:
        """The keyframes of the record with this ``attempt`` index ({} when it executed no grasp)."""
        executed = [r.attempt for r in self.records if math.isfinite(r.grasp_x)]
        if attempt not in executed or executed.index(attempt) >= len(self.attempts):
            return {}
        return self.attempts[executed.index(attempt)]

    def record(self, attempt: int = 0) -> TrialRecord | None:
        """The re-run's record of this attempt index (None when the re-run made fewer attempts)."""
        return next((r for r in self.records if r.attempt == attempt), None)


def rerun_trial(suite: str, policy: str, base_seed: int, index: int, *, on_step=None) -> TrialPictures:
    """Run trial ``index`` of a run with ``base_seed`` on ``suite`` (a name or a suite file)
    for ``policy`` (a spec as ``graspbench run --policy`` takes it) and take its keyframes.

    ``on_step`` (e.g. a :class:`~graspbench.analysis.video.TrialVideo`) is called after every physics
    step; nothing here changes the physics or the records.
    """
    from graspbench.analysis.render import depth_to_colour, draw_grasp, overview, side_by_side, trial_view
    from graspbench.policies.registry import load_policy, policy_label
    from graspbench.running.runner import trial_id, trial_seed
    from graspbench.trial.run import run_trial
    from graspbench.world.suite import load_suite

    spec = load_suite(suite)
    attempts: list[dict[str, np.ndarray]] = []

    def on_grasp(obs, target):  # the capture the policy saw, and the grasp about to be executed
        attempts.append({"observation": side_by_side([draw_grasp(obs.rgb, obs, target), depth_to_colour(obs.depth)],
                                                     labels=["observation + grasp", "depth"])})

    def on_stage(stage, world):
        attempts[-1][stage] = overview(world.model, world.data, **trial_view(world))

    records = run_trial(spec.scene, spec.name, trial_seed(base_seed, index), load_policy(policy), policy_label(policy),
                        trial_id(spec.name, base_seed, index), spec.trial, on_stage=on_stage, on_grasp=on_grasp,
                        on_step=on_step, always_rgb=True)
    return TrialPictures(records, attempts)


def write_keyframes(frames: Mapping[str, np.ndarray], out: str | Path, sheet_height: int = 300) -> list[Path]:
    """Write each frame as ``NAME.png`` in ``out`` and, when the stages were reached,
    ``keyframes.png`` (approach | close | lift | place, ``sheet_height`` px high); returns the
    paths written, keyframes.png last."""
    from graspbench.analysis.render import save_png, side_by_side

    out = Path(out)
    written = [save_png(out / f"{name}.png", img) for name, img in frames.items()]
    keys = [k for k in SHEET_STAGES if k in frames]
    if keys:
        written.append(save_png(out / "keyframes.png", side_by_side([frames[k] for k in keys], height=sheet_height,
                                                                    labels=keys)))
    return written


#: The columns a re-run must reproduce exactly (simulated or decided from the simulation).
REPRODUCED = ("success", "failure", "object", "motion_s", "candidates_tried")


def outcome_differences(recorded: Mapping[str, Any], rerun: TrialRecord | None) -> list[str]:
    """Where a re-run record differs from the recorded one, as "column: recorded X, re-run Y"
    (``REPRODUCED`` columns; ``motion_s`` to 1 microsecond); [] when it reproduces it."""
    if rerun is None:
        return ["the re-run made fewer attempts than the run recorded"]
    out = []
    for col in REPRODUCED:
        a, b = recorded.get(col), getattr(rerun, col)
        if col == "motion_s":
            same = a is not None and math.isclose(float(a), float(b), rel_tol=0.0, abs_tol=1e-6)
        elif col == "success":
            same = bool(a) == bool(b)
        else:
            same = str(a) == str(b) if col in ("failure", "object") else int(a) == int(b)
        if not same:
            out.append(f"{col}: recorded {a!r}, re-run {b!r}")
    return out
