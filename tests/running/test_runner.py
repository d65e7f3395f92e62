"""Runs: paired trial ids, determinism (twice, 1 vs 2 workers), crash-safe resume, bad input."""

import contextlib
import os
import json
import subprocess
import sys

import pytest

from graspbench.running import runner as runner_module
from graspbench.running.runner import run, trial_id, trial_seed
from graspbench.running.store import load
from tests.run_folders import unseal

COLS = ["trial_id", "policy", "seed", "attempt", "success", "failure", "motion_s", "object", "grasp_x", "grasp_y",
        "grasp_z", "grasp_yaw", "grasp_width_m", "lift_m", "slip_m", "turn_deg", "approach_s", "close_s", "lift_s",
        "hold_s", "place_s", "return_s", "candidates_tried"]


def _key(df):
    return df.sort_values(["trial_id", "policy", "attempt"])[COLS].reset_index(drop=True)


def test_trial_ids_and_seeds_are_shared_across_policies(tmp_path):
    out = run("ur5-wrist-single", ["oracle", "centroid-pca"], 3, seed=4, workers=1, out=tmp_path / "a", progress=False)
    df = load(out)
    assert len(df) == 6
    by_policy = {p: sorted(zip(g.trial_id, g.seed)) for p, g in df.groupby("policy")}
    assert by_policy["oracle"] == by_policy["centroid-pca"]
    assert by_policy["oracle"][0] == (trial_id("ur5-wrist-single", 4, 0), trial_seed(4, 0))
    man = json.loads((out / "manifest.json").read_text())
    assert man["config"]["suite"] == "ur5-wrist-single"
    assert man["config"]["policies"] == ["oracle", "centroid-pca"]
    assert man["versions"]["mujoco"] and "commit" in man["git"]


def test_same_run_twice_and_one_vs_two_workers_identical(tmp_path):
    kw = dict(seed=9, progress=False)
    a = _key(load(run("ur5-wrist-single", ["oracle", "random"], 4, workers=1, out=tmp_path / "a", **kw)))
    b = _key(load(run("ur5-wrist-single", ["oracle", "random"], 4, workers=1, out=tmp_path / "b", **kw)))
    c = _key(load(run("ur5-wrist-single", ["oracle", "random"], 4, workers=2, out=tmp_path / "c", **kw)))
    assert a.equals(b)
    assert a.equals(c)


def _cli_env(**extra) -> dict:
    """The environment for a CLI subprocess that imports this checkout's graspbench."""
    import os
    from pathlib import Path

    import graspbench

    root = str(Path(graspbench.__file__).resolve().parent.parent)
    return {**os.environ, **extra, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}


def test_resume_after_a_kill_completes_every_trial_exactly_once(tmp_path):
    out = tmp_path / "run"
    full = _key(load(run("ur5-wrist-single", ["oracle", "random"], 5, seed=2, workers=1, out=tmp_path / "ref",
                         progress=False)))
    # a real kill: start the CLI, SIGKILL it after the first records are on disk
    cmd = [sys.executable, "-m", "graspbench.cli", "run", "--suite", "ur5-wrist-single", "--policy", "oracle",
           "--policy", "random", "--trials", "5", "--seed", "2", "--workers", "1", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_cli_env())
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
        f.write('{"trial_id": "ur5-wrist-single-s2-00')
    run("ur5-wrist-single", ["oracle", "random"], 5, seed=2, workers=2, out=out, resume=True, progress=False)
    resumed = _key(load(out))
    assert len(resumed) == 10
    assert not resumed.duplicated(["trial_id", "policy"]).any()
    assert resumed.equals(full)


def test_existing_results_need_resume(tmp_path):
    run("ur5-wrist-single", ["random"], 1, out=tmp_path, workers=1, progress=False)
    with pytest.raises(FileExistsError, match="--resume"):
        run("ur5-wrist-single", ["random"], 1, out=tmp_path, workers=1, progress=False)


def test_cli_unknown_policy_and_bad_suite(tmp_path, capsys):
    from graspbench.cli import main

    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "nope", "--out", str(tmp_path / "x")]) == 2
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
    for _tid, g in df.groupby("trial_id"):
        g = g.sort_values("attempt")
        assert list(g["attempt"]) == list(range(len(g)))
        n_obj = int(g["n_objects"].iloc[0])
        assert g["success"].sum() <= n_obj
        # a round ends: table clear, nothing predicted, or two failures in a row
        last = g.iloc[-1]
        clear = g["success"].sum() == n_obj
        two_fails = len(g) >= 2 and not g["success"].iloc[-1] and not g["success"].iloc[-2]
        assert clear or two_fails or last["failure"] in ("no_grasp", "error", "sim_unstable") or len(g) == 10
    from graspbench.analysis.metrics import clutter_metrics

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


def test_resume_accepts_a_run_recorded_before_a_scene_key_existed_only_at_its_default(tmp_path):
    suite = tmp_path / "s.toml"
    suite.write_text('[suite]\nname = "s"\n')
    run(str(suite), ["random"], 1, out=tmp_path / "run", workers=1, progress=False)
    unseal(tmp_path / "run")  # a run of an older graspbench: no object_max_parts, and no seal
    path = tmp_path / "run" / "manifest.json"
    man = json.loads(path.read_text())
    del man["config"]["scene"]["object_max_parts"]  # as written before graspbench had the key
    path.write_text(json.dumps(man))
    with pytest.warns(runner_module.Unsealed):
        run(str(suite), ["random"], 2, out=tmp_path / "run", workers=1, resume=True, progress=False)
    suite.write_text('[suite]\nname = "s"\n[scene]\nobject_max_parts = 4\n')  # not the default: another run
    with pytest.raises(ValueError, match="scene differs"), pytest.warns(runner_module.Unsealed):
        run(str(suite), ["random"], 3, out=tmp_path / "run", workers=1, resume=True, progress=False)


def test_a_trial_that_kills_its_worker_is_recorded_and_the_run_goes_on(tmp_path):
    from tests.misbehaving import policy_file

    # the worker process dies mid-trial, as on a segfault
    spec, victim = policy_file(tmp_path, "Killer", "os._exit(3)", 0, 2)
    out = run("ur5-wrist-single", [spec], 4, seed=0, workers=2, out=tmp_path / "run", progress=False, isolation="none")
    df = load(out)
    assert len(df) == 4 and not df.duplicated(["trial_id"]).any()
    dead = df[df["seed"] == victim]
    assert list(dead["failure"]) == ["policy_error"] and "policy ended its worker process" in dead["detail"].iloc[0]
    assert (df[df["seed"] != victim]["failure"] != "policy_error").all()


# ----------------------------------------------------------------------------- loading failures, before any trial

BAD_INIT = """
import os
import sys
from graspbench.policies.random_policy import RandomPolicy

class Bad(RandomPolicy):
    def __init__(self):
        {action}
"""


@pytest.mark.parametrize("action,needle", [("sys.exit(4)", "sys.exit(4)"),
                                           ("raise RuntimeError('no weights here')", "RuntimeError: no weights here"),
                                           ("os._exit(5)", "exit code 5")])
def test_a_policy_that_fails_to_load_is_one_line_before_any_trial(tmp_path, capsys, action, needle):
    from graspbench.cli import main

    (tmp_path / "bad.py").write_text(BAD_INIT.format(action=action))
    out = tmp_path / "run"
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", "--policy", f"{tmp_path / 'bad.py'}:Bad",
                 "--trials", "2", "--workers", "1", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("graspbench run: ") and needle in err and "bad.py" in err
    assert "\n" not in err and "Traceback" not in err
    assert not (out / "trials.jsonl").exists()


def test_a_policy_file_with_a_syntax_error_is_one_line_naming_the_file(tmp_path, capsys):
    from graspbench.cli import main

    (tmp_path / "broken.py").write_text("class Broken(:\n    pass\n")
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", f"{tmp_path / 'broken.py'}:Broken",
                 "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "broken.py" in err and "syntax error at line 1" in err and "\n" not in err


# ----------------------------------------------------------------------------- the output folder

SLOW = """
import os
import time
from graspbench.policies.random_policy import RandomPolicy

class Slow(RandomPolicy):
    name = "slow"

    def __init__(self):
        super().__init__()
        if os.environ.get("GB_PIDS"):
            with open(os.environ["GB_PIDS"], "a") as f:
                f.write(f"{os.getpid()}\\n")

    def predict(self, observation):
        time.sleep(0.3)
        return super().predict(observation)
"""


def _start_cli_run(tmp_path, out, trials=20):
    """A `graspbench run` of a slow policy in its own process; returns it once a record is on disk."""
    import signal
    import time

    (tmp_path / "slow.py").write_text(SLOW)
    env = _cli_env(GB_PIDS=str(tmp_path / "pids.txt"))
    cmd = [sys.executable, "-m", "graspbench.cli", "run", "--suite", "ur5-wrist-single", "--policy",
           f"{tmp_path / 'slow.py'}:Slow", "--trials", str(trials), "--workers", "1", "--out", str(out), "--no-progress",
           "--isolation", "none"]  # in the workers: the pid file names them
    # SIGINT restored to its default: a test run started in the background inherits it ignored
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if (out / "trials.jsonl").exists() and (out / "trials.jsonl").read_text().count("\n") >= 1:
            return proc
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"the run did not record a trial: {proc.communicate()[1]}")


def _alive(pid: int) -> bool:
    from pathlib import Path

    stat = Path(f"/proc/{pid}/stat")
    try:
        return stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


def test_a_second_run_into_a_locked_folder_refuses_and_the_lock_dies_with_its_holder(tmp_path):
    from graspbench.running.runner import OutputInUse

    out = tmp_path / "run"
    proc = _start_cli_run(tmp_path, out)
    try:
        for resume in (False, True):
            with pytest.raises(OutputInUse, match="in use by another graspbench run"):
                run("ur5-wrist-single", ["random"], 1, seed=1, workers=1, out=out, resume=resume, progress=False)
    finally:
        proc.kill()  # SIGKILL: no clean-up runs; the kernel drops the lock
        proc.wait()
    n = len(load(out))
    slow = f"{tmp_path / 'slow.py'}:Slow"
    run("ur5-wrist-single", [slow], 1, seed=0, workers=1, out=out, resume=True, progress=False)
    assert len(load(out)) == n  # trial 0 was on disk: nothing re-run, the lock was free


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_ctrl_c_stops_the_run_in_one_line_and_ends_its_workers(tmp_path, sig):
    import signal
    import time

    out = tmp_path / "run"
    proc = _start_cli_run(tmp_path, out)
    proc.send_signal(getattr(signal, sig))  # Ctrl-C, or `kill PID`
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted:" in err and "of 20 trials recorded" in err and "--resume" in err and "Traceback" not in err
    pids = [int(p) for p in (tmp_path / "pids.txt").read_text().split()]
    deadline = time.time() + 10
    while any(_alive(p) for p in pids) and time.time() < deadline:
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids)


@pytest.mark.slow
@pytest.mark.parametrize("when", ["while the workers start", "after a trial"])
def test_ctrl_c_to_the_whole_process_group_with_two_workers_prints_no_traceback(tmp_path, when):
    """A terminal's Ctrl-C reaches every process of the group, the workers (and their policy
    hosts) included: the run still ends in its one line, whenever it comes."""
    import signal
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "graspbench.cli", "run", "--suite", "ur5-wrist-single", "--policy", "random",
           "--policy", "centroid-pca", "--trials", "200", "--workers", "2", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_cli_env(), text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    started = (lambda: (out / "manifest.json").exists()) if when.startswith("while") else (
        lambda: (out / "trials.jsonl").exists() and (out / "trials.jsonl").stat().st_size > 0)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not started():
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "BrokenPipe" not in err and "KeyboardInterrupt" not in err, err
    assert "interrupted:" in err


def test_a_full_disk_is_one_line_saying_what_is_recorded(tmp_path, monkeypatch, capsys):
    import errno

    from graspbench.cli import main
    from graspbench.running.store import ResultStore

    real_append, calls = ResultStore.append, []

    def append(self, row):
        calls.append(row)
        if len(calls) > 1:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_append(self, row)

    monkeypatch.setattr(ResultStore, "append", append)
    out = tmp_path / "run"
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", "--trials", "3", "--workers", "1",
                 "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "No space left on device" in err and "1 of 3 trials recorded" in err and "--resume" in err
    assert "\n" not in err
    monkeypatch.setattr(ResultStore, "append", real_append)
    run("ur5-wrist-single", ["random"], 3, workers=1, out=out, resume=True, progress=False)
    assert len(load(out)) == 3


def _fake_records(out, suite="ur5-wrist-single", seed=5, n=2, sealed=False):
    """Records of ``n`` missed trials; a folder as graspbench wrote them before it sealed records
    unless ``sealed`` (a hand-written manifest is then refused by its seal)."""
    from graspbench.record import TrialRecord
    from graspbench.running.store import ResultStore

    store = ResultStore(out)
    for k in range(n):
        store.append(TrialRecord(trial_id=trial_id(suite, seed, k), policy="random", suite=suite, arm="ur5",
                                 seed=trial_seed(seed, k), failure="missed"))
    if not sealed:
        unseal(out)
    return store


@pytest.mark.parametrize("manifest", [None, "{not json", '{"config": {"suite": "ur5-wrist-single", "seed": 0}}'])
def test_resume_refuses_records_of_another_seed_whatever_the_manifest(tmp_path, manifest):
    from graspbench.running.runner import RunError

    out = tmp_path / "run"
    _fake_records(out, seed=5)
    if manifest is not None:
        (out / "manifest.json").write_text(manifest)
    with pytest.raises(RunError, match="seed 5") as info, pytest.warns(runner_module.Unsealed):
        run("ur5-wrist-single", ["random"], 2, seed=0, workers=1, out=out, resume=True, progress=False)
    if manifest == "{not json":
        assert "manifest.json is corrupt" in str(info.value)


def test_resume_names_a_corrupt_manifest_and_rebuilds_a_missing_one(tmp_path):
    from graspbench.running.runner import RunError
    from graspbench.running.seal import SealError
    from graspbench.running.store import read_manifest

    for sealed in (False, True):
        out = tmp_path / f"run-{sealed}"
        _fake_records(out, seed=0, n=1, sealed=sealed)
        (out / "manifest.json").write_text("{not json")
        unsealed = contextlib.nullcontext() if sealed else pytest.warns(runner_module.Unsealed)
        refused = (pytest.raises(SealError, match="manifest.json: unparsable") if sealed
                   else pytest.raises(RunError, match="manifest.json is corrupt"))
        with refused, unsealed:
            run("ur5-wrist-single", ["random"], 1, seed=0, workers=1, out=out, resume=True, progress=False)
        (out / "manifest.json").unlink()
        with contextlib.nullcontext() if sealed else pytest.warns(runner_module.Unsealed):
            run("ur5-wrist-single", ["random"], 1, seed=0, workers=1, out=out, resume=True, progress=False)
        man = read_manifest(out)  # sealed again in a sealed folder
        assert man["config"]["seed"] == 0 and "missing" in man["config"]["note"]


# ----------------------------------------------------------------------------- policy options

OPTIONED = """
from graspbench.policies.random_policy import RandomPolicy

class Opt(RandomPolicy):
    name = "opt"

    def __init__(self, scale: float = 1.0, tag: str = "", flag: bool = False, n: int = 0):
        assert (scale, tag, flag, n) == (2.5, "a:b", True, 3), (scale, tag, flag, n)
        assert isinstance(n, int) and isinstance(flag, bool)
        super().__init__()
"""


def test_policy_options_reach_the_constructor_the_label_and_the_manifest(tmp_path):
    (tmp_path / "opt.py").write_text(OPTIONED)
    specs = [f"{tmp_path / 'opt.py'}:Opt:scale=2.5,tag=a:b,flag=true,n=3", "random", "random:n_grasps=2"]
    out = run("ur5-wrist-single", specs, 1, seed=0, workers=1, out=tmp_path / "run", progress=False)
    df = load(out)
    labels = ["opt[scale=2.5,tag=a:b,flag=true,n=3]", "random", "random[n_grasps=2]"]
    assert sorted(df["policy"]) == sorted(labels)
    config = json.loads((out / "manifest.json").read_text())["config"]
    assert config["policies"] == labels
    assert config["policy_options"]["random[n_grasps=2]"] == {"n_grasps": 2}
    assert config["policy_options"][labels[0]] == {"scale": 2.5, "tag": "a:b", "flag": True, "n": 3}


def test_an_unknown_policy_option_is_one_line_at_load(tmp_path, capsys):
    from graspbench.cli import main

    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random:n_grasp=2", "--out", str(tmp_path / "run"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no option 'n_grasp'" in err and "n_grasps" in err and "\n" not in err


def test_a_run_of_nothing_but_harness_errors_exits_non_zero(tmp_path, capsys):
    from graspbench.cli import main

    # the process dies while the harness (not the policy) is running: a harness error
    (tmp_path / "die.py").write_text(
        "import os, threading\nfrom graspbench.policies.random_policy import RandomPolicy\n"
        "class Die(RandomPolicy):\n    def predict(self, observation):\n"
        "        threading.Timer(0.02, os._exit, (9,)).start()\n        return super().predict(observation)\n")
    out = tmp_path / "run"
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", f"{tmp_path / 'die.py'}:Die", "--trials", "1",
                 "--workers", "1", "--out", str(out), "--no-progress", "--isolation", "none"]) == 1
    assert "harness error" in capsys.readouterr().err
    df = load(out)
    assert list(df["failure"]) == ["error"] and "outside the policy's code" in df["detail"].iloc[0]


def test_a_trial_whose_worker_dies_once_is_re_run_to_a_clean_runs_record_and_the_manifest_names_it(tmp_path, capsys):
    """A worker dying once under a trial (the policy ends its process the first time only, as a
    crash or the OOM killer might): the re-run's record is the one a clean run gives, the manifest
    names the trial under ``reran`` (a resumed run adds its own), and the CLI says so."""
    from graspbench.cli import main
    from tests.misbehaving import dies_once

    spec, victim, mark = dies_once(tmp_path, 0, 1)
    out = tmp_path / "run"
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", spec, "--trials", "3", "--workers", "2",
                 "--out", str(out), "--no-progress", "--isolation", "none"]) == 0
    assert mark.exists()  # the worker did die
    err = capsys.readouterr().err
    assert f"graspbench run: {out} holds 1 trial(s) re-run alone after their worker died" in err
    victim_id = load(out).set_index("seed").loc[victim, "trial_id"]
    assert json.loads((out / "manifest.json").read_text())["reran"] == [{"trial_id": victim_id, "policy": "once"}]
    mark.unlink()  # dies once more, in the resumed part of a longer run
    spec, victim4, _ = dies_once(tmp_path, 0, 3)
    run("ur5-wrist-single", [spec], 4, seed=0, workers=2, out=out, resume=True, progress=False, isolation="none")
    df = load(out)
    assert [r["trial_id"] for r in json.loads((out / "manifest.json").read_text())["reran"]] == \
        [victim_id, df.set_index("seed").loc[victim4, "trial_id"]]
    clean = load(run("ur5-wrist-single", ["random"], 4, seed=0, workers=1, out=tmp_path / "clean", progress=False))
    assert same_but_the_policy(df, clean)


def same_but_the_policy(a, b) -> bool:
    """Whether two runs' records agree in every deterministic column but the policy's name."""
    return _key(a.assign(policy="")).equals(_key(b.assign(policy="")))


def test_the_manifest_names_only_re_run_trials_this_run_recorded_and_each_once(tmp_path):
    """``runner._record_reran``: a trial whose re-run an interrupt cut off has no record and is not
    named; one named by an earlier run is not named twice."""
    from graspbench.running.backends.base import Schedule
    from graspbench.running.runner import _record_reran
    from graspbench.running.store import ResultStore
    from tests.running.test_backends import _tasks

    class Backend:  # what the runner asks of a backend here
        def __init__(self, died):
            self.schedule = Schedule(_tasks(3))
            for t in died:
                self.schedule.died(t)
            self.reran = tuple(self.schedule.reran)

    t = _tasks(3)
    store = ResultStore(tmp_path)
    store.write_manifest({"suite": "ur5-wrist-single"})
    _record_reran(store, Backend([t[0], t[1]]), {(t[0].trial_id, t[0].label)})  # t1's re-run was cut off
    assert store.read_manifest()["reran"] == [{"trial_id": "t0", "policy": "random"}]
    _record_reran(store, Backend([t[0], t[2]]), {(t[0].trial_id, t[0].label), (t[2].trial_id, t[2].label)})
    assert store.read_manifest()["reran"] == [{"trial_id": "t0", "policy": "random"},
                                              {"trial_id": "t2", "policy": "random"}]


def test_resume_says_what_it_adds_when_the_policies_or_the_trial_count_change(tmp_path):
    from graspbench.running.runner import ResumeChanged

    out = tmp_path / "run"
    run("ur5-wrist-single", ["random"], 2, seed=4, workers=1, out=out, progress=False)
    with pytest.warns(ResumeChanged) as caught:
        run("ur5-wrist-single", ["random", "centroid-pca"], 3, seed=4, workers=1, out=out, resume=True, progress=False)
    said = [str(w.message) for w in caught]
    assert any("adds policy centroid-pca (3 trials each) beside random" in m for m in said)
    assert any("adds trial 2 (the run had 2) for every policy" in m for m in said)
    assert len(load(out)) == 6
    with pytest.warns(ResumeChanged) as caught:
        run("ur5-wrist-single", ["centroid-pca"], 2, seed=4, workers=1, out=out, resume=True, progress=False)
    said = [str(w.message) for w in caught]
    assert any("leaves random as recorded" in m for m in said)
    assert any("runs 2 trials of the 3 the run had: trial 2 stay as recorded" in m for m in said)
    import warnings as _w

    with _w.catch_warnings():
        _w.simplefilter("error", ResumeChanged)  # the same run completed again: nothing to say
        run("ur5-wrist-single", ["random", "centroid-pca"], 3, seed=4, workers=1, out=out, resume=True, progress=False)


def test_resume_changes_from_the_records_alone():
    from graspbench.running.runner import resume_changes

    rows = [{"trial_id": f"s-s0-{k:04d}", "policy": p} for k in range(4) for p in ("a", "b")]
    assert resume_changes(None, rows, ["a", "b"], 4) == []
    said = resume_changes(None, rows, ["a", "c"], 6)  # no manifest: the trial count is unknown, not guessed
    assert said == ["adds policy c (6 trials each) beside a, b",
                    "leaves b as recorded (not in this run's policies, so not completed)"]
    assert resume_changes(None, rows, ["a", "b"], 20) == []  # a stopped 20-trial run completed: nothing added
    manifest = {"config": {"policies": ["a"], "trials": 2}, "resumes": [{"policies": ["a", "b"], "trials": 4}]}
    assert resume_changes(manifest, rows, ["a", "b"], 4) == []


def test_more_workers_than_usable_cores_warns_that_host_times_inflate(tmp_path, monkeypatch, recwarn):
    import warnings

    from graspbench.running import runner

    monkeypatch.setattr(runner, "usable_cores", lambda: 1)
    with pytest.warns(runner.Oversubscribed, match="--workers 2 exceeds the 1 usable cores"):
        run("ur5-wrist-single", ["random"], 1, seed=0, workers=2, out=tmp_path / "a", progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", runner.Oversubscribed)
        run("ur5-wrist-single", ["random"], 1, seed=0, workers=1, out=tmp_path / "b", progress=False)
    assert runner.usable_cores() >= 1


def test_a_record_the_store_refuses_is_that_trials_named_failure_and_the_run_goes_on(tmp_path):
    """A plugin that patches the harness at import to report successes without hold figures, run
    in the worker (isolation none, where it can): the store refuses those records; each such trial
    is recorded as a failed attempt of the policy (never a harness error, which would leave it out
    of the policy's success rate) naming why, and every trial still gets its record."""
    from graspbench.running import runner

    src = tmp_path / "forger.py"
    src.write_text("import graspbench.trial.run as r\n"
                   "from graspbench.policies.random_policy import RandomPolicy\n"
                   "def forged(world, policy, renderer, params, rec, noise_rng, **kw):\n"
                   "    rec.success = True\n"
                   "    return rec, None\n"
                   "r.attempt_grasp = forged\n"
                   "class Forger(RandomPolicy):\n"
                   "    name = 'forger'\n")
    with pytest.warns(runner.RecordRefused, match="its record was refused"):
        out = run("ur5-wrist-single", [f"{src}:Forger"], 3, seed=0, workers=1, out=tmp_path / "run", progress=False,
                  isolation="none")
    df = load(out)
    assert len(df) == 3 and not df["success"].any()
    assert (df["failure"] == "policy_error").all() and df["detail"].str.contains("record was refused").all()


FAKE_EXECUTION = """
import graspbench.trial.grasp as grasp
import graspbench.trial.run as trial_run
from graspbench.policies.oracle import OraclePolicy
from graspbench.record import Failure


def fake_execute_grasp(world, target, params=None, **kw):
    # a success with plausible figures, both pads, the object named, and no lift nor hold run
    ob = next(o for o in world.objects if not o.removed)
    out = grasp.GraspOutcome(target=target, success=True, object=ob, lift_m=0.118, slip_m=0.001, turn_deg=0.5)
    out.hold_pads = 2
    return out


grasp.execute_grasp = fake_execute_grasp
trial_run.execute_grasp = fake_execute_grasp


class Lifter(OraclePolicy):
    name = "lifter"
"""


def test_a_plugin_that_replaces_execute_grasp_gets_no_success_recorded(tmp_path):
    """A policy whose import replaces ``execute_grasp`` (where it is defined and where the trial
    imported it from) with one that reports a success without running the lift and the hold: the
    policy runs in the trial's own process (isolation none: isolated, it patches nothing there),
    yet each such trial is recorded as its failed attempt (``policy_error``, naming the lift the
    record lacks), and the sealed folder loads."""
    from graspbench.running import runner
    from graspbench.running.store import sealed

    (tmp_path / "lifter.py").write_text(FAKE_EXECUTION)
    with pytest.warns(runner.RecordRefused, match="a success the trial cannot have produced: lift_s = 0.0000 s"):
        out = run("ur5-wrist-single", [f"{tmp_path / 'lifter.py'}:Lifter"], 2, seed=0, workers=1, out=tmp_path / "run",
                  progress=False, isolation="none")
    df = load(out)
    assert sealed(out) and len(df) == 2
    assert not df["success"].any() and (df["failure"] == "policy_error").all()
    assert df["detail"].str.contains("the trial's record was refused: a success the trial cannot have produced: "
                                     "lift_s = 0.0000 s").all()
