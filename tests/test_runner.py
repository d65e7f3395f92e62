"""Runs: paired trial ids, determinism (twice, 1 vs 2 workers), crash-safe resume, bad input."""

import json
import subprocess
import sys

import pytest

from graspbench.results import load
from graspbench.runner import run, trial_id, trial_seed

COLS = ["trial_id", "policy", "seed", "attempt", "success", "failure", "motion_s", "object", "grasp_x", "grasp_y",
        "grasp_z", "grasp_yaw", "grasp_width_m", "lift_m", "slip_m", "turn_deg", "approach_s", "close_s", "lift_s",
        "hold_s", "place_s", "return_s", "candidates_tried"]


def _key(df):
    return df.sort_values(["trial_id", "policy", "attempt"])[COLS].reset_index(drop=True)


def test_trial_ids_and_seeds_are_shared_across_policies(tmp_path):
    out = run("seed000-single", ["oracle", "centroid-pca"], 3, seed=4, workers=1, out=tmp_path / "a", progress=False)
    df = load(out)
    assert len(df) == 6
    by_policy = {p: sorted(zip(g.trial_id, g.seed)) for p, g in df.groupby("policy")}
    assert by_policy["oracle"] == by_policy["centroid-pca"]
    assert by_policy["oracle"][0] == (trial_id("seed000-single", 4, 0), trial_seed(4, 0))
    man = json.loads((out / "manifest.json").read_text())
    assert man["config"]["suite"] == "seed000-single"
    assert man["config"]["policies"] == ["oracle", "centroid-pca"]
    assert man["versions"]["mujoco"] and "commit" in man["git"]


def test_same_run_twice_and_one_vs_two_workers_identical(tmp_path):
    kw = dict(seed=9, progress=False)
    a = _key(load(run("seed000-single", ["oracle", "random"], 4, workers=1, out=tmp_path / "a", **kw)))
    b = _key(load(run("seed000-single", ["oracle", "random"], 4, workers=1, out=tmp_path / "b", **kw)))
    c = _key(load(run("seed000-single", ["oracle", "random"], 4, workers=2, out=tmp_path / "c", **kw)))
    assert a.equals(b)
    assert a.equals(c)


def test_resume_after_a_kill_completes_every_trial_exactly_once(tmp_path):
    out = tmp_path / "run"
    full = _key(load(run("seed000-single", ["oracle", "random"], 5, seed=2, workers=1, out=tmp_path / "ref",
                         progress=False)))
    # a real kill: start the CLI, SIGKILL it after the first records are on disk
    cmd = [sys.executable, "-m", "graspbench.cli", "run", "--suite", "seed000-single", "--policy", "oracle",
           "--policy", "random", "--trials", "5", "--seed", "2", "--workers", "1", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    jsonl = out / "trials.jsonl"
    import time

    deadline = time.time() + 120
    while time.time() < deadline:
        if jsonl.exists() and len(jsonl.read_text().splitlines()) >= 3:
            break
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    partial = len(load(out))
    assert 3 <= partial < 10
    with open(jsonl, "a") as f:  # and a torn last line, as a kill mid-write leaves
        f.write('{"trial_id": "seed000-single-s2-00')
    run("seed000-single", ["oracle", "random"], 5, seed=2, workers=2, out=out, resume=True, progress=False)
    resumed = _key(load(out))
    assert len(resumed) == 10
    assert not resumed.duplicated(["trial_id", "policy"]).any()
    assert resumed.equals(full)


def test_existing_results_need_resume(tmp_path):
    run("seed000-single", ["random"], 1, out=tmp_path, workers=1, progress=False)
    with pytest.raises(FileExistsError, match="--resume"):
        run("seed000-single", ["random"], 1, out=tmp_path, workers=1, progress=False)


def test_cli_unknown_policy_and_bad_suite(tmp_path, capsys):
    from graspbench.cli import main

    assert main(["run", "--suite", "seed000-single", "--policy", "nope", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "known policies" in err and "oracle" in err
    bad = tmp_path / "bad.toml"
    bad.write_text('[suite]\nname = "b"\n[scene]\nlayout = "heap"\n')
    assert main(["run", "--suite", str(bad), "--policy", "random", "--out", str(tmp_path / "y")]) == 2
    assert "scene.layout" in capsys.readouterr().err


def test_clutter_removal_round_records_attempts(tmp_path):
    out = run("vgn-packed", ["oracle"], 2, seed=1, workers=1, out=tmp_path, progress=False)
    df = load(out)
    assert set(df["mode"]) == {"clutter"}
    assert not df["failure"].isin(["error", "sim_unstable"]).any(), df[["failure", "detail"]]
    for tid, g in df.groupby("trial_id"):
        g = g.sort_values("attempt")
        assert list(g["attempt"]) == list(range(len(g)))
        n_obj = int(g["n_objects"].iloc[0])
        assert g["success"].sum() <= n_obj
        # a round ends: table clear, nothing predicted, or two failures in a row
        last = g.iloc[-1]
        clear = g["success"].sum() == n_obj
        two_fails = len(g) >= 2 and not g["success"].iloc[-1] and not g["success"].iloc[-2]
        assert clear or two_fails or last["failure"] in ("no_grasp", "error", "sim_unstable") or len(g) == 10
    from graspbench.metrics import clutter_metrics

    cm = clutter_metrics(df)
    assert 0 <= float(cm["gsr"].iloc[0]) <= 100 and 0 <= float(cm["dr"].iloc[0]) <= 100


def test_resume_reruns_a_clutter_round_killed_part_way(tmp_path):
    ref = _key(load(run("vgn-packed", ["oracle"], 2, seed=3, workers=1, out=tmp_path / "ref", progress=False)))
    assert ref.groupby("trial_id").size().max() >= 2  # rounds of several attempts
    out = tmp_path / "run"
    run("vgn-packed", ["oracle"], 2, seed=3, workers=1, out=out, progress=False)
    lines = (out / "trials.jsonl").read_text().splitlines(keepends=True)
    (out / "trials.jsonl").write_text("".join(lines[:-1]))  # the last round lost its last attempt
    resumed_before = len(load(out))
    assert resumed_before == len(ref) - 1
    run("vgn-packed", ["oracle"], 2, seed=3, workers=1, out=out, resume=True, progress=False)
    assert _key(load(out)).equals(ref)


def test_clutter_rounds_identical_on_one_and_two_workers(tmp_path):
    a = _key(load(run("vgn-pile", ["antipodal-depth"], 3, seed=5, workers=1, out=tmp_path / "a", progress=False)))
    b = _key(load(run("vgn-pile", ["antipodal-depth"], 3, seed=5, workers=2, out=tmp_path / "b", progress=False)))
    assert len(a) > 3 and a.equals(b)


def test_resume_refuses_a_changed_suite(tmp_path):
    suite = tmp_path / "s.toml"
    suite.write_text('[suite]\nname = "s"\n[trial]\nhold_s = 2.0\n')
    run(str(suite), ["random"], 1, out=tmp_path / "run", workers=1, progress=False)
    suite.write_text('[suite]\nname = "s"\n[trial]\nhold_s = 1.0\n')
    with pytest.raises(ValueError, match="trial differs"):
        run(str(suite), ["random"], 2, out=tmp_path / "run", workers=1, resume=True, progress=False)
    suite.write_text('[suite]\nname = "s"\n[trial]\nhold_s = 2.0\n')
    run(str(suite), ["random"], 2, out=tmp_path / "run", workers=1, resume=True, progress=False)
    man = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert man["config"]["trials"] == 1 and len(man["resumes"]) == 1  # the original config is kept


KILLER = """
import os
from graspbench.policies.random_policy import RandomPolicy

class Killer(RandomPolicy):
    name = "killer"

    def reset(self, seed):
        super().reset(seed)
        self.seed = seed

    def predict(self, observation):
        if os.environ.get("GB_VICTIM") == str(self.seed):
            os._exit(3)  # the worker process dies mid-trial, as on a segfault
        return super().predict(observation)
"""


def test_a_trial_that_kills_its_worker_is_recorded_and_the_run_goes_on(tmp_path, monkeypatch):
    from graspbench.trial import trial_seeds

    victim = trial_seed(0, 2)
    (tmp_path / "killer.py").write_text(KILLER)
    monkeypatch.setenv("GB_VICTIM", str(trial_seeds(victim)[0]))  # spawned workers inherit it
    out = run("seed000-single", [f"{tmp_path / 'killer.py'}:Killer"], 4, seed=0, workers=2, out=tmp_path / "run",
              progress=False)
    df = load(out)
    assert len(df) == 4 and not df.duplicated(["trial_id"]).any()
    dead = df[df["seed"] == victim]
    assert list(dead["failure"]) == ["error"] and "worker process died" in dead["detail"].iloc[0]
    assert (df[df["seed"] != victim]["failure"] != "error").all()
