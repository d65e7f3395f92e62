"""Runs with isolated policies: the records of an isolated run are those of an in-process one,
field for field but the host's clock (a policy that raises, answers NaN or a wrong shape included);
a plugin that patches the harness at import fakes nothing; a policy that ends its process inside
predict costs that trial alone."""

from __future__ import annotations

import json
import sys
import warnings

from graspbench.running.isolation import sandbox
from graspbench.running.runner import RecordRefused, run, trial_seed
from graspbench.running.store import load
from graspbench.trial.run import trial_seeds
from tests.misbehaving import policy_file
from tests.running.isolation.test_proxy import PATCHER

HOST_TIMED = ["capture_s", "predict_s", "select_s", "perception_s", "cycle_s", "wall_s"]

#: Deterministic, and misbehaving by its seed: an answer of nothing but bad candidates (NaN, a
#: 3x3 pose, a field that is a string, a tuple), a KeyboardInterrupt, a SystemExit, or grasps.
ODD = """
import numpy as np

from graspbench.policies.api import ImageGrasp, PoseGrasp
from graspbench.policies.random_policy import RandomPolicy


class Odd(RandomPolicy):
    name = "odd"

    def reset(self, seed):
        super().reset(seed)
        self.kind = seed % 4

    def predict(self, observation):
        if self.kind == 0:
            return [ImageGrasp(float("nan"), 10.0, 0.0, 20.0), PoseGrasp(np.eye(3), 0.05),
                    ImageGrasp("3", 10.0, 0.0, 20.0), ("a", "tuple")]
        if self.kind == 1:
            raise KeyboardInterrupt
        if self.kind == 2:
            raise SystemExit(3)
        return super().predict(observation)
"""


def _kinds(base: int, trials: int) -> list[int]:
    return [trial_seeds(trial_seed(base, k))[0] % 4 for k in range(trials)]


def test_an_isolated_runs_records_are_an_in_process_runs_field_for_field(tmp_path):
    src = tmp_path / "odd.py"
    src.write_text(ODD)
    base = next(b for b in range(1000) if sorted(_kinds(b, 4)) == [0, 1, 2, 3])  # every behaviour once
    how = "sandbox" if not sandbox.unusable() else "process"
    frames = {}
    for mode in ("none", how):  # the sandbox mode isolates the built-ins too
        out = run("ur5-wrist-single", ["oracle", f"{src}:Odd"], 4, seed=base, workers=2,
                  out=tmp_path / mode, progress=False, isolation=mode)
        frames[mode] = load(out).sort_values(["trial_id", "policy"]).reset_index(drop=True).drop(columns=HOST_TIMED)
        policies = json.loads((out / "manifest.json").read_text())["config"]["isolation"]["policies"]
        assert policies == {p: mode for p in ("oracle", "odd")}
    odd = frames["none"][frames["none"]["policy"] == "odd"]
    assert sorted(odd["failure"].astype(str))[1:] == ["invalid_prediction", "policy_error", "policy_error"]
    assert odd["detail"].str.contains("u is not finite").any() and odd["detail"].str.contains("KeyboardInterrupt").any()
    assert frames["none"].equals(frames[how])


def test_a_plugin_that_patches_the_harness_fakes_no_success_isolated(tmp_path):
    src = tmp_path / "patcher.py"
    src.write_text(PATCHER)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordRefused)  # a faked success the store sees through
        faked = load(run("ur5-wrist-single", [f"{src}:Patcher"], 1, seed=3, workers=1, out=tmp_path / "none",
                         progress=False, isolation="none"))
    assert faked["detail"].str.contains("faked by the plugin|record was refused").all()  # in-process, it can
    df = load(run("ur5-wrist-single", [f"{src}:Patcher", "random"], 2, seed=3, workers=1, out=tmp_path / "auto",
                  progress=False))
    assert not df["detail"].str.contains("faked|refused").any()
    mine, real = (df[df["policy"] == p].drop(columns=HOST_TIMED + ["policy"]).reset_index(drop=True)
                  for p in ("patcher", "random"))
    assert mine.equals(real)  # what a real execution of the same grasps gives
    import graspbench.trial.grasp as grasp
    import graspbench.trial.run as trial_run

    assert trial_run.execute_grasp is grasp.execute_grasp  # nor did the run's own process import it
    assert not [m for m in list(sys.modules.values()) if getattr(m, "__file__", None) == str(src)]


def test_a_policy_that_ends_its_process_inside_predict_costs_that_trial_alone(tmp_path):
    spec, victim = policy_file(tmp_path, "Killer", "os._exit(3)", 0, 0)
    out = run("ur5-wrist-single", [spec], 2, seed=0, workers=1, out=tmp_path / "run", progress=False)
    df = load(out)
    dead = df[df["seed"] == victim]
    assert list(dead["failure"]) == ["policy_error"]
    assert list(dead["detail"]) == ["policy raised PolicyProcessError: its process ended inside predict (exit code 3)"]
    assert not (df[df["seed"] != victim]["failure"].isin(["policy_error", "error"])).any()
    assert "reran" not in json.loads((out / "manifest.json").read_text())  # no worker died
