"""Running many trials: paired scenes for every policy, a process pool, resumable results.

Trial k of a run with base seed S is the scene of seed ``trial_seed(S, k)`` and is named
``trial_id = f"{suite}-s{S}-{k:04d}"`` whatever the policy, so every policy meets the identical
scenes and results pair up by ``trial_id``. Workers are separate processes (spawned, so each has
its own MuJoCo and EGL state); the parent is the only writer of the result store and appends each
record, fsynced, as its trial ends, so a run killed at any moment loses no finished trial and
``resume=True`` completes it with every (trial_id, policy) present exactly once.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from graspbench.record import TrialRecord

_WORKER_CACHE: dict = {}


def trial_seed(base_seed: int, index: int) -> int:
    """The scene seed of trial ``index`` of a run with ``base_seed`` (a 32-bit integer)."""
    return int(np.random.SeedSequence([int(base_seed), int(index)]).generate_state(1)[0])


def trial_id(suite: str, base_seed: int, index: int) -> str:
    return f"{suite}-s{base_seed}-{index:04d}"


@dataclass(frozen=True)
class Task:
    suite: str  # name or path
    policy: str  # registry name or file.py:Class
    index: int
    base_seed: int


def _limit_threads() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def execute_task(task: Task) -> list[dict]:
    """Run one trial in this process (policy instances cached per process)."""
    from graspbench.policies.registry import load_policy, policy_label
    from graspbench.suite import load_suite
    from graspbench.trial import run_trial

    key_s = ("suite", task.suite)
    if key_s not in _WORKER_CACHE:
        _WORKER_CACHE[key_s] = load_suite(task.suite)
    suite = _WORKER_CACHE[key_s]
    key_p = ("policy", task.policy)
    label = policy_label(task.policy)
    try:
        if key_p not in _WORKER_CACHE:
            _WORKER_CACHE[key_p] = load_policy(task.policy)
        policy = _WORKER_CACHE[key_p]
    except Exception as exc:
        seed = trial_seed(task.base_seed, task.index)
        rec = TrialRecord(trial_id=trial_id(suite.name, task.base_seed, task.index), policy=label, suite=suite.name,
                          arm=suite.scene.arm, seed=seed, mode=suite.mode, failure="error",
                          detail=f"policy failed to load: {type(exc).__name__}: {exc}"[:300])
        return [rec.to_row()]
    seed = trial_seed(task.base_seed, task.index)
    recs = run_trial(suite.scene, suite.name, seed, policy, label,
                     trial_id(suite.name, task.base_seed, task.index), suite.trial)
    return [r.to_row() for r in recs]


def _worker_init() -> None:
    _limit_threads()
    os.environ.setdefault("MUJOCO_GL", "egl")


def run(suite: str, policies: list[str], trials: int, seed: int = 0, workers: int | None = None,
        out: str | Path = "runs/latest", resume: bool = False, progress: bool = True) -> Path:
    """Run ``trials`` paired trials of every policy on ``suite``; returns the output folder."""
    from graspbench.policies.registry import policy_label, policy_class
    from graspbench.results import ResultStore
    from graspbench.suite import load_suite

    suite_obj = load_suite(suite)  # fail early on a bad suite
    for p in policies:
        policy_class(p)  # fail early on an unknown policy, listing the known ones
    if trials < 1:
        raise ValueError("trials must be >= 1")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultStore(out, trial=suite_obj.trial)
    if len(store) and not resume:
        raise FileExistsError(f"{out} already holds results: pass --resume to complete the run, or choose another --out")
    labels = {p: policy_label(p) for p in policies}
    if len(set(labels.values())) < len(labels):
        raise ValueError(f"two policies share a record name: {labels}; give each class its own `name`")
    config = {
        "suite": suite_obj.name, "suite_path": suite_obj.path, "policies": [labels[p] for p in policies],
        "policy_specs": policies, "trials": trials, "seed": seed,
        "scene": _jsonable(asdict(suite_obj.scene)), "trial": _jsonable(asdict(suite_obj.trial)),
    }
    resuming = resume and (out / "manifest.json").exists()
    if resuming:
        old = store.read_manifest().get("config", {})
        for key in ("suite", "seed", "scene", "trial"):
            if key in old and old[key] != config[key]:
                raise ValueError(f"--resume: {out} holds a run whose {key} differs from this one "
                                 f"({old[key]!r} vs {config[key]!r}); use another --out")
    if resume:
        store.repair()  # bad lines out (the old file kept as a backup), so their trials run again
    done = store.done_keys() if resume else set()
    tasks = [Task(suite, p, k, seed) for k in range(trials) for p in policies
             if (trial_id(suite_obj.name, seed, k), labels[p]) not in done]
    workers = workers if workers is not None else (os.cpu_count() or 1)
    workers = max(1, min(workers, len(tasks) or 1))
    if resuming:
        store.record_resume({"policies": config["policies"], "trials": trials, "workers": workers,
                             "tasks_left": len(tasks)})
    else:
        store.write_manifest({**config, "workers": workers})

    def record(task: Task, rows: list[dict]) -> None:
        for row in rows:
            store.append(row)
        bar.update(1)

    def error(task: Task, exc: BaseException) -> list[dict]:
        return [_error_row(task, suite_obj, labels[task.policy], exc)]

    bar = _progress(len(tasks), progress, f"{suite_obj.name}")
    try:
        if workers == 1:
            _limit_threads()
            for t in tasks:
                try:
                    rows = execute_task(t)
                except Exception as exc:
                    rows = error(t, exc)
                record(t, rows)
        else:
            _run_pool(tasks, workers, record, error)
    finally:
        bar.close()
    try:
        store.export_parquet()
    except Exception:  # parquet is a convenience copy; jsonl is the source of truth
        pass
    return out


def _new_pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_worker_init)


def _run_pool(tasks: list[Task], workers: int, record, error) -> None:
    """Run tasks on a process pool, ``record(task, rows)`` as each ends.

    A worker that dies (a policy calling os._exit, a segfault, out of memory) breaks the whole
    pool: the results already finished are recorded, the tasks that were in flight are re-run
    one at a time in a fresh single-worker pool (the one that kills its worker again gets an
    ``error`` row naming the exit), and the run goes on with a new pool.
    """
    queue = list(tasks)
    while queue:
        pool = _new_pool(workers)
        pending: dict = {}
        broken = False
        try:
            while (queue or pending) and not broken:
                while queue and len(pending) < 2 * workers:
                    t = queue.pop(0)
                    pending[pool.submit(execute_task, t)] = t
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    task = pending.pop(f)
                    try:
                        rows = f.result()
                    except BrokenProcessPool:
                        broken = True
                        queue.insert(0, task)
                        continue
                    except Exception as exc:  # a trial whose code raised in the worker: recorded
                        rows = error(task, exc)
                    record(task, rows)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        if broken:
            suspects = list(pending.values()) + [t for t in queue[:1]]
            queue = [t for t in queue if t not in suspects]
            for task in dict.fromkeys(suspects):  # one at a time: find the task that kills its worker
                solo = _new_pool(1)
                try:
                    rows = solo.submit(execute_task, task).result()
                except BrokenProcessPool:
                    rows = error(task, RuntimeError("the worker process died during this trial (os._exit, "
                                                    "a crash or out of memory)"))
                except Exception as exc:
                    rows = error(task, exc)
                finally:
                    solo.shutdown(wait=True, cancel_futures=True)
                record(task, rows)


def _error_row(task: Task, suite, label: str, exc: BaseException) -> dict:
    rec = TrialRecord(trial_id=trial_id(suite.name, task.base_seed, task.index), policy=label, suite=suite.name,
                      arm=suite.scene.arm, seed=trial_seed(task.base_seed, task.index), mode=suite.mode,
                      failure="error", detail=f"{type(exc).__name__}: {exc}"[:300])
    return rec.to_row()


def _take(it, n: int):
    out = []
    for _ in range(n):
        try:
            out.append(next(it))
        except StopIteration:
            break
    return out


def _progress(total: int, enabled: bool, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="trial", disable=not enabled, dynamic_ncols=True)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj

