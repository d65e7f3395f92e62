"""A Ray cluster started as docs/running.md starts one: ``ray start --head`` on this machine, a second
node joining it with ``ray start --address``, both with the actors' environment and Ray's token
authentication (a token of the test's own). Runs join it by address: workers on both nodes reach
the policy server, and, last, the second node is lost mid-run as a machine is, every process of
it killed at once.

Linux only (processes are found through ``/proc``); skipped without Ray.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from graspbench.running.runner import run
from graspbench.running.store import load
from tests.running.test_ray_backend import cli_argv, free_port
from tests.running.test_runner import _key

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds a node's processes in /proc")

#: Seconds a node may take to say it is up.
NODE_START_S = 90.0


def _descendants(pid: int) -> list[int]:
    """``pid`` and every process below it, from ``/proc``'s parent links."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            children.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(entry))
    found, todo = [], [pid]
    while todo:
        p = todo.pop()
        found.append(p)
        todo.extend(children.get(p, []))
    return found


def _kill_tree(proc: subprocess.Popen) -> None:
    """SIGKILL ``proc`` and everything below it, as a machine that is lost (twice: a process may
    have started another meanwhile); nothing once ``proc`` has been reaped (its pid may be another's)."""
    if proc.returncode is not None:
        return
    for _ in range(2):
        for pid in _descendants(proc.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    proc.wait(timeout=30)


def _start_node(argv: list[str], env: dict, log: Path) -> subprocess.Popen:
    """``ray start ... --block``, returned once it says the node is up."""
    out = open(log, "w")
    proc = subprocess.Popen([*argv, "--block"], env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    out.close()
    deadline = time.monotonic() + NODE_START_S
    while "Ray runtime started" not in log.read_text():
        if proc.poll() is not None or time.monotonic() > deadline:
            _kill_tree(proc)
            pytest.fail(f"{' '.join(argv[1:3])} did not start:\n{log.read_text()[-3000:]}")
        time.sleep(0.1)
    return proc


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """(head address, the environment its machines and drivers share, the second node's process);
    the module's last test loses the node."""
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'graspbench[ray]')")
    from graspbench.running.backends.base import worker_env

    ray_cli = shutil.which("ray", path=str(Path(sys.executable).parent)) or shutil.which("ray")
    if ray_cli is None:
        pytest.skip("no `ray` command beside this Python")
    env = {**os.environ, **worker_env(), "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(16)}
    temp = tempfile.mkdtemp(prefix="gbray-", dir="/tmp")  # short: Ray's socket paths live below it
    logs = tmp_path_factory.mktemp("ray-cluster")
    port = free_port()
    # a lost node noticed within about 5 s instead of Ray's 15 s or so (a check a second, 5 missed in a row)
    health = {"health_check_period_ms": 1000, "health_check_timeout_ms": 3000, "health_check_failure_threshold": 5}
    head = node = None
    try:
        head = _start_node([ray_cli, "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
                            "--disable-usage-stats", f"--temp-dir={temp}", f"--system-config={json.dumps(health)}"],
                           env, logs / "head.log")
        node = _start_node([ray_cli, "start", f"--address=127.0.0.1:{port}", "--num-cpus=1", "--disable-usage-stats"],
                           env, logs / "node.log")
        yield f"127.0.0.1:{port}", env, node
    finally:
        for proc in (node, head):
            if proc is not None:
                _kill_tree(proc)
        shutil.rmtree(temp, ignore_errors=True)


NODE_NOTE = """
from pathlib import Path
from graspbench.policies.random_policy import RandomPolicy

class NodeNote(RandomPolicy):
    name = "node-note"

    def predict(self, observation):
        import time

        import ray
        if ray.is_initialized():  # in a Ray actor: a file named by the node it runs on
            Path({folder!r}, ray.get_runtime_context().get_node_id()).touch()
        # a second a prediction: the head's workers cannot take every NodeNote trial before the
        # second node's worker, the last to start, asks for one (the records do not depend on it)
        time.sleep(1.0)
        return super().predict(observation)
"""


def test_workers_on_both_nodes_reach_the_policy_server_with_the_records_of_a_run_without_it(tmp_path, cluster):
    """Three workers over the two nodes (one on the second, as a policy in the workers notes) and the
    server's actor: every prediction of a built-in net and of a policy file (packed to the server)
    goes to it over TCP, with the records of a local run without the server. The policy files run
    in the workers (isolation none): the server serves only those, and NodeNote notes its node
    from inside the Ray actor."""
    pytest.importorskip("torch")
    address, env, _ = cluster
    nodes = tmp_path / "nodes"
    nodes.mkdir()
    (tmp_path / "node_note.py").write_text(NODE_NOTE.format(folder=str(nodes)))
    policies = ["ggcnn2", f"{Path(__file__).parents[1] / 'data' / 'batching_policy.py'}:NearestPixel",
                f"{tmp_path / 'node_note.py'}:NodeNote"]
    out = tmp_path / "served"
    done = subprocess.run(cli_argv(address, out, 6, policies=policies, seed=4, workers=3, extra=("--policy-server", "--isolation", "none")),
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert len(list(nodes.iterdir())) == 2  # workers on both nodes
    local = run("ur5-wrist-single", policies, 6, seed=4, workers=2, out=tmp_path / "local", progress=False,
                isolation="none")
    assert _key(load(out)).equals(_key(load(local)))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["policy_server"]["served"] == ["ggcnn2", "nearest-pixel"]
    assert sum(int(n) * k for n, k in manifest["policy_server_batches"].items()) == 12


def test_a_node_lost_mid_run_loses_no_trial_and_the_run_gives_the_local_pools_records(tmp_path, cluster):
    """Three workers on a head of 2 CPUs and a node of 1 (so one actor is on the node); once a third
    of the records are on disk, the node and everything on it are killed. The run ends normally:
    every trial once, the local pool's records, and the one trial the node's actor held re-run
    (``reran``)."""
    address, env, node = cluster
    trials, out = 20, tmp_path / "run"
    driver = subprocess.Popen(cli_argv(address, out, trials, seed=5, workers=3), env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    try:
        jsonl, deadline = out / "trials.jsonl", time.monotonic() + 180
        while not (jsonl.exists() and len(jsonl.read_text().splitlines()) >= 2 * trials // 3):
            assert driver.poll() is None, driver.stderr.read()[-3000:]
            assert time.monotonic() < deadline, "the run recorded too little within 180 s"
            time.sleep(0.02)
        _kill_tree(node)
        _, stderr = driver.communicate(timeout=300)
    finally:
        driver.kill()
        driver.wait()
    assert driver.returncode == 0, stderr[-3000:]
    df = load(out)
    assert len(df) == 2 * trials and not df.duplicated(["trial_id", "policy"]).any()
    local = run("ur5-wrist-single", ["random", "centroid-pca"], trials, seed=5, workers=2, out=tmp_path / "local",
                progress=False)
    assert _key(df).equals(_key(load(local)))
    reran = json.loads((out / "manifest.json").read_text()).get("reran", [])
    assert len(reran) == 1 and f"{out} holds 1 trial(s) re-run" in stderr
