"""The Ray backend: a local run's records (a driver of its own joining by address too), a hung trial
times out, a dying worker is re-run once then recorded, what travels with a task, loading
failures, a missing token and a missing Ray in one line.

One Ray instance (2 CPUs) serves the whole module; the backend uses a Ray already started in
its process as it is. Without Ray installed only the missing-Ray and packing tests run.
"""

import json
import shutil
import sys
import time
from pathlib import Path

import pytest

from graspbench.running.runner import run, trial_seed
from graspbench.running.store import load
from tests.misbehaving import policy_file
from tests.running.test_runner import _key

@pytest.fixture(scope="module")
def ray_instance(tmp_path_factory):
    """A Ray instance started as docs/running.md starts a cluster: with the actors' environment
    (``base.worker_env``), which its workers inherit, and a cache folder of the tests' own."""
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'graspbench[ray]')")
    from graspbench.running.backends.base import environment
    from graspbench.running.backends.ray_backend import shutdown_own_ray, start_local_ray

    cache = {"GRASPBENCH_CACHE": str(tmp_path_factory.mktemp("cache"))}  # the workers inherit it, as this process
    with environment(cache):
        start_local_ray(2)
        yield ray
        shutdown_own_ray(ray)


def _graspbench_lines(err: str) -> list[str]:
    """stderr less what Ray's own threads print (a dead worker's notice, ...)."""
    return [line for line in err.splitlines() if line.strip() and "(raylet)" not in line and " -- " not in line]


def test_actors_get_their_environment_with_or_without_a_runtime_env(ray_instance, monkeypatch):
    """Where the cluster's workers start with the actors' environment, actors need no runtime
    env (they then start in Ray's waiting processes); where they do not, one carries it."""
    from graspbench.running.backends.base import worker_env
    from graspbench.running.backends.ray_backend import RayBackend
    from graspbench.running.backends.ray_worker import worker_environment

    for threads, inherited in (("1", True), ("3", False)):
        monkeypatch.setenv("OMP_NUM_THREADS", threads)
        backend = RayBackend(2)
        want = worker_env()
        options = backend.actor_options()
        assert (options == {}) == inherited
        if not inherited:
            assert options == {"runtime_env": {"env_vars": want}}
        probe = ray_instance.remote(worker_environment).options(num_cpus=0, **options)
        assert ray_instance.get(probe.remote(list(want))) == want  # what an actor of the run would see


ENV_CHECK = """
import os
from graspbench.policies.random_policy import RandomPolicy

class EnvCheck(RandomPolicy):
    name = "env-check"

    def predict(self, observation):
        if os.environ.get("OMP_NUM_THREADS") != {want!r}:
            raise RuntimeError("OMP_NUM_THREADS=" + str(os.environ.get("OMP_NUM_THREADS")))
        return super().predict(observation)
"""


@pytest.mark.parametrize("threads", ["1", "3"])
def test_every_trial_runs_in_an_actor_started_with_the_actors_environment(tmp_path, ray_instance, monkeypatch, threads):
    """The instance's workers start with one thread: with ``OMP_NUM_THREADS=3`` asked for, the
    first actors say they lack it, are replaced by ones that carry it in a runtime environment,
    and no trial runs without it; with 1, no runtime environment is used."""
    from graspbench.running.backends.ray_backend import RayBackend

    monkeypatch.setenv("OMP_NUM_THREADS", threads)
    policy = tmp_path / "env_check.py"
    policy.write_text(ENV_CHECK.format(want=threads))
    backend = RayBackend(2)
    out = run("ur5-wrist-single", [f"{policy}:EnvCheck"], 4, seed=3, workers=2, out=tmp_path / "run", progress=False,
              backend=backend)
    df = load(out)
    assert len(df) == 4 and not df["failure"].isin(["policy_error", "error"]).any(), df["detail"].tolist()
    assert backend._runtime_env == (None if threads == "1" else {"env_vars": backend._env})


@pytest.mark.parametrize("threads", ["1", "3"])  # the workers' own environment; a runtime env for 3 threads
def test_records_match_a_local_run(tmp_path, ray_instance, monkeypatch, threads):
    monkeypatch.setenv("OMP_NUM_THREADS", threads)
    kw = dict(seed=3, workers=2, progress=False)
    local = _key(load(run("ur5-wrist-single", ["random", "centroid-pca"], 3, out=tmp_path / "local", **kw)))
    out = run("ur5-wrist-single", ["random", "centroid-pca"], 3, out=tmp_path / "ray", backend="ray", **kw)
    assert _key(load(out)).equals(local)
    assert len(local) >= 6 and not local["failure"].isin(["error", "timeout", "policy_error"]).any()
    assert json.loads((out / "manifest.json").read_text())["config"]["backend"] == "ray"


def cli_argv(address: str, out: Path, trials: int = 3, *, policies=("random", "centroid-pca"), seed: int = 3,
             workers: int = 2, extra: tuple[str, ...] = ()) -> list[str]:
    """``graspbench run`` on Ray in a driver process of its own, joining the cluster at ``address``."""
    code = "import sys; from graspbench.cli import main; sys.exit(main(sys.argv[1:]))"
    named = [arg for p in policies for arg in ("--policy", p)]
    return [sys.executable, "-c", code, "run", "--suite", "ur5-wrist-single", *named, "--trials", str(trials), "--seed",
            str(seed), "--workers", str(workers), "--backend", "ray", "--address", address, "--out", str(out),
            "--no-progress", *extra]


def free_port() -> int:
    """A TCP port of this machine that nothing listens on (as the call returns)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli_run(address: str, out: Path, env: dict):
    import subprocess

    return subprocess.run(cli_argv(address, out), env=env, capture_output=True, text=True, timeout=300)


def test_a_run_joins_a_running_cluster_by_its_address_with_a_local_runs_records(tmp_path, ray_instance):
    """As a run joins a cluster started with ``ray start --head``: its own driver, given the head's
    address, in the environment this process has after starting the instance (with its token
    authentication mode, where Ray set one)."""
    import os

    address = ray_instance.get_runtime_context().gcs_address
    joined = _cli_run(address, tmp_path / "joined", dict(os.environ))
    assert joined.returncode == 0, joined.stderr[-2000:]
    local = run("ur5-wrist-single", ["random", "centroid-pca"], 3, seed=3, workers=2, out=tmp_path / "local", progress=False)
    assert _key(load(tmp_path / "joined")).equals(_key(load(local)))


def test_an_address_where_nothing_answers_is_one_line_at_once(tmp_path):
    """A mistyped port: one line within seconds, not Ray's minutes of retries (20 of about 40 s)."""
    import os

    pytest.importorskip("ray")
    address = f"127.0.0.1:{free_port()}"
    t = time.monotonic()
    refused = _cli_run(address, tmp_path / "run", dict(os.environ))
    assert time.monotonic() - t < 60
    assert refused.returncode == 2
    said = [line for line in refused.stderr.splitlines() if line.startswith("graspbench run:")]
    assert said == [f"graspbench run: cannot connect to Ray at {address}: nothing answers there (Connection refused); "
                    "is the cluster's head up (ray start --head), and is the port its --port (6379 unless given)?"], \
        refused.stderr[-2000:]
    assert not (tmp_path / "run" / "trials.jsonl").exists()


def test_a_driver_killed_mid_run_loses_no_finished_trial_and_resume_completes_it_on_ray(tmp_path, ray_instance):
    """A driver joined to a cluster, SIGKILLed once its first records are on disk: what it
    recorded stays, Ray ends its actors with it, and ``--resume`` runs the rest exactly once,
    with the local pool's records."""
    import os
    import subprocess

    out, trials = tmp_path / "run", 12
    proc = subprocess.Popen(cli_argv(ray_instance.get_runtime_context().gcs_address, out, trials),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
    jsonl, deadline = out / "trials.jsonl", time.monotonic() + 120
    while time.monotonic() < deadline and not (jsonl.exists() and len(jsonl.read_text().splitlines()) >= 3):
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    partial = len(load(out))
    assert 3 <= partial < 2 * trials
    run("ur5-wrist-single", ["random", "centroid-pca"], trials, seed=3, workers=2, out=out, resume=True,
        progress=False, backend="ray")
    resumed = _key(load(out))
    assert len(resumed) == 2 * trials and not resumed.duplicated(["trial_id", "policy"]).any()
    local = run("ur5-wrist-single", ["random", "centroid-pca"], trials, seed=3, workers=2, out=tmp_path / "local",
                progress=False)
    assert resumed.equals(_key(load(local)))


def test_a_driver_without_the_clusters_token_mode_is_told_how_to_give_it_in_one_line(tmp_path, ray_instance):
    """Ray 2.60's ``ray.init`` and ``ray start --head`` (where a token exists) start a cluster with
    token authentication; a driver given an explicit address sends the token only under
    ``RAY_AUTH_MODE=token``. Without it Ray's error names only a failed connection; the run's
    line says what to set (Ray's connect retries cut to one for the test)."""
    import os

    if os.environ.get("RAY_AUTH_MODE", "").lower() != "token":  # what Ray 2.60's ray.init sets by default
        pytest.skip("the module's Ray instance runs without token authentication (RAY_AUTH_MODE set otherwise)")
    address = ray_instance.get_runtime_context().gcs_address
    env = {k: v for k, v in os.environ.items() if k != "RAY_AUTH_MODE"} | {"RAY_gcs_server_port_wait_time_s": "1"}
    refused = _cli_run(address, tmp_path / "refused", env)
    assert refused.returncode == 2
    said = [line for line in refused.stderr.splitlines() if line.startswith("graspbench run:")]
    assert said == [f"graspbench run: cannot connect to Ray at {address}: the cluster asks for Ray's token: run with "
                    "RAY_AUTH_MODE=token and the cluster's token (~/.ray/auth_token, RAY_AUTH_TOKEN or "
                    "RAY_AUTH_TOKEN_PATH), or with --address auto on a machine of the cluster"], refused.stderr[-2000:]
    assert not (tmp_path / "refused" / "trials.jsonl").exists()


def test_actors_start_together_and_an_idle_one_has_its_next_task_before_its_outcome_is_handed_on(ray_instance):
    from graspbench.running.backends.ray_backend import RayBackend
    from tests.running.test_backends import _tasks

    tasks = _tasks(4)
    spec = tasks[0].policy
    with RayBackend(2) as backend:
        backend.start_workers(5)  # capped at the pool's size, not waited for
        assert len(backend._pool) == 2
        backend.load([spec])
        assert len(backend._pool) == 2  # load used a started actor, no third one
        for a in backend._pool:  # an actor gets tasks once it is up
            if a.info is None:
                backend._await_start([a])
        busy = [sum(a.task is not None for a in backend._pool) for _ in backend.map(tasks)]
        assert len(backend._pool) == 2
    assert busy[:2] == [2, 2] and busy[-1] == 0 and len(busy) == 4


def test_an_actor_lost_while_starting_beside_running_ones_costs_the_run_nothing(ray_instance):
    """Actors gone before they started (their node lost, the OOM killer), as many as the run has
    workers: the run goes on with replacements, every trial once."""
    from graspbench.running.backends.ray_backend import RayBackend
    from tests.running.test_backends import _tasks

    tasks = _tasks(4)
    with RayBackend(2) as backend:
        backend.start_workers(2)
        backend.load([tasks[0].policy])
        for a in backend._pool:
            if a.info is None:
                backend._await_start([a])
        doomed = [backend._spawn() for _ in range(2)]  # no CPU is free for them: they wait to start
        for a in doomed:  # as many as the run has workers
            ray_instance.kill(a.handle, no_restart=True)
        ray_instance.wait([a.ref for a in doomed], num_returns=2, timeout=60)  # their deaths are known
        outcomes = list(backend.map(tasks))
        assert not set(doomed) & set(backend._pool)
    assert sorted(t.trial_id for t, _ in outcomes) == [t.trial_id for t in tasks]
    assert all(o.rows is not None for _, o in outcomes)


def test_more_actors_dying_while_starting_than_the_run_has_workers_end_it_in_one_line(ray_instance):
    """Actors that keep being lost before they start end the run once more of them died so than
    it has workers, in one line, even while others are up."""
    from graspbench.running.backends.base import BackendError
    from graspbench.running.backends.ray_backend import RayBackend
    from tests.running.test_backends import _tasks

    tasks = _tasks(4)
    with RayBackend(2) as backend:
        backend.start_workers(2)
        backend.load([tasks[0].policy])
        doomed = [backend._spawn() for _ in range(3)]  # no CPU is free for them: they wait to start
        for a in doomed:  # one more than the run has workers
            ray_instance.kill(a.handle, no_restart=True)
        ray_instance.wait([a.ref for a in doomed], num_returns=3, timeout=60)  # their deaths are known
        with pytest.raises(BackendError, match=r"^a Ray worker could not start \(Ray: .*\); is this graspbench "
                                               r"installed on every node\?$"):
            list(backend.map(tasks))


def test_a_ray_instance_of_its_own_ends_whole_and_without_the_monitors_wait():
    """In a process of its own (the module's instance stays up): every process of the instance is
    gone after ``shutdown_own_ray``, the autoscaler monitor killed before Ray's graceful stop."""
    pytest.importorskip("ray")
    code = """if True:
        import subprocess, ray
        from ray._private import ray_constants, worker
        from graspbench.running.backends.ray_backend import shutdown_own_ray, start_local_ray
        start_local_ray(1)
        procs = [info.process for infos in worker._global_node.all_processes.values() for info in infos]
        monitor = worker._global_node.all_processes[ray_constants.PROCESS_TYPE_MONITOR][0].process
        graceful = []  # the processes Ray's shutdown asks to stop, each given up to 1 s
        terminate = subprocess.Popen.terminate
        subprocess.Popen.terminate = lambda self: (graceful.append(self.pid), terminate(self))[1]
        shutdown_own_ray(ray)
        assert not ray.is_initialized()
        assert monitor.pid not in graceful and monitor.returncode == -9, (graceful, monitor.returncode)
        alive = [p.pid for p in procs if p.poll() is None]
        assert not alive, alive
        print("ok")
    """
    import subprocess

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.startswith("ok"), done.stderr[-2000:]


def test_a_ray_runs_policy_server_is_a_ray_actor_and_changes_no_record(tmp_path, ray_instance):
    """The same records as a local run without the server, for a built-in net and a policy file
    (which travels packed to the server's actor; served, as the server serves, only in-process:
    isolation none)."""
    pytest.importorskip("torch")
    policies = ["ggcnn2", f"{Path(__file__).parents[1] / 'data' / 'batching_policy.py'}:NearestPixel"]
    kw = dict(seed=4, workers=2, progress=False, isolation="none")
    local = _key(load(run("ur5-wrist-single", policies, 2, out=tmp_path / "local", **kw)))
    out = run("ur5-wrist-single", policies, 2, out=tmp_path / "ray", backend="ray", policy_server=True, **kw)
    assert _key(load(out)).equals(local)
    assert not local["failure"].isin(["error", "timeout", "policy_error"]).any()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["policy_server"]["served"] == ["ggcnn2", "nearest-pixel"]
    assert manifest["config"]["policy_server"]["ray_actor"] == {"node": ray_instance.get_runtime_context().get_node_id(),
                                                                "gpus": []}  # no GPU here: any node, no GPU asked
    assert sum(int(n) * k for n, k in manifest["policy_server_batches"].items()) >= 4


def test_the_ray_server_listens_on_tcp_serves_a_packed_policy_file_and_fails_in_one_line(tmp_path, ray_instance):
    import numpy as np

    from graspbench.policies.registry import load_policy, parse_policy
    from graspbench.running.backends.policy_server import PolicyServerError, ServedPolicy
    from graspbench.running.backends.ray_backend import RayBackend
    from graspbench.running.backends.ray_policy_server import RayPolicyServer
    from tests.running.test_policy_server import _observation

    from graspbench.record import Failure
    from graspbench.running.backends.policy_server import ServerUnreachable
    from graspbench.trial.executor import TrialAbort

    src = tmp_path / "mine.py"
    shutil.copy(Path(__file__).parents[1] / "data" / "batching_policy.py", src)
    spec = parse_policy(f"{src}:NearestPixel")
    obs = _observation(np.random.default_rng(2))
    backend = RayBackend(2)
    backend.connect()
    backend.packed_policy(spec)  # packed as the run packs it; then the file is gone, as on another machine
    src.unlink()
    with RayPolicyServer(backend, [spec, parse_policy("centroid-pca")], max_batch=2) as server:
        a = server.address
        assert a.path == "" and a.port > 0  # reachable from any node, not a Unix socket
        assert a.host == ray_instance.util.get_node_ip_address()  # the node's address, not the loopback's
        assert server.served == {spec: "nearest-pixel"}  # centroid-pca does not batch: it stays in the workers
        client = ServedPolicy(spec, a)
        assert client.predict(obs) == load_policy(parse_policy(
            f"{Path(__file__).parents[1] / 'data' / 'batching_policy.py'}:NearestPixel")).predict(obs)
        assert sum(server.stats().values()) == 1
        ray_instance.kill(server._actor, no_restart=True)  # the actor lost: its server goes with it
        deadline = time.monotonic() + 30
        while True:  # (the kill takes a moment, then the server process sees its owner gone and ends)
            try:
                client.predict(obs)
            except TrialAbort as lost:  # the worker already connected: its trial is the harness's error
                assert lost.failure == Failure.ERROR
                break
            assert time.monotonic() < deadline, "the killed actor's server still answers"
            time.sleep(0.2)
        with pytest.raises(ServerUnreachable):  # a worker connecting afterwards: the error too (worker.prepare)
            ServedPolicy(spec, a)
    with pytest.raises(PolicyServerError, match="could not load its policies: .*no option 'nope'"):
        RayPolicyServer(backend, [parse_policy("ggcnn2:nope=1")]).start()
    with pytest.raises(PolicyServerError, match="max_batch must be an integer >= 1"):
        RayPolicyServer(backend, [spec], max_batch=0)


def _mesh_suite(root: Path) -> Path:
    """A suite file drawing from a folder of meshes beside it (given relative to the file)."""
    import trimesh

    (root / "meshes").mkdir(parents=True)
    trimesh.creation.box(extents=(0.05, 0.04, 0.03)).export(root / "meshes" / "block.stl")
    trimesh.creation.cylinder(radius=0.02, height=0.06, sections=24).export(root / "meshes" / "rod.stl")
    (root / "mine.toml").write_text('[suite]\nname = "mine"\n[scene]\nobject_set = "meshes"\n')
    (root / "mine.py").write_text("from graspbench.policies.centroid_pca import CentroidPCAPolicy\n\n"
                                  "class Mine(CentroidPCAPolicy):\n    name = 'mine'\n")
    return root


def test_a_suite_file_its_meshes_and_a_policy_file_travel_with_the_task(tmp_path, monkeypatch):
    from graspbench.policies.registry import load_policy, parse_policy, policy_label
    from graspbench.running.backends.portable import pack_policy, pack_suite, unpack_policy, unpack_root, unpack_suite

    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "cache"))
    src = _mesh_suite(tmp_path / "src")
    suite, policy = pack_suite(str(src / "mine.toml")), pack_policy(parse_policy(f"{src / 'mine.py'}:Mine:max_grasps=4"))
    assert sorted(suite.objects) == ["block.stl", "rod.stl"] and policy.source
    shutil.rmtree(src)  # the worker's machine has none of the files
    built = unpack_suite(suite)
    assert built.name == "mine" and Path(built.scene.object_set).parent == unpack_root()
    assert built.path == str(src / "mine.toml")  # errors still name the file the run named
    spec = unpack_policy(policy)
    assert spec.name.startswith(str(unpack_root())) and spec.options == (("max_grasps", 4),)
    assert type(load_policy(spec)).__name__ == "Mine" and policy_label(spec) == "mine[max_grasps=4]"


def test_a_suite_file_and_a_policy_file_run_on_ray_as_locally(tmp_path, ray_instance):
    src = _mesh_suite(tmp_path / "src")
    args = (str(src / "mine.toml"), [f"{src / 'mine.py'}:Mine"], 2)
    local = _key(load(run(*args, seed=1, workers=1, out=tmp_path / "local", progress=False)))
    ray_df = load(run(*args, seed=1, workers=1, out=tmp_path / "ray", progress=False, backend="ray"))
    assert _key(ray_df).equals(local) and set(ray_df["object"]) <= {"block", "rod"}


def test_a_hung_trial_times_out_the_run_goes_on_and_its_actor_takes_its_processes_along(tmp_path, ray_instance):
    """One hung trial of three, whose policy started a child process first: the trial is the
    timeout, the others run, and the child ends with the killed actor (Ray 2.60 ends a killed
    actor's children itself; this holds it to that). One test, so the suite waits out one limit."""
    from tests.running.test_backends import _gone_soon

    pid_file = tmp_path / "child.pid"
    action = (f"import subprocess; p = subprocess.Popen(['sleep', '1000']); "
              f"open({str(pid_file)!r}, 'w').write(str(p.pid)); time.sleep(1e6)")
    spec, hung = policy_file(tmp_path, "Hang", action, 0, 1)
    t0 = time.perf_counter()
    # 20 s: far above a trial's own time even on a loaded 2-core machine (a worker's first trial
    # also loads the suite's objects into a fresh cache)
    out = run("ur5-wrist-single", [spec], 3, seed=0, workers=2, out=tmp_path / "run", progress=False,
              trial_timeout_s=20, backend="ray", isolation="none")  # in the actor: the pid file is the test's
    assert time.perf_counter() - t0 < 120
    df = load(out)
    assert len(df) == 3 and not df.duplicated(["trial_id"]).any()
    row = df[df["seed"] == hung].iloc[0]
    assert row["failure"] == "timeout" and "20 s wall-clock limit" in row["detail"] and "Ray worker" in row["detail"]
    assert row["wall_s"] >= 20
    assert not df[df["seed"] != hung]["failure"].isin(["timeout", "error"]).any()
    assert _gone_soon(int(pid_file.read_text())), "the policy's child process outlived its killed Ray actor"


def test_a_trial_that_kills_its_worker_is_rerun_once_then_recorded_and_resume_completes(tmp_path, ray_instance):
    spec, dead_seed = policy_file(tmp_path, "Killer", "os._exit(3)", 0, 1)
    # in the actor (isolation none): the backend's own handling of an actor that dies
    out = run("ur5-wrist-single", [spec], 3, seed=0, workers=2, out=tmp_path / "run", progress=False, backend="ray",
              isolation="none")
    df = load(out)
    assert len(df) == 3 and not df.duplicated(["trial_id", "policy"]).any()  # re-run, never duplicated
    dead = df[df["seed"] == dead_seed]
    # os._exit inside predict, twice: the policy's own failed attempt, not a harness error
    assert list(dead["failure"]) == ["policy_error"]
    assert "policy ended its Ray worker process" in dead["detail"].iloc[0] and "re-run alone" in dead["detail"].iloc[0]
    assert (df[df["seed"] != dead_seed]["failure"] != "policy_error").all()
    # --resume on Ray neither re-runs the recorded trial nor dies on it; it completes the longer run
    run("ur5-wrist-single", [spec], 4, seed=0, workers=2, out=out, resume=True, progress=False, backend="ray",
        isolation="none")
    df = load(out)
    assert len(df) == 4 and not df.duplicated(["trial_id", "policy"]).any()
    assert list(df[df["seed"] == dead_seed]["failure"]) == ["policy_error"]


def test_a_trial_whose_actor_dies_once_is_re_run_to_a_clean_runs_record_and_the_manifest_names_it(tmp_path, ray_instance):
    from tests.misbehaving import dies_once
    from tests.running.test_runner import same_but_the_policy

    spec, victim, mark = dies_once(tmp_path, 0, 1)
    out = run("ur5-wrist-single", [spec], 3, seed=0, workers=2, out=tmp_path / "run", progress=False, backend="ray",
              isolation="none")  # in the actor: the marker file is the test's
    assert mark.exists()  # the actor did die
    df = load(out)
    victim_id = df.set_index("seed").loc[victim, "trial_id"]
    assert json.loads((out / "manifest.json").read_text())["reran"] == [{"trial_id": victim_id, "policy": "once"}]
    clean = load(run("ur5-wrist-single", ["random"], 3, seed=0, workers=1, out=tmp_path / "clean", progress=False))
    assert same_but_the_policy(df, clean)


# A policy that makes the harness itself die on one scene: it wraps the scene builder, which runs
# outside the policy's own code, so the death is the harness's, not the policy's.
HARNESS_KILLER = """
import os
import graspbench.trial.run
from graspbench.policies.random_policy import RandomPolicy

class Saboteur(RandomPolicy):
    name = "saboteur"

    def __init__(self):
        super().__init__()
        build = graspbench.trial.run.build_world

        def build_world(spec, seed):
            if seed == {victim}:
                os._exit(7)
            return build(spec, seed)

        graspbench.trial.run.build_world = build_world
"""


def test_a_worker_that_dies_twice_outside_the_policy_is_a_harness_error(tmp_path, ray_instance):
    victim = trial_seed(0, 0)
    (tmp_path / "saboteur.py").write_text(HARNESS_KILLER.format(victim=victim))
    out = run("ur5-wrist-single", [f"{tmp_path / 'saboteur.py'}:Saboteur"], 2, seed=0, workers=1, out=tmp_path / "run",
              progress=False, backend="ray", isolation="none")  # in the actor, where it can patch the harness
    df = load(out)
    assert len(df) == 2
    dead = df[df["seed"] == victim].iloc[0]
    assert dead["failure"] == "error" and "outside the policy's code" in dead["detail"], dead["detail"]
    assert df[df["seed"] != victim]["failure"].iloc[0] != "error"


BAD_INIT = """
import os
from graspbench.policies.random_policy import RandomPolicy

class Bad(RandomPolicy):
    def __init__(self):
        {action}
"""


@pytest.mark.parametrize("action,needle", [("raise RuntimeError('no weights here')", "RuntimeError: no weights here"),
                                           ("os._exit(5)", "ended its process while loading")])
def test_a_policy_that_fails_to_load_is_one_line_before_any_trial(tmp_path, capsys, ray_instance, action, needle):
    from graspbench.cli import main

    (tmp_path / "bad.py").write_text(BAD_INIT.format(action=action))
    out = tmp_path / "run"
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", "--policy", f"{tmp_path / 'bad.py'}:Bad",
                 "--trials", "2", "--workers", "1", "--backend", "ray", "--out", str(out), "--no-progress"]) == 2
    lines = _graspbench_lines(capsys.readouterr().err)
    assert len(lines) == 1, lines
    assert lines[0].startswith("graspbench run: ") and needle in lines[0] and "bad.py" in lines[0]
    assert "Traceback" not in lines[0]
    assert not (out / "trials.jsonl").exists()


def test_without_ray_the_backend_is_one_line_saying_how_to_install_it(tmp_path, capsys, monkeypatch):
    from graspbench.cli import main
    from graspbench.errors import GraspbenchError, RayMissing

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails as if it were not installed
    out = tmp_path / "run"
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", "--trials", "1", "--backend", "ray",
                 "--out", str(out), "--no-progress"]) == 2
    assert capsys.readouterr().err == "graspbench run: --backend ray needs Ray: pip install 'graspbench[ray]'\n"
    assert not out.exists()
    assert issubclass(RayMissing, GraspbenchError)


def test_an_address_needs_the_ray_backend(tmp_path, capsys):
    from graspbench.cli import main

    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", "--address", "auto",
                 "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    assert "--address" in capsys.readouterr().err
