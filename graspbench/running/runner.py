"""Running many trials: planning (tasks, manifest, resume, the store) on top of a backend.

Trial k of a run with base seed S is the scene of seed ``trial_seed(S, k)`` and is named
``trial_id = f"{suite}-s{S}-{k:04d}"`` whatever the policy, so every policy meets the identical
scenes and results pair up by ``trial_id``.

The runner decides what to run and writes every record; a :class:`~graspbench.running.backends.Backend`
only executes (by default :class:`~graspbench.running.backends.LocalBackend`, spawned worker processes,
also for ``workers=1``; with ``backend="ray"`` :class:`~graspbench.running.backends.ray_backend.RayBackend`,
Ray actors). The runner hands it :class:`~graspbench.running.backends.Task` values and receives
``(task, outcome)`` pairs as trials end; it appends each trial's records, checked, sealed and
fsynced (:mod:`graspbench.running.store`), as it arrives, so a run killed at any moment loses no
finished trial and ``resume=True`` completes it with every (trial_id, policy) present exactly once.
A trial past its wall-clock limit is recorded as ``timeout``, one that kills its worker twice as
``error``, one whose record the store refuses as ``policy_error``; the run goes on.

The output folder is locked (``flock`` on ``OUT/.graspbench.lock``) for the whole run: a second
run into the same folder refuses, and the kernel releases the lock when the process ends,
however it ends. Everything this module refuses is a :class:`RunError`, one line long (a folder
whose seal does not hold: the store's :class:`~graspbench.running.seal.SealError`, as long).
"""

from __future__ import annotations

import contextlib
import os
import re
import warnings
from collections import Counter
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

import numpy as np

from graspbench._io import usable_cores
from graspbench.errors import GraspbenchError
from graspbench.policies.registry import PolicySpec
from graspbench.record import Failure, TrialRecord
from graspbench.running.backends.base import Backend, Outcome, Task

try:  # POSIX advisory locks; elsewhere the output folder is not locked
    import fcntl as _fcntl
except ImportError:  # pragma: no cover - non-POSIX
    _fcntl = None

#: Wall-clock limit of one trial (s) when neither ``--trial-timeout`` nor the suite sets one.
DEFAULT_TRIAL_TIMEOUT_S = 300.0
LOCK_FILE = ".graspbench.lock"

_TRIAL_ID = re.compile(r"(?P<suite>.+)-s(?P<seed>\d+)-(?P<index>\d+)\Z")


class RunError(GraspbenchError, ValueError):
    """A run that cannot start or cannot go on; the message is one line saying why."""


class ResultsExist(RunError, FileExistsError):
    """The output folder already holds results and ``resume`` was not asked for."""


class OutputInUse(RunError):
    """Another run holds the output folder's lock."""


class RecordRefused(UserWarning):
    """A trial whose record the store refused: it is recorded as the policy's failed attempt
    (``policy_error``) naming why."""


class Unsealed(UserWarning):
    """A resumed run whose folder holds records written before graspbench sealed them: it stays unsealed."""


class Oversubscribed(UserWarning):
    """More workers than the machine's usable cores: host-timed figures inflate."""


class ResumeChanged(UserWarning):
    """A resumed run whose policies or trial count differ from the run it completes: it says
    what it adds (and what it leaves as recorded)."""


class Interrupted(RunError):
    """The run was stopped (Ctrl-C); what finished is on disk and ``--resume`` completes it."""


def trial_seed(base_seed: int, index: int) -> int:
    """The scene seed of trial ``index`` of a run with ``base_seed`` (a 32-bit integer)."""
    return int(np.random.SeedSequence([int(base_seed), int(index)]).generate_state(1)[0])


def trial_id(suite: str, base_seed: int, index: int) -> str:
    return f"{suite}-s{base_seed}-{index:04d}"


def parse_trial_id(tid: str) -> tuple[str, int, int] | None:
    """``(suite, base_seed, index)`` of a trial id, or None if it is not one."""
    m = _TRIAL_ID.match(str(tid))
    return (m["suite"], int(m["seed"]), int(m["index"])) if m else None


def is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def run(suite: str, policies: Sequence[str | PolicySpec], trials: int, seed: int = 0, workers: int | None = None,
        out: str | Path = "runs/latest", resume: bool = False, progress: bool = True,
        trial_timeout_s: float | None = None, backend: Backend | str | None = None, address: str | None = None,
        policy_server: bool = False, server_batch: int | None = None, server_wait_s: float = 0.005,
        isolation: str | None = None) -> Path:
    """Run ``trials`` paired trials of every policy on ``suite``; returns the output folder.

    ``policies``: names as the registry takes them, each optionally with options
    (``"ggcnn:weights=a.pt"``, see :mod:`graspbench.policies.registry`). ``trial_timeout_s``: the
    wall-clock limit of one trial (s; default: the suite's ``trial_timeout_s``, else
    ``DEFAULT_TRIAL_TIMEOUT_S``), also the time a policy gets to load. ``backend``: where the
    trials run, a :class:`~graspbench.running.backends.Backend` or a name of
    :data:`~graspbench.running.backends.BACKENDS` (default ``"local"``: ``LocalBackend(workers)``);
    ``address``: the Ray cluster to join with ``backend="ray"`` (None: a Ray instance of its
    own with ``workers`` CPUs). The run closes the backend.

    ``policy_server``: run the policies that batch (the learned networks) in one
    :class:`~graspbench.running.backends.policy_server.PolicyServer` process that batches the workers' requests
    (at most ``server_batch`` images, default the worker count; waiting ``server_wait_s`` s for
    more after the first; a batch running past a quarter of the trial limit is taken for hung);
    the other policies run in the workers as usual. The records are the same either way, for a
    policy that raises, hangs or kills its process too, unless one prediction alone takes more
    than a quarter of the trial limit (a hang, with the server); the manifest names the served
    policies. On Ray the server runs in a Ray actor, on a GPU node when the cluster has one and a
    served policy runs on CUDA (:class:`~graspbench.running.backends.ray_policy_server.RayPolicyServer`).

    ``isolation``: where each policy's own code runs, one of
    :data:`~graspbench.running.isolation.modes.MODES` (None: ``"auto"``: the built-ins in the
    workers, every other policy in a process of its own, sandboxed where bubblewrap works; see
    :mod:`~graspbench.running.isolation.modes`). An isolated policy never loads in this process
    nor in a worker, and cannot see the run folder. The server serves only policies that run in
    the workers; the manifest records each policy's isolation.
    """
    from graspbench.policies.registry import check_policy_name, parse_policy
    from graspbench.world.suite import load_suite

    if not is_int(trials) or trials < 1:
        raise RunError(f"trials must be an integer >= 1, got {trials!r}")
    if not is_int(seed) or seed < 0:
        raise RunError(f"seed must be an integer >= 0, got {seed!r}")
    if workers is not None and (not is_int(workers) or workers < 1):
        raise RunError(f"workers must be an integer >= 1, got {workers!r}")
    if workers is not None and address is None and workers > usable_cores():
        warnings.warn(f"--workers {workers} exceeds the {usable_cores()} usable cores of this machine: the "
                      f"physics is the same, but host-timed figures (perception, cycle time, the Final Score) "
                      f"inflate", Oversubscribed, stacklevel=2)
    if trial_timeout_s is not None and not (isinstance(trial_timeout_s, (int, float)) and trial_timeout_s > 0):
        raise RunError(f"the trial timeout must be a number of seconds > 0, got {trial_timeout_s!r}")
    suite_obj = load_suite(suite)  # fail early on a bad suite
    specs = [parse_policy(p) for p in policies]
    if not specs:
        raise RunError("no policy to run")
    seen: set[str] = set()
    for s in specs:
        if str(s) in seen:
            raise RunError(f"policy {str(s)!r} is given twice; name each policy once")
        seen.add(str(s))
        check_policy_name(s)  # fail early on an unknown policy, listing the known ones
    from graspbench.running.isolation.modes import plan

    placement = plan(isolation, specs, hide=[str(Path(out).resolve())])  # before any folder: a refusal is one line
    timeout = float(trial_timeout_s or getattr(suite_obj, "trial_timeout_s", None) or DEFAULT_TRIAL_TIMEOUT_S)
    if server_batch is not None and (not is_int(server_batch) or server_batch < 1):
        raise RunError(f"the server batch must be an integer >= 1, got {server_batch!r}")
    if not (isinstance(server_wait_s, (int, float)) and 0 <= server_wait_s < 10):
        raise RunError(f"the server wait must be a number of seconds in [0, 10), got {server_wait_s!r}")
    if backend is None or isinstance(backend, str):  # before the output folder: a missing Ray is one line
        from graspbench.running.backends import make_backend

        backend = make_backend(backend or "local", workers, load_timeout_s=timeout, address=address)
    elif address is not None:
        raise RunError("address is for backend='ray'; a Backend object given is used as it is")
    server = None
    in_workers = [s for s in specs if not placement[s].isolated]  # a served policy runs in no sandbox
    if policy_server:
        batch = server_batch or workers or getattr(backend, "workers", None)
        kw = dict(wait_s=float(server_wait_s), start_timeout_s=timeout, hang_s=timeout / 4)
        if getattr(backend, "name", "") == "ray":  # workers anywhere on the cluster: the server in a Ray actor
            from graspbench.running.backends.ray_policy_server import RayPolicyServer

            # batch None (a joined cluster, no --workers): the cluster's CPUs, known once connected
            server = RayPolicyServer(backend, in_workers, max_batch=batch, **kw)
        else:
            from graspbench.running.backends.policy_server import PolicyServer

            server = PolicyServer(in_workers, max_batch=int(batch or os.cpu_count() or 1), **kw)
    out = _prepare_out(Path(out))
    with _OutputLock(out):
        return _run_locked(suite, suite_obj, specs, trials, seed, workers, out, resume, progress, timeout, backend,
                           server, placement, isolation or "auto")


def _run_locked(suite, suite_obj, specs, trials, seed, workers, out, resume, progress, timeout, backend,
                server=None, placement=None, isolation_mode="auto") -> Path:
    from graspbench.running.isolation.modes import Isolation
    from graspbench.running.store import ResultStore

    store = ResultStore(out, trial=suite_obj.trial, timestep_s=suite_obj.scene.timestep)
    if len(store) and not resume:
        raise ResultsExist(f"{out} already holds results: pass --resume to complete the run, or choose another --out")
    on_disk = store.rows()  # in a sealed folder, the seal checked (a SealError naming the line where it fails)
    if resume and on_disk and not store.sealed:
        warnings.warn(f"--resume into {out}: its records were written before graspbench sealed records, so they are "
                      f"not checked, and the trials this run adds are not sealed either", Unsealed, stacklevel=2)
    config = {
        "suite": suite_obj.name, "suite_path": suite_obj.path, "policies": [], "policy_specs": [str(s) for s in specs],
        "policy_options": {}, "trials": trials, "seed": seed, "trial_timeout_s": timeout,
        "scene": _jsonable(asdict(suite_obj.scene)), "trial": _jsonable(asdict(suite_obj.trial)),
    }
    manifest = _check_resume(out, store, on_disk, config) if resume else None
    if resume:
        store.repair()  # bad lines out (the old file kept as a backup), so their trials run again
    total = trials * len(specs)
    recorded = None  # trials on disk, once the policies' labels are known
    try:
        with backend, (server if server is not None else contextlib.nullcontext()):
            served = dict(server.served) if server is not None else {}  # loaded in the server only
            done = store.done_keys() if resume else set()
            backend.start_workers(total - len(done))  # together, while the first one loads the policies
            placement = {s: Isolation() if s in served else (placement or {}).get(s, Isolation()) for s in specs}
            unserved = [s for s in specs if s not in served]
            labels = backend.load(unserved, {s: placement[s] for s in unserved})  # every policy loads, or one line
            labels.update(served)
            by_label: dict[str, PolicySpec] = {}
            for s in specs:
                if labels[s] in by_label:
                    raise RunError(f"policies {str(by_label[labels[s]])!r} and {str(s)!r} share the record name "
                                   f"{labels[s]!r}; give each class its own `name`")
                by_label[labels[s]] = s
            config["policies"] = [labels[s] for s in specs]
            config["policy_options"] = {labels[s]: s.kwargs for s in specs if s.options}
            if resume:
                for change in resume_changes(manifest, on_disk, config["policies"], trials):
                    warnings.warn(f"--resume into {out}: {change}", ResumeChanged, stacklevel=2)
            tasks, recorded = [], 0
            for k in range(trials):
                tid, tseed = trial_id(suite_obj.name, seed, k), trial_seed(seed, k)
                for s in specs:
                    if (tid, labels[s]) in done:
                        recorded += 1
                    else:
                        tasks.append(Task(suite=suite, policy=s, label=labels[s], trial_id=tid, seed=tseed, index=k,
                                          timeout_s=timeout, server=server.address if s in served else None,
                                          isolation=placement[s]))
            n_workers = min(getattr(backend, "workers", 1) or 1, len(tasks) or 1)
            isolation_note = {"mode": isolation_mode,
                              "policies": {labels[s]: "served" if s in served else placement[s].how for s in specs}}
            _write_manifest(store, manifest, resume, config, n_workers, len(tasks), _backend_name(backend),
                            _server_note(server), isolation_note)
            bar = _progress(len(tasks), progress, suite_obj.name)
            stored: set[tuple[str, str]] = set()  # (trial id, policy label) of the tasks recorded by this run
            try:
                for task, outcome in backend.map(tasks):
                    rows = outcome.rows if outcome.rows is not None else [_failure_row(task, suite_obj, outcome)]
                    rows = _checked(store, task, suite_obj, outcome, rows)
                    try:
                        for row in rows:
                            store.append(row)
                    except OSError as exc:
                        raise RunError(f"cannot write {store.path} ({exc.strerror or exc}): {recorded} of {total} "
                                       f"trials recorded; make room and continue with --resume") from None
                    stored.add((task.trial_id, task.label))
                    recorded += 1
                    bar.update(1)
            finally:
                bar.close()
                _record_reran(store, backend, stored)
            if server is not None and tasks:
                _record_server_batches(store, server)
    except KeyboardInterrupt:
        if recorded is None:
            raise Interrupted(f"interrupted while loading the policies, before any trial ran; run again"
                              f"{' with --resume' if on_disk else ''}") from None
        raise Interrupted(f"interrupted: {recorded} of {total} trials recorded in {out}; continue with --resume") from None
    try:
        store.export_parquet()
    except Exception:  # parquet is a convenience copy; jsonl is the source of truth
        pass
    return out


def _prepare_out(out: Path) -> Path:
    """The output folder, created if missing; a RunError if it is not a writable folder."""
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"--out {out}: cannot create the folder ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise RunError(f"--out {out} is not writable")
    return out


class _OutputLock:
    """An exclusive ``flock`` on ``OUT/.graspbench.lock`` for the length of a run.

    The kernel drops the lock when the holding process ends, by any means (exit, crash, SIGKILL);
    the file itself stays and names the last holder.
    """

    def __init__(self, out: Path) -> None:
        self.out, self.path, self.fd = out, out / LOCK_FILE, None

    def __enter__(self) -> "_OutputLock":
        if _fcntl is None:  # pragma: no cover - non-POSIX
            return self
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise RunError(f"--out {self.out} is not writable ({exc.strerror or exc})") from None
        try:
            _fcntl.flock(fd, _fcntl.LOCK_EX | _fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            os.close(fd)
            raise OutputInUse(f"{self.out} is in use by another graspbench run ({holder}); wait for it to end "
                              f"or choose another --out") from None
        stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}, started {stamp}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            _fcntl.flock(self.fd, _fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _check_resume(out: Path, store, rows: list[dict], config: dict) -> dict | None:
    """Refuse to resume into records or a manifest of another run; returns the manifest (None if missing).

    The records themselves are checked first (each row's suite, and the seed its trial_id
    encodes), so a missing or corrupt manifest.json cannot let two runs mix.
    """
    suite, seed = config["suite"], config["seed"]
    others: Counter = Counter()
    for r in rows:
        parsed = parse_trial_id(r.get("trial_id", ""))
        r_suite = r.get("suite") or (parsed[0] if parsed else None)
        r_seed = parsed[1] if parsed else None
        if r_suite != suite or r_seed != seed:
            others[(r_suite, r_seed)] += 1
    problem = None
    manifest = None
    try:
        manifest = store.read_manifest()
        if not isinstance(manifest, dict) or not isinstance(manifest.get("config", {}), dict):
            problem = f"{store.manifest_path} is corrupt (not a manifest object)"
            manifest = None
    except FileNotFoundError:
        manifest = None
    except (ValueError, OSError) as exc:  # JSONDecodeError, UnicodeDecodeError, unreadable
        problem = f"{store.manifest_path} is corrupt ({type(exc).__name__}: {exc})"
    if others:
        what = ", ".join(f"{n} of suite {s!r} seed {sd}" for (s, sd), n in others.most_common(3))
        msg = f"--resume: {out} holds records of another run ({what}), not of suite {suite!r} seed {seed}; use another --out"
        if problem:
            msg += f" (and {problem})"
        raise RunError(msg)
    if problem:
        raise RunError(f"--resume: {problem}; the records in {store.path} do match this suite and seed: move the "
                       f"manifest away to resume from the records alone")
    old = (manifest or {}).get("config", {})
    defaults = _defaults()
    for key in ("suite", "seed", "scene", "trial"):
        if key in old and not _same_setting(old[key], config[key], defaults.get(key)):
            raise RunError(f"--resume: {out} holds a run whose {key} differs from this one "
                           f"({old[key]!r} vs {config[key]!r}); use another --out")
    return manifest


def resume_changes(manifest: dict | None, rows: list[dict], policies: Sequence[str], trials: int) -> list[str]:
    """What a resumed run changes in the run it completes, one sentence each (empty when it only
    completes it): the policies it adds (every trial of theirs runs), the trials it adds (for
    every policy), and the policies or trials the folder holds that this run leaves as recorded.

    The run before is what its manifest says (its config and every resume) and what its records
    hold, whichever is the larger; a run whose manifest was lost is compared with its records'
    policies only (the records of a stopped run cannot tell how many trials it was to have)."""
    config = (manifest or {}).get("config", {}) if isinstance(manifest, dict) else {}
    entries = [config, *((manifest or {}).get("resumes", []) if isinstance(manifest, dict) else [])]
    before: list[str] = []
    counts = []
    for entry in entries:
        if isinstance(entry, dict):
            before += [str(p) for p in entry.get("policies", []) or [] if str(p) not in before]
            counts += [entry["trials"]] if is_int(entry.get("trials")) else []
    before += sorted({str(r.get("policy")) for r in rows if r.get("policy")} - set(before))
    if counts:  # a run the manifest names; without one, the records cannot tell how many trials it had
        counts += [parsed[2] + 1 for r in rows if (parsed := parse_trial_id(r.get("trial_id", "")))]
    old_trials = max(counts) if counts else None
    out = []
    added = [p for p in policies if p not in before]
    if added and before:
        out.append(f"adds {'policy' if len(added) == 1 else 'policies'} {', '.join(added)} ({trials} trials "
                   f"each) beside {', '.join(before)}")
    if old_trials is not None and trials > old_trials:
        span = f"trial {old_trials}" if trials == old_trials + 1 else f"trials {old_trials}-{trials - 1}"
        out.append(f"adds {span} (the run had {old_trials}) for every policy")
    if old_trials is not None and trials < old_trials:
        span = f"trial {trials}" if old_trials == trials + 1 else f"trials {trials}-{old_trials - 1}"
        out.append(f"runs {trials} trials of the {old_trials} the run had: {span} stay as recorded and are not "
                   f"completed")
    left = [p for p in before if p not in policies]
    if left:
        out.append(f"leaves {', '.join(left)} as recorded (not in this run's policies, so not completed)")
    return out


def _defaults() -> dict[str, dict]:
    from graspbench.params import TrialParams
    from graspbench.world.spec import SceneSpec

    return {"scene": _jsonable(asdict(SceneSpec())), "trial": _jsonable(asdict(TrialParams()))}



def _same_setting(old, new, defaults: dict | None) -> bool:
    """Whether a recorded setting equals this run's; a key the recorded one lacks (added to
    graspbench since) counts as equal when this run leaves it at its default."""
    if not (isinstance(old, dict) and isinstance(new, dict) and defaults is not None):
        return old == new
    return all((k in old and old[k] == new.get(k, defaults.get(k))) or (k not in old and new.get(k) == defaults.get(k))
               for k in set(old) | set(new))


def _backend_name(backend: Backend) -> str:
    return str(getattr(backend, "name", type(backend).__name__))


def _record_reran(store, backend, stored: set[tuple[str, str]]) -> None:
    """The manifest's ``reran``: each trial whose worker died under it once (a crash, out of
    memory, a lost node) and that was re-run alone, its record what the re-run gave (a second death
    included), of the ``stored`` (trial id, policy label) pairs this run recorded, after the
    earlier runs' it resumed; also after an interrupted run (a trial interrupted before its
    re-run has no record, so is not named)."""
    new = [{"trial_id": t.trial_id, "policy": t.label} for t in getattr(backend, "reran", ())
           if (t.trial_id, t.label) in stored]
    if not new:
        return
    try:
        old = list(store.read_manifest().get("reran", []))
        store.record_extra("reran", old + [r for r in new if r not in old])
    except (OSError, ValueError, AttributeError, TypeError):  # a convenience: the records are what counts
        pass


def _record_server_batches(store, server) -> None:
    """The manifest's ``policy_server_batches``: {batch size: predict_batch calls} of this run's server."""
    from graspbench.running.backends.policy_server import PolicyServerError

    try:
        store.record_extra("policy_server_batches", {str(k): v for k, v in sorted(server.stats().items())})
    except (PolicyServerError, OSError, ValueError):  # a convenience: the records are what counts
        pass


def _server_note(server) -> dict | None:
    """What the manifest says of the policy server: the served policies and its batching."""
    if server is None:
        return None
    note = {"served": sorted(server.served.values()), "max_batch": server.max_batch, "wait_s": server.wait_s}
    if getattr(server, "where", None):  # a Ray actor's: its node and GPUs
        note["ray_actor"] = dict(server.where)
    return note


def _write_manifest(store, manifest: dict | None, resume: bool, config: dict, workers: int, tasks_left: int,
                    backend: str, server: dict | None = None, isolation: dict | None = None) -> None:
    extra = {"workers": workers, "backend": backend, **({"policy_server": server} if server else {}),
             **({"isolation": isolation} if isolation else {})}
    try:
        if resume and manifest is not None:
            store.record_resume({"policies": config["policies"], "policy_options": config["policy_options"],
                                 "trials": config["trials"], **extra,
                                 "trial_timeout_s": config["trial_timeout_s"], "tasks_left": tasks_left})
        elif resume and store.path.exists():
            store.write_manifest({**config, **extra,
                                  "note": "written by --resume: the run's own manifest was missing"})
        else:
            store.write_manifest({**config, **extra})
    except OSError as exc:
        raise RunError(f"cannot write {store.manifest_path} ({exc.strerror or exc})") from None


def _checked(store, task: Task, suite, outcome: Outcome, rows: list[dict]) -> list[dict]:
    """``rows`` if the store takes every one of them, else one ``policy_error`` record of the trial
    naming the refused field (the run goes on; nothing of the refused rows is written).

    The rows come from the process that ran the policy's code, so a record the store refuses (a
    malformed one, a success outside the tolerances or without the lift and hold the trial runs)
    is taken for that code's doing: a failed attempt of the policy, never a harness ``error``, which
    would leave the trial out of the policy's success rate."""
    from graspbench.record import InvalidRecordError

    try:
        for row in rows:
            store.check(row)
    except InvalidRecordError as exc:
        refused = Outcome.failed(Failure.POLICY_ERROR, f"the trial's record was refused: {exc}", outcome.wall_s)
        warnings.warn(f"{task.label} on {task.trial_id}: its record was refused ({exc}); recorded as a failed "
                      f"attempt of the policy (policy_error)", RecordRefused, stacklevel=3)
        return [_failure_row(task, suite, refused)]
    return list(rows)


def _failure_row(task: Task, suite, outcome: Outcome) -> dict:
    """The record of a task that ended without the trial's own records (timeout, a dead worker, ...)."""
    rec = TrialRecord(trial_id=task.trial_id, policy=task.label, suite=suite.name, arm=suite.scene.arm, seed=task.seed,
                      mode=suite.mode, failure=outcome.failure, detail=outcome.detail[:300], wall_s=outcome.wall_s)
    return rec.to_row()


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
