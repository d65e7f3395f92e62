"""The policy server: batches from several clients, answers equal to the policy's own, the
records of a run equal without it (also when one prediction hangs or kills the server's
predictor), and one-line errors."""

from __future__ import annotations

import json
import multiprocessing
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from graspbench.observation import Observation
from graspbench.policies.registry import load_policy, parse_policy
from graspbench.record import Failure
from graspbench.running.backends.policy_server import PolicyServer, PolicyServerError, ServedPolicy, ServerUnreachable
from graspbench.trial.executor import TrialAbort

HOST_TIMED = ["cycle_s", "perception_s", "capture_s", "predict_s", "select_s", "wall_s"]
POLICY = f"{Path(__file__).parents[1] / 'data' / 'batching_policy.py'}:NearestPixel"


def _observation(rng) -> Observation:
    depth = rng.uniform(0.5, 0.7, (24, 32)).astype(np.float32)
    return Observation(rgb=np.zeros((24, 32, 3), np.uint8), depth=depth, K=np.eye(3), T_world_camera=np.eye(4),
                       table_height=0.0, workspace_min=np.zeros(3), workspace_max=np.ones(3))


def test_the_server_batches_requests_of_several_workers_and_answers_each_its_own():
    spec = parse_policy(POLICY)
    direct = load_policy(spec)
    rng = np.random.default_rng(0)
    obs = [[_observation(rng) for _ in range(5)] for _ in range(3)]
    with PolicyServer([spec, parse_policy("centroid-pca")], max_batch=3, wait_s=0.2) as server:
        assert list(server.served) == [spec]  # centroid-pca does not batch: it stays in the workers
        assert server.served[spec] == "nearest-pixel"
        clients = [ServedPolicy(spec, server.address) for _ in range(3)]
        assert clients[0].name == "nearest-pixel" and clients[0].inputs == {"depth"}
        answers: dict[int, list] = {}
        barrier = threading.Barrier(3)

        def ask(i):
            barrier.wait()
            answers[i] = [clients[i].predict(o) for o in obs[i]]

        threads = [threading.Thread(target=ask, args=(i,)) for i in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        for i in range(3):
            assert answers[i] == [direct.predict(o) for o in obs[i]]
        stats = server.stats()
        assert sum(n * k for n, k in stats.items()) == 15
        assert max(stats) > 1 and max(stats) <= 3  # batches were formed, none over max_batch
        with pytest.raises(PolicyServerError, match="is not served here"):
            ServedPolicy(parse_policy("centroid-pca"), server.address)
        bad = _observation(rng)
        bad.depth[0, 0] = np.nan
        answers.clear()

        def ask_bad(i):
            barrier.wait()
            try:
                answers[i] = clients[i].predict(bad if i == 1 else obs[i][0])
            except PolicyServerError as exc:
                answers[i] = exc

        threads = [threading.Thread(target=ask_bad, args=(i,)) for i in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        # the bad image fails alone: the others of its batch are answered as unserved
        assert isinstance(answers[1], PolicyServerError) and "a depth image with NaN" in str(answers[1])
        assert answers[0] == direct.predict(obs[0][0]) and answers[2] == direct.predict(obs[2][0])
        address = server.address
    with pytest.raises(TrialAbort, match="gone") as lost:  # the harness's failure, not the policy's
        clients[0].predict(obs[0][0])
    assert lost.value.failure == Failure.ERROR
    with pytest.raises(ServerUnreachable, match="cannot reach the policy server"):
        ServedPolicy(spec, address)
    # a worker that meets its first served trial after the server is gone records the harness's error too
    from graspbench.running.backends import worker
    from graspbench.running.backends.base import Task

    task = Task(suite="ur5-wrist-single", policy=spec, label="nearest-pixel", trial_id="t", seed=0, index=0,
                timeout_s=60.0, server=address)
    outcome = worker.prepare(task)
    assert outcome.failure == Failure.ERROR and "cannot reach the policy server" in outcome.detail


def test_a_server_on_tcp_answers_as_on_a_socket_and_only_to_its_key():
    """The Ray backend's server (workers on other machines) listens on a TCP port instead."""
    from dataclasses import replace

    spec = parse_policy(POLICY)
    direct = load_policy(spec)
    obs = [_observation(np.random.default_rng(k)) for k in range(3)]
    with PolicyServer([spec], host="127.0.0.1", handshake_s=4.0) as server:
        a = server.address
        assert a.path == "" and a.host == "127.0.0.1" and a.port > 0 and a.target == ("127.0.0.1", a.port)
        client = ServedPolicy(spec, a)
        assert [client.predict(o) for o in obs] == [direct.predict(o) for o in obs]
        assert sum(server.stats().values()) == 3
        with pytest.raises(PolicyServerError, match=f"cannot reach the policy server at 127.0.0.1:{a.port}"):
            ServedPolicy(spec, replace(a, authkey=b"not the key"))
        import socket

        with socket.create_connection((a.host, a.port)) as stray:  # not a client at all: bytes, then gone
            stray.sendall(b"GET / HTTP/1.1\r\n\r\n")
        assert client.predict(obs[0]) == direct.predict(obs[0])  # strangers cost the others nothing
        assert ServedPolicy(spec, a).predict(obs[1]) == direct.predict(obs[1])  # and new workers still connect
        t_silent = time.monotonic()
        with socket.create_connection((a.host, a.port)) as silent:  # connects, says nothing, stays
            answers: list = []
            newcomer = threading.Thread(target=lambda: answers.append(ServedPolicy(spec, a).predict(obs[2])),
                                        daemon=True)
            newcomer.start()
            newcomer.join(30.0)
            # admitted while the silent one still holds its handshake (one at a time, it would wait 4 s)
            assert answers == [direct.predict(obs[2])] and time.monotonic() - t_silent < 3.0
            silent.settimeout(30.0)
            heard = b""
            while chunk := silent.recv(4096):  # the server's challenge, then the end: dropped at 4 s
                heard += chunk
            assert heard and 3.5 < time.monotonic() - t_silent < 15.0
        # a worker admitted long before keeps its connection past its own handshake's time limit
        assert client.predict(obs[1]) == direct.predict(obs[1])


def test_a_server_loads_a_stand_in_under_the_runs_own_spec(tmp_path):
    """A policy file unpacked on the server's machine is served under the spec the run named."""
    import shutil

    spec = parse_policy(f"{tmp_path / 'on-the-driver-only.py'}:NearestPixel")  # no such file here
    copy = tmp_path / "elsewhere.py"
    shutil.copy(POLICY.rpartition(":")[0], copy)
    local = parse_policy(f"{copy}:NearestPixel")
    obs = _observation(np.random.default_rng(1))
    with PolicyServer([spec], load_as={spec: local}) as server:
        assert server.served == {spec: "nearest-pixel"}
        assert ServedPolicy(spec, server.address).predict(obs) == load_policy(local).predict(obs)
    with pytest.raises(PolicyServerError, match="could not load its policies: .*none.py"):  # one line, no traceback
        PolicyServer([spec], load_as={spec: parse_policy(f"{tmp_path / 'none.py'}:NearestPixel")}).start()


def test_a_batch_that_hangs_or_kills_the_predictor_is_re_run_image_by_image_and_the_server_goes_on(tmp_path,
                                                                                                      monkeypatch):
    import graspbench.running.backends.policy_server as server_module
    from tests.misbehaving_served import name_by_depth, policy_file

    class Mirrored(Exception):
        pass

    def end_as(code):  # in place of ending this process as the predictor ended
        raise Mirrored(code)

    monkeypatch.setattr(server_module, "_end_as", end_as)
    folder = tmp_path / "policy"
    spec = parse_policy(policy_file(folder, "Victim", "hang", -1))
    direct = load_policy(spec)
    rng = np.random.default_rng(1)
    obs = [_observation(rng) for _ in range(3)]
    expected = [direct.predict(o) for o in obs]
    with PolicyServer([spec], max_batch=3, wait_s=0.5, hang_s=1.0) as server:
        clients = [ServedPolicy(spec, server.address) for _ in range(3)]
        barrier = threading.Barrier(3)

        def ask_all(waited=(0, 1, 2)) -> dict:
            answers: dict = {}

            def ask(i):
                barrier.wait()
                try:
                    answers[i] = clients[i].predict(obs[i])
                except Exception as exc:
                    answers[i] = exc

            threads = [threading.Thread(target=ask, args=(i,), daemon=True) for i in range(3)]
            for t in threads:
                t.start()
            for i in waited:
                threads[i].join(8)
            return answers

        name_by_depth(folder, "exit", obs[1].depth)
        answers = ask_all()  # one batch of 3 that ends the predictor: re-run alone, only image 1 ends it again
        assert isinstance(answers[1], Mirrored) and answers[1].args == (3,)
        assert answers[0] == expected[0] and answers[2] == expected[2]
        name_by_depth(folder, "hang", obs[1].depth)
        hung = ask_all(waited=(0, 2))  # image 1 hangs alone too: never answered
        assert 1 not in hung and hung[0] == expected[0] and hung[2] == expected[2]
        name_by_depth(folder, "none", obs[1].depth)
        clients[1] = ServedPolicy(spec, server.address)  # in place of the worker the backend would end
        assert ask_all() == dict(enumerate(expected))  # a fresh predictor batches as before
        assert server.stats() == {3: 3, 1: 6}  # the two failed batches of 3 were re-run as 3 of 1 each


@pytest.mark.parametrize("code", [3, -signal.SIGSEGV])
def test_a_worker_whose_prediction_ended_the_predictor_ends_the_same_way(code):
    from graspbench.running.backends.policy_server import _end_as

    proc = multiprocessing.get_context("spawn").Process(target=_end_as, args=(code,))
    proc.start()
    proc.join(30)
    assert proc.exitcode == code


def test_bad_server_settings_and_a_policy_that_cannot_load_are_one_line_errors():
    with pytest.raises(PolicyServerError, match="max_batch must be an integer >= 1"):
        PolicyServer([parse_policy(POLICY)], max_batch=0)
    with pytest.raises(PolicyServerError, match="wait must be a number of seconds >= 0"):
        PolicyServer([parse_policy(POLICY)], wait_s=-1)
    with pytest.raises(PolicyServerError, match="handshake limit must be a number of seconds > 0"):
        PolicyServer([parse_policy(POLICY)], handshake_s=0)
    with pytest.raises(PolicyServerError, match="could not load its policies: .*no option 'nope'"):
        PolicyServer([parse_policy("ggcnn2:nope=1")]).start()


def test_a_run_with_the_server_records_what_a_run_without_it_does(tmp_path):
    pytest.importorskip("torch")
    from graspbench.running.runner import RunError, run
    from graspbench.running.store import load

    policies = ["ggcnn2", "centroid-pca"]
    frames = {}
    for served in (False, True):
        out = run("ur5-wrist-single", policies, 3, seed=5, workers=2, out=tmp_path / str(served), progress=False,
                  policy_server=served)
        df = load(out).sort_values(["trial_id", "policy"]).reset_index(drop=True)
        frames[served] = df.drop(columns=HOST_TIMED)
        manifest = json.loads((out / "manifest.json").read_text())["config"]
        if served:
            assert manifest["policy_server"]["served"] == ["ggcnn2"] and manifest["policy_server"]["max_batch"] == 2
            batches = json.loads((out / "manifest.json").read_text())["policy_server_batches"]
            assert sum(int(n) * k for n, k in batches.items()) >= 3  # every ggcnn2 prediction went through it
        else:
            assert "policy_server" not in manifest
    assert len(frames[True]) == 6 and "grasp_yaw" in frames[True] and "detail" in frames[True]
    assert frames[True].equals(frames[False])  # every column but the host's clock, to the last bit
    with pytest.raises(RunError, match="server batch must be an integer >= 1"):
        run("ur5-wrist-single", policies, 1, out=tmp_path / "x", policy_server=True, server_batch=0)


def _runs_with_a_victim(tmp_path, action: str, timeout_s: float) -> tuple[dict, int]:
    """The records of a 4-trial 2-worker run of a policy that does ``action`` in trial 1 only,
    without the server and with it (host-timed columns dropped), and the victim's scene seed."""
    from graspbench.running.runner import run, trial_seed
    from graspbench.running.store import load
    from graspbench.trial.run import trial_seeds
    from tests.misbehaving_served import name_by_observation, policy_file

    seed = trial_seed(0, 1)
    folder = tmp_path / "policy"
    spec = policy_file(folder, "Victim", action, trial_seeds(seed)[0])
    frames = {}
    for served in (False, True):
        out = run("ur5-wrist-single", [spec], 4, seed=0, workers=2, out=tmp_path / str(served), progress=False,
                  trial_timeout_s=timeout_s, policy_server=served, isolation="none")  # served: only in-process ones
        frames[served] = load(out).sort_values("trial_id").reset_index(drop=True).drop(columns=HOST_TIMED)
        if served:
            assert json.loads((out / "manifest.json").read_text())["config"]["policy_server"]["served"] == ["victim"]
        else:  # the same trial, named by its observation for the server
            name_by_observation(folder, action, trial_seeds(seed)[0])
    return frames, seed


def test_a_served_prediction_that_hangs_costs_its_trial_the_time_limit_and_no_other_trial(tmp_path):
    frames, victim = _runs_with_a_victim(tmp_path, "hang", 6)
    served = frames[True]
    row = served[served["seed"] == victim].iloc[0]
    assert row["failure"] == "timeout" and "6 s wall-clock limit" in row["detail"]
    assert not served[served["seed"] != victim]["failure"].isin(["timeout", "error"]).any()
    assert served.equals(frames[False])  # the hung trial's record too, and every other to the last bit


def test_a_served_prediction_that_kills_the_server_is_the_policy_error_it_is_unserved(tmp_path):
    frames, victim = _runs_with_a_victim(tmp_path, "exit", 30)
    served = frames[True]
    row = served[served["seed"] == victim].iloc[0]
    # as a policy that kills its worker: re-run once alone, then the policy's failed attempt
    assert row["failure"] == "policy_error" and "policy ended its worker process (exit code 3)" in row["detail"]
    assert "again when re-run alone" in row["detail"]
    assert not served[served["seed"] != victim]["failure"].isin(["timeout", "error", "policy_error"]).any()
    assert served.equals(frames[False])
