"""Batching policy files for policy-server tests that misbehave on one observation only (hang,
kill their process).

A served policy's ``reset`` is not called, so the server cannot tell trials apart by seed: the
victim is named by its observation, the digest of its depth image. A test first runs the file
without the server, where ``reset`` gives each trial's policy seed: there the victim is named by
seed, and the file writes down the digest of each trial's first observation. The test then names
the victim by that digest and runs it served; both runs misbehave on the same trial.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

TEMPLATE = """
import hashlib
import os
import time
from pathlib import Path

import numpy as np

from graspbench.policies.api import ImageGrasp, Policy

HERE = Path({folder!r})


class {cls}(Policy):
    name = "{name}"
    inputs = frozenset({{"depth"}})
    seed = None

    def reset(self, seed):  # only where it runs unserved
        self.seed = seed

    def predict(self, observation):
        return self.predict_batch([observation])[0]

    def predict_batch(self, observations):
        victims = dict(line.split() for line in (HERE / "victims.txt").read_text().splitlines())
        out = []
        for o in observations:
            digest = hashlib.sha1(np.ascontiguousarray(o.depth).tobytes()).hexdigest()[:16]
            if self.seed is not None and not (HERE / f"seen-{{self.seed}}").exists():
                (HERE / f"seen-{{self.seed}}").write_text(digest)
            action = victims.get(digest) or victims.get(f"seed:{{self.seed}}")
            if action == "hang":
                time.sleep(1e6)
            elif action == "exit":
                os._exit(3)
            v, u = np.unravel_index(int(np.argmin(o.depth)), o.depth.shape)
            out.append([ImageGrasp(float(u), float(v), 0.0, 40.0, 1.0)])
        return out
"""


def policy_file(folder: Path, cls: str, action: str, policy_seed: int) -> str:
    """``path:Class`` of a policy (a grasp at the nearest depth pixel otherwise) that runs
    ``action`` (``"hang"`` or ``"exit"``, ``os._exit(3)``) in the trial of ``policy_seed`` only."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{cls.lower()}.py"
    path.write_text(TEMPLATE.format(folder=str(folder), cls=cls, name=cls.lower()))
    (folder / "victims.txt").write_text(f"seed:{policy_seed} {action}\n")
    return f"{path}:{cls}"


def name_by_observation(folder: Path, action: str, policy_seed: int) -> None:
    """Name the victim by the digest of its first observation, seen in a run without the server."""
    digest = (folder / f"seen-{policy_seed}").read_text()
    (folder / "victims.txt").write_text(f"{digest} {action}\n")


def name_by_depth(folder: Path, action: str, depth: np.ndarray) -> None:
    """Name the observation with this depth image as the victim (for a server used directly)."""
    digest = hashlib.sha1(np.ascontiguousarray(depth).tobytes()).hexdigest()[:16]
    (folder / "victims.txt").write_text(f"{digest} {action}\n")
