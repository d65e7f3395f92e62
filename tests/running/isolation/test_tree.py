"""What a policy starts ends with its trial, whatever session it moved to: a child started in a
new session and a double-forked grandchild that called setsid are gone before the next trial and
after the run, in the sandbox and in a plain process; a hung policy's processes end with its
killed worker."""

from __future__ import annotations

import os
import secrets
import time

import pytest

from graspbench.running.isolation import sandbox
from graspbench.running.runner import run
from graspbench.running.store import load

SPAWNER = """
import os
import subprocess
import time

from graspbench.policies.random_policy import RandomPolicy

MARK = {mark!r}


def marked():
    found = []
    for pid in os.listdir("/proc"):
        try:
            with open(f"/proc/{{pid}}/cmdline", "rb") as f:
                cmd = f.read()
            with open(f"/proc/{{pid}}/stat") as f:
                state = f.read().rpartition(")")[2].split()[0]
        except (OSError, IndexError):
            continue
        if MARK.encode() in cmd and state != "Z":
            found.append(int(pid))
    return found


class Spawner(RandomPolicy):
    name = "spawner"

    def predict(self, observation):
        left = marked()
        if left:
            raise RuntimeError(f"an earlier trial's processes still run: {{left}}")
        subprocess.Popen(["sleep", MARK], start_new_session=True)
        child = os.fork()
        if child == 0:  # a double fork: the grandchild leaves its parent and its session
            os.setsid()
            if os.fork() == 0:
                os.execvp("sleep", ["sleep", MARK])
            os._exit(0)
        os.waitpid(child, 0)
        deadline = time.time() + 5
        while len(marked()) < 2:
            if time.time() > deadline:
                raise RuntimeError("the two processes did not start")
            time.sleep(0.01)
        {then}
        return super().predict(observation)
"""


def _marked(mark: str) -> list[int]:
    found = []
    for pid in os.listdir("/proc"):
        try:
            cmd = open(f"/proc/{pid}/cmdline", "rb").read()
            state = open(f"/proc/{pid}/stat").read().rpartition(")")[2].split()[0]
        except (OSError, IndexError):
            continue
        if mark.encode() in cmd and state != "Z":
            found.append(int(pid))
    return found


def _gone(mark: str, within_s: float = 5.0) -> bool:
    deadline = time.time() + within_s
    while _marked(mark):
        if time.time() > deadline:
            return False
        time.sleep(0.05)
    return True


def _spawner(tmp_path, then: str = "") -> tuple[str, str]:
    mark = f"300.{secrets.randbelow(10 ** 9):09d}"  # a sleep of 300 s that names this test's processes
    src = tmp_path / "spawner.py"
    src.write_text(SPAWNER.format(mark=mark, then=then or "pass"))
    return f"{src}:Spawner", mark


@pytest.mark.parametrize("how", ["process", pytest.param("sandbox", marks=pytest.mark.skipif(
    bool(sandbox.unusable()), reason=f"no sandbox here: {sandbox.unusable()}"))])
def test_the_processes_a_policy_starts_end_with_its_trial_whatever_session_they_moved_to(tmp_path, how):
    spec, mark = _spawner(tmp_path)
    try:
        out = run("ur5-wrist-single", [spec], 2, seed=0, workers=1, out=tmp_path / "run", progress=False,
                  isolation=how)
        df = load(out)
        # trial 1 found none of trial 0's processes running, and started its own
        assert len(df) == 2 and not (df["failure"] == "policy_error").any(), list(df["detail"])
        assert _gone(mark), f"processes outlived the run: {_marked(mark)}"
    finally:
        for pid in _marked(mark):
            os.kill(pid, 9)


def test_a_hung_policys_processes_end_with_its_killed_worker(tmp_path):
    spec, mark = _spawner(tmp_path, then="time.sleep(1e6)")
    try:
        out = run("ur5-wrist-single", [spec], 1, seed=0, workers=1, out=tmp_path / "run", progress=False,
                  trial_timeout_s=3, isolation="process")
        assert list(load(out)["failure"]) == ["timeout"]
        assert _gone(mark), f"processes outlived the killed worker: {_marked(mark)}"
    finally:
        for pid in _marked(mark):
            os.kill(pid, 9)


def test_what_a_policy_started_ends_even_when_it_killed_its_hosts_keeper(tmp_path):
    """Outside the sandbox the keeper holds the policy's processes together; a policy that kills
    it leaves its orphans to the worker, which ends them after the trial all the same."""
    spec, mark = _spawner(tmp_path, then="os.kill(os.getppid(), 9); time.sleep(5)")
    try:
        out = run("ur5-wrist-single", [spec], 2, seed=0, workers=1, out=tmp_path / "run", progress=False,
                  isolation="process")
        # trial 1 (a new host) found none of trial 0's processes, else it would have said so
        assert list(load(out)["detail"]) == ["policy raised PolicyProcessError: its process ended inside predict "
                                             "(killed by SIGKILL)"] * 2
        assert _gone(mark), f"processes outlived the run: {_marked(mark)}"
    finally:
        for pid in _marked(mark):
            os.kill(pid, 9)
