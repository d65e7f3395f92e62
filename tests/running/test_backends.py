"""The local backend: a hung trial times out, a trial that kills its worker is isolated, with 1 and 2 workers."""

import json
import os
import time

import pytest

from graspbench.running.runner import run, trial_id, trial_seed
from graspbench.running.store import load
from tests.misbehaving import policy_file

@pytest.mark.parametrize("workers", [1, 2])
def test_a_hung_trial_times_out_and_the_run_goes_on(tmp_path, monkeypatch, workers):
    spec, hung = policy_file(tmp_path, "Hang", "time.sleep(1e6)", 0, 1)
    t0 = time.perf_counter()
    out = run("ur5-wrist-single", [spec], 3, seed=0, workers=workers, out=tmp_path / "run", progress=False,
              trial_timeout_s=3)
    assert time.perf_counter() - t0 < 60
    df = load(out)
    assert len(df) == 3 and not df.duplicated(["trial_id"]).any()
    row = df[df["seed"] == hung].iloc[0]
    assert row["failure"] == "timeout" and "3 s wall-clock limit" in row["detail"]
    assert row["wall_s"] >= 3
    assert not df[df["seed"] != hung]["failure"].isin(["timeout", "error"]).any()


def test_a_suite_sets_the_trial_timeout(tmp_path, monkeypatch):
    suite = tmp_path / "s.toml"
    suite.write_text('[suite]\nname = "s"\ntrial_timeout_s = 3\n')
    spec, _ = policy_file(tmp_path, "Hang", "time.sleep(1e6)", 0, 0)
    out = run(str(suite), [spec], 1, seed=0, workers=1, out=tmp_path / "run", progress=False)
    assert list(load(out)["failure"]) == ["timeout"]
    import json

    assert json.loads((out / "manifest.json").read_text())["config"]["trial_timeout_s"] == 3


def test_serial_run_isolates_a_trial_that_kills_its_worker_and_resume_completes(tmp_path, monkeypatch):
    spec, dead_seed = policy_file(tmp_path, "Killer", "os._exit(3)", 0, 1)
    # in the worker (isolation none): the backend's own handling of a worker that dies
    out = run("ur5-wrist-single", [spec], 3, seed=0, workers=1, out=tmp_path / "run", progress=False, isolation="none")
    df = load(out)
    assert len(df) == 3
    dead = df[df["seed"] == dead_seed]
    # os._exit inside predict: the policy's own failed attempt, not a harness error
    assert list(dead["failure"]) == ["policy_error"]
    assert "policy ended its worker process" in dead["detail"].iloc[0] and "exit code 3" in dead["detail"].iloc[0]
    assert (df[df["seed"] != dead_seed]["failure"] != "policy_error").all()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["reran"] == [{"trial_id": dead["trial_id"].iloc[0], "policy": "killer"}]  # re-run once, then recorded
    # --resume does not die on (or re-run) the recorded trial; it completes the longer run
    run("ur5-wrist-single", [spec], 4, seed=0, workers=1, out=out, resume=True, progress=False, isolation="none")
    df = load(out)
    assert len(df) == 4 and not df.duplicated(["trial_id", "policy"]).any()
    assert list(df[df["seed"] == dead_seed]["failure"]) == ["policy_error"]


def test_backend_yields_each_task_once_and_loads_before_running(tmp_path):
    from graspbench.policies.registry import parse_policy
    from graspbench.running.backends import LocalBackend, Task

    spec = parse_policy("random")
    tasks = [Task(suite="ur5-wrist-single", policy=spec, label="random", trial_id=trial_id("ur5-wrist-single", 7, k),
                  seed=trial_seed(7, k), index=k, timeout_s=60) for k in range(3)]
    with LocalBackend(workers=2, load_timeout_s=60) as backend:
        assert backend.load([spec]) == {spec: "random"}
        got = list(backend.map(tasks))
    assert sorted(t.index for t, _ in got) == [0, 1, 2]
    assert all(o.rows and o.rows[0]["trial_id"] == t.trial_id for t, o in got)


def test_backend_reports_a_policy_that_hangs_while_loading(tmp_path):
    from graspbench.policies.registry import PolicyLoadError, parse_policy
    from graspbench.running.backends import LocalBackend

    (tmp_path / "slow.py").write_text(
        "import time\nfrom graspbench.policies.random_policy import RandomPolicy\n"
        "class Slow(RandomPolicy):\n    def __init__(self):\n        time.sleep(1e6)\n")
    with LocalBackend(workers=1, load_timeout_s=2) as backend:
        with pytest.raises(PolicyLoadError, match="did not load within 2 s"):
            backend.load([parse_policy(f"{tmp_path / 'slow.py'}:Slow")])


def test_a_timed_out_worker_takes_the_processes_its_policy_started_along(tmp_path, monkeypatch):
    pid_file = tmp_path / "child.pid"
    action = (f"import subprocess; p = subprocess.Popen(['sleep', '1000']); "
              f"open({str(pid_file)!r}, 'w').write(str(p.pid)); time.sleep(1e6)")
    spec, _ = policy_file(tmp_path, "Spawner", action, 0, 0)
    out = run("ur5-wrist-single", [spec], 1, seed=0, workers=1, out=tmp_path / "run", progress=False,
              trial_timeout_s=3, isolation="none")  # in the worker: the pid file is written where the test reads it
    assert list(load(out)["failure"]) == ["timeout"]
    pid = int(pid_file.read_text())
    assert _gone_soon(pid), f"the policy's child process {pid} outlived its killed worker"


def _gone_soon(pid: int, within_s: float = 5.0) -> bool:
    """Whether process ``pid`` ends (or is a zombie nobody reaps yet) within ``within_s`` seconds."""
    import os

    deadline = time.time() + within_s
    while time.time() < deadline:
        try:
            os.kill(pid, 0)  # still there?
        except ProcessLookupError:
            return True
        try:  # reaped by nobody: a zombie of init counts as gone
            if open(f"/proc/{pid}/stat").read().split()[2] == "Z":
                return True
        except FileNotFoundError:
            return True
        time.sleep(0.1)
    return False


def test_policy_code_runs_under_the_policy_flag_constructor_included(tmp_path, monkeypatch):
    """The flag a backend reads when a worker dies is up in the constructor, reset and predict only."""
    from graspbench.policies.registry import parse_policy
    from graspbench.running.backends import worker

    class Flag:
        value = 0

    flag = Flag()
    monkeypatch.setattr(worker, "IN_POLICY", flag)
    monkeypatch.setattr(worker, "_CACHE", {})
    (tmp_path / "spy.py").write_text(
        "from graspbench.running.backends import worker\nfrom graspbench.policies.random_policy import RandomPolicy\n"
        "class Spy(RandomPolicy):\n    name = 'spy'\n    def __init__(self):\n"
        "        self.seen = [worker.IN_POLICY.value]\n        super().__init__()\n"
        "    def reset(self, seed):\n        self.seen.append(worker.IN_POLICY.value)\n        super().reset(seed)\n")
    policy = worker.load_policy(parse_policy(f"{tmp_path / 'spy.py'}:Spy"))
    assert flag.value == 0
    policy.reset(3)
    assert policy.seen == [1, 1] and flag.value == 0


def _tasks(n):
    from graspbench.policies.registry import PolicySpec
    from graspbench.running.backends.base import Task

    return [Task("ur5-wrist-single", PolicySpec("random"), "random", f"t{i}", i, i, 60.0) for i in range(n)]


def test_the_schedule_hands_out_in_order_and_re_runs_a_dead_workers_task_once_alone():
    from graspbench.running.backends.base import Schedule

    t = _tasks(4)
    s = Schedule(t)
    assert s.pending() and s.take([], 0) == []
    assert s.take([], 2) == t[:2]
    assert s.died(t[0]) is True  # first death: to be re-run
    assert s.take([t[1]], 1) == []  # a re-run waits for an idle pool
    assert s.take([], 2) == [t[0]]  # ... and runs alone
    assert s.take([t[0]], 1) == []  # nothing starts beside it
    assert s.died(t[0]) is False  # second death: the backend reports it
    assert s.take([], 3) == t[2:] and not s.pending()


def test_workers_start_together_and_load_uses_a_started_one():
    from graspbench.running.backends import LocalBackend

    tasks = _tasks(3)
    spec = tasks[0].policy
    with LocalBackend(workers=2, load_timeout_s=60) as backend:
        backend.start_workers(5)  # capped at the pool's size, not waited for
        assert len(backend._pool) == 2
        backend.load([spec])
        assert len(backend._pool) == 2  # no third process
        got = list(backend.map(tasks))
        assert len(backend._pool) == 2 and sorted(t.index for t, _ in got) == [0, 1, 2]
    with LocalBackend(workers=2, load_timeout_s=60) as backend:
        backend.start_workers(1)
        assert len(backend._pool) == 1
        backend.start_workers(0)
        assert len(backend._pool) == 1


def test_an_idle_worker_has_its_next_task_before_its_outcome_is_handed_on():
    """The runner records an outcome (validation, fsync, the progress bar) while the workers work."""
    from graspbench.running.backends import LocalBackend

    tasks = _tasks(4)
    spec = tasks[0].policy
    with LocalBackend(workers=2, load_timeout_s=60) as backend:
        backend.load([spec])
        busy = []
        for _task, _ in backend.map(tasks):
            busy.append(sum(w.task is not None for w in backend._pool))
    assert len(busy) == 4
    assert busy[:2] == [2, 2]  # tasks 3 and 4 handed out before tasks 1 and 2 came back to the runner
    assert busy[-1] == 0


def test_a_resumed_run_asks_for_as_many_workers_ahead_as_trials_are_left(tmp_path, monkeypatch):
    from graspbench.running.backends import LocalBackend

    out = run("ur5-wrist-single", ["random"], 2, seed=0, workers=2, out=tmp_path / "run", progress=False)
    asked = []
    real = LocalBackend.start_workers
    monkeypatch.setattr(LocalBackend, "start_workers", lambda self, n: (asked.append(n), real(self, n))[1])
    run("ur5-wrist-single", ["random"], 3, seed=0, workers=2, out=out, resume=True, progress=False)
    run("ur5-wrist-single", ["random"], 3, seed=0, workers=2, out=out, resume=True, progress=False)
    assert asked == [1, 0]  # one trial left, then none
    assert len(load(out)) == 3


def test_a_worker_keeps_freed_memory_so_a_large_buffer_does_not_fault_in_afresh():
    """A trial's render context maps some 16 MB of buffers; kept by malloc, they do not fault in
    again. In a process of its own (the setting cannot be undone), with glibc's default first."""
    import subprocess
    import sys

    code = """if True:
        import resource, sys
        import numpy as np
        from graspbench.running.backends import worker
        def page_faults():
            before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            block = np.ones(24 << 20, dtype=np.uint8)  # every page written
            del block
            return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
        if sys.argv[1] == "on" and not worker.keep_freed_memory():
            print("skip"); sys.exit()
        print(page_faults(), page_faults())
    """
    runs = {}
    for mode in ("off", "on"):
        done = subprocess.run([sys.executable, "-c", code, mode], capture_output=True, text=True, timeout=60,
                              env={k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")})
        assert done.returncode == 0, done.stderr[-2000:]
        if done.stdout.strip() == "skip":
            pytest.skip("no glibc mallopt")
        runs[mode] = [int(x) for x in done.stdout.split()]
    # glibc's default maps the first block and faults the second in from a fresh heap; kept, it does not
    assert runs["off"][1] > 8 and runs["on"][1] <= 8, runs


def test_the_users_own_malloc_setting_stands(monkeypatch):
    from graspbench.running.backends import worker

    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "1048576")
    assert not worker.keep_freed_memory()


def test_environment_restores_its_own_variables_and_keeps_what_the_block_set(monkeypatch):
    """``base.environment``: its variables as they were after the block (set or absent), and a
    variable the block itself set (as ``ray.init`` sets ``RAY_AUTH_MODE``) left set."""
    from graspbench.running.backends.base import environment

    monkeypatch.setenv("GB_TEST_WAS_SET", "before")
    monkeypatch.delenv("GB_TEST_WAS_UNSET", raising=False)
    monkeypatch.delenv("GB_TEST_SET_INSIDE", raising=False)
    with environment({"GB_TEST_WAS_SET": "inside", "GB_TEST_WAS_UNSET": "inside"}):
        assert os.environ["GB_TEST_WAS_SET"] == os.environ["GB_TEST_WAS_UNSET"] == "inside"
        monkeypatch.setenv("GB_TEST_SET_INSIDE", "kept")
    assert os.environ["GB_TEST_WAS_SET"] == "before"
    assert "GB_TEST_WAS_UNSET" not in os.environ
    assert os.environ["GB_TEST_SET_INSIDE"] == "kept"
