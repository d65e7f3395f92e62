"""A Ray cluster started as the README starts one: ``ray start --head`` on this machine, a second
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
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from graspbench.results import load
from graspbench.runner import run
from tests.test_runner import _key

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds a node's processes in /proc")

#: Seconds a node may take to say it is up.
NODE_START_S = 90.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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
    have started another meanwhile)."""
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
    from graspbench.backends.base import worker_env

    ray_cli = shutil.which("ray", path=str(Path(sys.executable).parent)) or shutil.which("ray")
    if ray_cli is None:
        pytest.skip("no `ray` command beside this Python")
    env = {**os.environ, **worker_env(), "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(16)}
    temp = tempfile.mkdtemp(prefix="gbray-", dir="/tmp")  # short: Ray's socket paths live below it
    logs = tmp_path_factory.mktemp("ray-cluster")
    port = _free_port()
    # node deaths noticed within about 2 s instead of Ray's default 15 s or so
    health = {"health_check_period_ms": 500, "health_check_timeout_ms": 500, "health_check_failure_threshold": 3}
    head = _start_node([ray_cli, "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
                        "--disable-usage-stats", f"--temp-dir={temp}", f"--system-config={json.dumps(health)}"],
                       env, logs / "head.log")
    node = None
    try:
        node = _start_node([ray_cli, "start", f"--address=127.0.0.1:{port}", "--num-cpus=1", "--disable-usage-stats"],
                           env, logs / "node.log")
        yield f"127.0.0.1:{port}", env, node
    finally:
        for proc in (node, head):
            if proc is not None:
                _kill_tree(proc)
        shutil.rmtree(temp, ignore_errors=True)


def _cli(address: str, out: Path, policies: list[str], trials: int, seed: int, *extra: str) -> list[str]:
    """``graspbench run`` on 3 workers in a driver process of its own, joining ``address``."""
    code = "import sys; from graspbench.cli import main; sys.exit(main(sys.argv[1:]))"
    named = [arg for p in policies for arg in ("--policy", p)]
    return [sys.executable, "-c", code, "run", "--suite", "seed000-single", *named, "--trials", str(trials), "--seed",
            str(seed), "--workers", "3", "--backend", "ray", "--address", address, "--out", str(out), "--no-progress",
            *extra]


def test_workers_on_both_nodes_reach_the_policy_server_with_the_records_of_a_run_without_it(tmp_path, cluster):
    """Three workers over the two nodes (one on the second) and the server's actor: every
    prediction of a built-in net and of a policy file (packed to the server) goes over TCP."""
    pytest.importorskip("torch")
    address, env, _ = cluster
    policies = ["ggcnn2", f"{Path(__file__).parent / 'data' / 'batching_policy.py'}:NearestPixel"]
    out = tmp_path / "served"
    done = subprocess.run(_cli(address, out, policies, 3, 4, "--policy-server"), env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    local = run("seed000-single", policies, 3, seed=4, workers=2, out=tmp_path / "local", progress=False)
    assert _key(load(out)).equals(_key(load(local)))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["policy_server"]["served"] == ["ggcnn2", "nearest-pixel"]
    assert sum(int(n) * k for n, k in manifest["policy_server_batches"].items()) >= 6


def test_a_node_lost_mid_run_loses_no_trial_and_the_run_gives_the_local_pools_records(tmp_path, cluster):
    """Three workers on a head of 2 CPUs and a node of 1 (so one actor is on the node); once a third
    of the records are on disk, the node and everything on it are killed. The run ends normally:
    every trial once, the local pool's records, and the trials the lost node held re-run
    (``reran``)."""
    address, env, node = cluster
    trials, out = 20, tmp_path / "run"
    driver = subprocess.Popen(_cli(address, out, ["random", "centroid-pca"], trials, 5), env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    jsonl, deadline = out / "trials.jsonl", time.monotonic() + 180
    while not (jsonl.exists() and len(jsonl.read_text().splitlines()) >= 2 * trials // 3):
        assert driver.poll() is None and time.monotonic() < deadline, driver.communicate()
        time.sleep(0.02)
    _kill_tree(node)
    stdout, stderr = driver.communicate(timeout=300)
    assert driver.returncode == 0, stderr[-3000:]
    df = load(out)
    assert len(df) == 2 * trials and not df.duplicated(["trial_id", "policy"]).any()
    local = run("seed000-single", ["random", "centroid-pca"], trials, seed=5, workers=2, out=tmp_path / "local",
                progress=False)
    assert _key(df).equals(_key(load(local)))
    reran = json.loads((out / "manifest.json").read_text()).get("reran", [])
    assert len(reran) == 1 and "1 trial(s)" in stderr  # the one trial the node's actor held
