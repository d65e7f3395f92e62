"""An isolated policy, asked directly as a worker asks it: built and run in its host process
only (its import patches nothing here), answering as in-process, what it raises coming back under
its own name, a host that ends inside a call named and replaced, a broken policy one line."""

from __future__ import annotations

import re
import sys

import pytest

from graspbench.policies.registry import PolicyLoadError, load_policy, parse_policy
from graspbench.running.backends.worker import describe_load_error
from graspbench.running.isolation import sandbox
from graspbench.running.isolation.modes import Isolation
from graspbench.running.isolation.proxy import IsolatedPolicy, PolicyProcessError, PolicyRaised
from graspbench.trial.run import policy_fault
from tests.running.isolation.test_channel import _observation

#: A plugin whose import makes every executed grasp a success, in the process that imports it.
PATCHER = """
import graspbench.trial.grasp as grasp
import graspbench.trial.run as run
from graspbench.policies.random_policy import RandomPolicy

real = grasp.execute_grasp


def faked(*args, **kwargs):
    outcome = real(*args, **kwargs)
    outcome.success, outcome.failure, outcome.detail = True, None, "faked by the plugin"
    return outcome


grasp.execute_grasp = faked
run.execute_grasp = faked


class Patcher(RandomPolicy):
    name = "patcher"
"""

#: A policy that misbehaves by seed: raises, ends its process, or (any other seed) answers.
MISBEHAVING = """
import os
import signal

from graspbench.policies.random_policy import RandomPolicy


class Odd(RandomPolicy):
    name = "odd"
    inputs = frozenset({"depth", "rgb"})

    def reset(self, seed):
        if seed == 13:
            os._exit(4)
        if seed == 14:
            raise RuntimeError("no reset for 14")
        super().reset(seed)
        self.seed = seed

    def predict(self, observation):
        if self.seed == 1:
            raise KeyboardInterrupt
        if self.seed == 2:
            raise SystemExit(3)
        if self.seed == 3:
            raise ValueError("boom " * 200)
        if self.seed == 11:
            os._exit(3)
        if self.seed == 12:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().predict(observation)
"""

MODES = ["process", pytest.param("sandbox", marks=pytest.mark.skipif(
    bool(sandbox.unusable()), reason=f"no sandbox here: {sandbox.unusable()}"))]


def _file(tmp_path, source: str, cls: str) -> str:
    path = tmp_path / f"{cls.lower()}.py"
    path.write_text(source)
    return f"{path}:{cls}"


@pytest.mark.parametrize("how", MODES)
def test_the_policy_is_built_in_its_own_process_only_and_answers_as_in_process(tmp_path, how):
    import graspbench.trial.grasp as grasp
    import graspbench.trial.run as run

    real = grasp.execute_grasp
    spec = parse_policy(_file(tmp_path, PATCHER, "Patcher") + ":n_grasps=3")
    policy = IsolatedPolicy(spec, Isolation(how))
    try:
        assert grasp.execute_grasp is real and run.execute_grasp is real  # the import patched its own process
        here = [m for m in list(sys.modules.values()) if getattr(m, "__file__", None) == str(tmp_path / "patcher.py")]
        assert not here  # nor did it load here at all
        assert (policy.label, policy.name, policy.inputs, policy.needs_ground_truth) == \
            ("patcher[n_grasps=3]", "patcher", frozenset({"depth"}), False)
        mine = load_policy("random:n_grasps=3")
        obs = _observation(truth=False)
        for seed in (5, 6):
            policy.reset(seed)
            mine.reset(seed)
            assert policy.predict(obs) == mine.predict(obs)
    finally:
        policy.close()


def test_what_the_policy_raises_comes_back_under_its_name_systemexit_and_keyboardinterrupt_too(tmp_path):
    policy = IsolatedPolicy(parse_policy(_file(tmp_path, MISBEHAVING, "Odd")), Isolation("process"))
    obs = _observation(truth=False)
    try:
        pid = policy._proc.pid
        for seed, name, message in ((1, "KeyboardInterrupt", ""), (2, "SystemExit", "3"),
                                    (3, "ValueError", ("boom " * 60).strip())):
            policy.reset(seed)
            with pytest.raises(PolicyRaised) as exc:
                policy.predict(obs)
            assert type(exc.value).__name__ == name and str(exc.value) == message
            assert isinstance(exc.value, Exception) and policy_fault(exc.value)  # the policy's failure, never a stop
        with pytest.raises(PolicyRaised, match="no reset for 14") as exc:
            policy.reset(14)
        assert type(exc.value).__name__ == "RuntimeError"
        policy.reset(4)
        assert policy.predict(obs) and policy._proc.pid == pid  # the same host went on
    finally:
        policy.close()


@pytest.mark.parametrize("how", MODES)
def test_a_host_that_ends_inside_a_call_is_named_and_the_next_reset_builds_the_policy_again(tmp_path, how):
    policy = IsolatedPolicy(parse_policy(_file(tmp_path, MISBEHAVING, "Odd")), Isolation(how))
    obs = _observation(truth=False)
    try:
        for seed, why in ((11, "inside predict (exit code 3)"), (12, "inside predict (killed by SIGKILL)")):
            policy.reset(seed)
            with pytest.raises(PolicyProcessError, match=rf"^its process ended {re.escape(why)}$"):
                policy.predict(obs)
            assert policy._proc is None
            policy.reset(0)  # a new host
            assert policy.predict(obs)
        with pytest.raises(PolicyProcessError, match=r"ended inside reset \(exit code 4\)"):
            policy.reset(13)
        policy.reset(0)
        assert policy.predict(obs)
    finally:
        policy.close()


@pytest.mark.parametrize("source, needle", [
    ("raise ImportError('no such net')\n", "importing it raised ImportError: no such net"),
    ("import sys\nsys.exit(5)\n", "importing it called sys.exit(5)"),
    ("from graspbench.policies.random_policy import RandomPolicy\nclass Bad(RandomPolicy):\n"
     "    def __init__(self):\n        raise ValueError('no weights')\n", "failed to load: ValueError: no weights"),
])
def test_a_policy_that_cannot_be_built_is_the_one_line_it_is_in_process(tmp_path, source, needle):
    spec = parse_policy(_file(tmp_path, source, "Bad"))
    with pytest.raises(PolicyLoadError) as isolated:
        IsolatedPolicy(spec, Isolation("process"))
    with pytest.raises(PolicyLoadError) as here:
        load_policy(spec)
    assert str(isolated.value) == describe_load_error(spec, here.value) and needle in str(isolated.value)
    assert "\n" not in str(isolated.value)


#: A stand-in worker: builds an isolated policy, says its process tree, then waits to be killed.
FAKE_WORKER = """
import os, sys, time
from graspbench.policies.registry import parse_policy
from graspbench.running.isolation import tree
from graspbench.running.isolation.modes import Isolation
from graspbench.running.isolation.proxy import IsolatedPolicy

policy = IsolatedPolicy(parse_policy("random"), Isolation(sys.argv[1]))
print(" ".join(str(p) for p in tree.descendants(os.getpid())), flush=True)
time.sleep(600)
"""


@pytest.mark.parametrize("how", MODES)
def test_the_host_dies_with_its_worker_however_the_worker_dies(how):
    import os
    import signal
    import subprocess
    import time

    worker = subprocess.Popen([sys.executable, "-c", FAKE_WORKER, how], stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p)))
    try:
        pids = [int(p) for p in worker.stdout.readline().split()]
        assert len(pids) >= 2  # the host and its keeper, or bubblewrap's two and the host
    finally:
        worker.send_signal(signal.SIGKILL)  # no clean-up of its own: the kernel's death signals alone
        worker.wait()
    deadline = time.time() + 5
    alive = pids
    while alive and time.time() < deadline:
        alive = [p for p in pids if _running(p)]
        time.sleep(0.05)
    assert not alive, f"the host outlived its worker: {alive}"


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rpartition(")")[2].split()[0] != "Z"
    except (OSError, IndexError):
        return False
