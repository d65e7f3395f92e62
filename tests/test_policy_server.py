"""The policy server: batches from several clients, answers equal to the policy's own, the
records of a run equal without it, and one-line errors."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from graspbench.executor import TrialAbort
from graspbench.observation import Observation
from graspbench.record import Failure
from graspbench.policies.registry import load_policy, parse_policy
from graspbench.backends.policy_server import PolicyServer, PolicyServerError, ServedPolicy

HOST_TIMED = ["cycle_s", "perception_s", "capture_s", "predict_s", "select_s", "wall_s"]
POLICY = f"{Path(__file__).parent / 'data' / 'batching_policy.py'}:NearestPixel"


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
    with pytest.raises(PolicyServerError, match="cannot reach the policy server"):
        ServedPolicy(spec, address)


def test_bad_server_settings_and_a_policy_that_cannot_load_are_one_line_errors():
    with pytest.raises(PolicyServerError, match="max_batch must be an integer >= 1"):
        PolicyServer([parse_policy(POLICY)], max_batch=0)
    with pytest.raises(PolicyServerError, match="wait must be a number of seconds >= 0"):
        PolicyServer([parse_policy(POLICY)], wait_s=-1)
    with pytest.raises(PolicyServerError, match="could not load its policies: .*no option 'nope'"):
        PolicyServer([parse_policy("ggcnn2:nope=1")]).start()


def test_a_run_with_the_server_records_what_a_run_without_it_does(tmp_path):
    pytest.importorskip("torch")
    from graspbench.results import load
    from graspbench.runner import RunError, run

    policies = ["ggcnn2", "centroid-pca"]
    frames = {}
    for served in (False, True):
        out = run("seed000-single", policies, 3, seed=5, workers=2, out=tmp_path / str(served), progress=False,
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
        run("seed000-single", policies, 1, out=tmp_path / "x", policy_server=True, server_batch=0)
    with pytest.raises(RunError, match="serves workers on this machine only"):
        run("seed000-single", policies, 1, out=tmp_path / "y", policy_server=True, backend="ray",
            address="10.0.0.5:6379")
