"""Policy files for tests that misbehave on one trial only (hang, kill their process, ...).

The victim trial is written into the file (its policy seed), not passed through the environment,
so the file behaves the same in spawned local workers and in Ray actors on any machine.
"""

from __future__ import annotations

from graspbench.runner import trial_seed
from graspbench.trial import trial_seeds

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
