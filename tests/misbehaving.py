"""Policy files for tests that misbehave on one trial only (hang, kill their process, ...).

The victim trial is written into the file (its policy seed), not passed through the environment,
so the file behaves the same in spawned local workers and in Ray actors on any machine.
"""

from __future__ import annotations

from pathlib import Path

from graspbench.running.runner import trial_seed
from graspbench.trial.run import trial_seeds

TEMPLATE = """
import os
import time
from graspbench.policies.random_policy import RandomPolicy

class {cls}(RandomPolicy):
    name = "{name}"

    def reset(self, seed):
        super().reset(seed)
        self.seed = seed

    def predict(self, observation):
        if self.seed == {victim}:
            {action}
        return super().predict(observation)
"""


def policy_file(tmp_path, cls: str, action: str, base_seed: int, index: int) -> tuple[str, int]:
    """``(path:Class, scene seed)`` of a policy (a RandomPolicy otherwise) that runs the one-line
    ``action`` in trial ``index`` of a run with ``base_seed`` only."""
    seed = trial_seed(base_seed, index)
    path = tmp_path / f"{cls.lower()}.py"
    path.write_text(TEMPLATE.format(cls=cls, name=cls.lower(), action=action, victim=trial_seeds(seed)[0]))
    return f"{path}:{cls}", seed


def dies_once(tmp_path: Path, base_seed: int, index: int) -> tuple[str, int, Path]:
    """``(path:Once, scene seed, marker)`` of a policy (a RandomPolicy otherwise) whose process ends
    the first time it predicts trial ``index`` only: the marker file, made then, remembers it."""
    mark = tmp_path / "died-once"
    action = f"(open({str(mark)!r}, 'x').close(), os._exit(3)) if not os.path.exists({str(mark)!r}) else None"
    return (*policy_file(tmp_path, "Once", action, base_seed, index), mark)
