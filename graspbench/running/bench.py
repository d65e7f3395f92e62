"""Benchmarks (``make bench`` / ``graspbench bench``): figures printed, never asserted.

Prints, for this machine: scene build + settle wall time per suite, mj_step rate with the arm
still, RGB and depth render times of the scene's own camera at its full sensor size and at the
policy's crop, trial throughput (median wall time per trial, trials per minute, real-time
factor, resident memory) with 1 and 2 workers, the harness's overhead (a whole ur5-wrist-single
trial against raw ``mj_step`` for its number of physics steps, and where the rest of its wall
time goes), a trial's commands stepped from Python against ``mujoco.rollout`` in C, what
isolating a policy in a process of its own costs per ``predict`` and per start, dataset labelling throughput (labelled grasp
candidates per second, 1 and 2 workers, with the arm and with the free-floating hand), the
precision of each hand's positive labels re-executed as full arm trials and how often the two
hands label a candidate alike, how long a large user mesh takes to become
an object the first time and from the cache, and each network's inference and training time
(float32 beside channels-last and bfloat16). Medians over repeats; every figure of one table
comes from the same invocation (the whole-run and backend tables from each row's median run
of three, taken in turn). The bench process runs with the workers' malloc setting
(``backends.worker.keep_freed_memory``) whichever sections run. ``--quick`` takes fewer
repeats; ``--smoke`` is the smallest setting that still runs every section (the tests run it).
"""

from __future__ import annotations

import os
import resource
import statistics
import tempfile
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from graspbench.errors import GraspbenchError  # noqa: E402

if TYPE_CHECKING:
    import pandas as pd


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def bench_scenes(seeds: int, suites: tuple[str, ...] | None = None) -> None:
    """Build and settle time of each shipped suite's scenes (``suites``: these only)."""
    from graspbench.world.scene import build_world
    from graspbench.world.suite import available_suites, load_suite

    print(f"\n## Scene build + settle (wall s, median of {seeds} seeds)")
    print("| suite | objects | median s | max s | layout tries (max) |")
    print("|---|---|---|---|---|")
    for name in suites or available_suites():
        s = load_suite(name)
        times, tries, nobj = [], [], 0
        for seed in range(seeds):
            t = time.perf_counter()
            w = build_world(s.scene, seed)
            times.append(time.perf_counter() - t)
            tries.append(w.layout_tries)
            nobj = len(w.objects)
        print(f"| {name} | {nobj} | {statistics.median(times):.3f} | {max(times):.3f} | {max(tries)} |")


def bench_physics(steps: int) -> None:
    from graspbench.world.scene import build_world
    from graspbench.world.suite import load_suite

    print(f"\n## Physics, arm still at home ({steps} steps of 2 ms)")
    print("| suite | us / step | real-time factor |")
    print("|---|---|---|")
    for name in ("ur5-wrist-single", "clutter-high"):
        w = build_world(load_suite(name).scene, 0)
        t = time.perf_counter()
        mujoco.mj_step(w.model, w.data, nstep=steps)
        dt = time.perf_counter() - t
        print(f"| {name} | {dt / steps * 1e6:.1f} | {steps * w.model.opt.timestep / dt:.1f}x |")


def bench_render(repeats: int) -> None:
    from graspbench.world.camera import RGBDRenderer
    from graspbench.world.scene import build_world
    from graspbench.world.suite import load_suite

    print(f"\n## Rendering (ms, median of {repeats})")
    print("| suite | camera | size | RGB ms | depth ms |")
    print("|---|---|---|---|---|")
    for name in ("ur5-wrist-single", "rm65-kinect-single"):
        scene = load_suite(name).scene
        w = build_world(scene, 0)
        cam = scene.camera_spec()
        cid = w.model.camera(scene.camera_name).id
        sizes = [cam.with_resolution(cam.sensor_width, cam.sensor_height)]  # the full sensor image
        if cam.crop:
            sizes.append(cam)  # what the policy receives
        for spec in sizes:
            # the scene's camera, its field of view set to what this image size renders
            w.model.cam_fovy[cid] = spec.render_fovy_deg
            r = RGBDRenderer(w.model, spec, scene.camera_name)
            r.render(w.data)
            rgb_ms = _median_time(lambda r=r, w=w: r._render_rgb(w.data), repeats) * 1e3
            depth_ms = _median_time(lambda r=r, w=w: r.render(w.data, rgb=False), repeats) * 1e3
            r.close()
            print(f"| {name} | {scene.camera} {scene.camera_name} | {spec.width}x{spec.height} | {rgb_ms:.1f} | {depth_ms:.1f} |")


def _median_index(values: list[float]) -> int:
    """The index of the median of ``values`` (the lower middle one for an even count)."""
    order = sorted(range(len(values)), key=values.__getitem__)
    return order[(len(values) - 1) // 2]


def _ratio(ratio: float, repeats: list[float], lead: str = "") -> str:
    """A ratio of medians with the range of the repeats' own ratios: ``1.86x (1.85-1.88x)``."""
    return f"{ratio:.2f}x ({lead}{min(repeats):.2f}-{max(repeats):.2f}x)"


def _timed_run(policy: str, trials: int, seed: int, suite: str = "ur5-wrist-single", workers: int = 2,
               **run_options) -> tuple[float, pd.DataFrame, dict]:
    """One run of ``policy`` on ``suite`` with ``workers`` workers into a temporary folder: (wall s,
    the records sorted by trial id, the manifest); ``run_options`` go to :func:`graspbench.running.runner.run`."""
    import json

    from graspbench.running.runner import run
    from graspbench.running.store import MANIFEST_FILE, load

    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        run(suite, [policy], trials, seed=seed, workers=workers, out=out, progress=False, **run_options)
        wall = time.perf_counter() - t
        df = load(out).sort_values("trial_id").reset_index(drop=True)
        manifest = json.loads((Path(out) / MANIFEST_FILE).read_text())
    return wall, df, manifest


def _warm_up_runs(policy: str) -> None:
    """One 2-trial run of ``policy`` in a temporary folder, so that the driver's first-run costs
    (imports, caches) fall on no measured run."""
    _timed_run(policy, 2, 100, workers=1)


def bench_trials(single: int, clutter: int, policy: str, repeats: int = 3) -> None:
    """Throughput of whole runs (worker start-up included, as a user sees it): ``single``
    ur5-wrist-single and ``clutter`` clutter-high trials on 1 and on 2 workers, after a warm-up run,
    the two run in turn ``repeats`` times, in alternating order (the machine's own drift falls on
    both alike); each cell gives the median run, and 2 vs 1 the ratio of the medians with the
    range of the repeats' ratios. Trials a second per core: of the run, over its workers (at most
    the machine's cores)."""
    print(f"\n## Trials ({policy}; {single} ur5-wrist-single and {clutter} clutter-high trials per run; worker start-up "
          f"included; 1 and 2 workers in turn, {repeats} times, median run)")
    print("| suite | workers | median wall s / trial | trials / min | real-time factor | success | peak RSS MiB (largest process) "
          "| trials / s per core |")
    print("|---|---|---|---|---|---|---|---|")
    _warm_up_runs(policy)
    for name, n in (("ur5-wrist-single", single), ("clutter-high", clutter)):
        walls: dict[int, list[float]] = {1: [], 2: []}
        runs: dict[int, list[pd.DataFrame]] = {1: [], 2: []}
        for r in range(repeats):
            for workers in ((1, 2) if r % 2 == 0 else (2, 1)):
                wall, df, _ = _timed_run(policy, n, 100, suite=name, workers=workers)
                walls[workers].append(wall)
                runs[workers].append(df)
        per_min = {}
        for workers in (1, 2):
            k = _median_index(walls[workers])
            df, wall = runs[workers][k], walls[workers][k]
            per_min[workers] = n / wall * 60
            sim = float(df["motion_s"].sum())
            rss = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024
            print(f"| {name} | {workers} | {df['wall_s'].median():.3f} | {per_min[workers]:.1f} | "
                  f"{sim / wall:.1f}x | {df['success'].mean():.2f} | {rss:.0f} | "
                  f"{per_min[workers] / 60 / min(workers, os.cpu_count() or 1):.2f} |")
        ratios = [w1 / w2 for w1, w2 in zip(walls[1], walls[2])]
        print(f"| {name} | 2 vs 1 | | {_ratio(per_min[2] / per_min[1], ratios, 'repeats ')} "
              f"| | | | |")


def bench_overhead(trials: int, policy: str) -> None:
    """A whole ur5-wrist-single trial against raw ``mj_step`` for the same number of steps.

    Each trial runs in this process, one after another (after one warm-up trial; malloc set up
    as in a worker, see ``main``): once clean for its wall time, once instrumented
    (``trial_profile``) for its physics steps (settle and motion) and where its wall time goes,
    once recording its actuator commands. Raw stepping runs on the trial's own model, built and settled afresh: ``nstep`` steps in one call with
    the arm holding home, and the trial's recorded commands replayed one step at a time (the
    floor of any harness that sends a new target every step). Ratios are wall / raw."""
    from graspbench.policies.registry import load_policy
    from graspbench.running.runner import trial_seed
    from graspbench.trial.profile import (MOTION_STEPS, PARTS, SETTLE_STEPS, clean_trial_wall, profile_trial,
                                          raw_step_time, replay_step_time, trial_controls)
    from graspbench.world.suite import load_suite

    suite, pol = load_suite("ur5-wrist-single"), load_policy(policy)
    clean_trial_wall(suite, trial_seed(0, trials), pol)  # warm-up: caches, the GL context, imports
    print(f"\n## Harness overhead ({policy}; {trials} ur5-wrist-single trials in one process, after a warm-up trial)")
    print("| trial | physics steps (motion) | trial wall ms | raw mj_step ms, at rest (nstep) | wall / raw | "
          "raw mj_step ms, the trial's commands replayed | wall / replay | mj_step inside the trial ms | "
          "replay ends as the trial | success |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows, profiles = [], []
    for k in range(trials):
        seed = trial_seed(0, k)
        wall, records = clean_trial_wall(suite, seed, pol)
        prof = profile_trial(suite, seed, pol)
        raw = raw_step_time(suite, seed, prof.steps)
        ctrls, final = trial_controls(suite, seed, pol)
        replay, replay_final = replay_step_time(suite, seed, ctrls)
        replay += prof.parts_s[SETTLE_STEPS]  # the settle's steps are one nstep call in the trial too
        inside = prof.parts_s[SETTLE_STEPS] + prof.parts_s[MOTION_STEPS]
        same = "yes" if np.array_equal(final, replay_final) else "no"
        rows.append((prof.steps, wall, raw, replay, inside))
        profiles.append(prof)
        print(f"| {k} | {prof.steps} ({prof.motion_steps}) | {wall * 1e3:.1f} | {raw * 1e3:.1f} | {wall / raw:.2f}x | "
              f"{replay * 1e3:.1f} | {wall / replay:.2f}x | {inside * 1e3:.1f} | {same} | {records[0].success} |")
    steps, wall, raw, replay, inside = (sum(col) for col in zip(*rows))
    print(f"| all | {steps} | {wall * 1e3:.1f} | {raw * 1e3:.1f} | {wall / raw:.2f}x | {replay * 1e3:.1f} | "
          f"{wall / replay:.2f}x | {inside * 1e3:.1f} | | |")
    print(f"| median | | | | {statistics.median(r[1] / r[2] for r in rows):.2f}x | | "
          f"{statistics.median(r[1] / r[3] for r in rows):.2f}x | | | |")
    inst = sum(p.wall_s for p in profiles)
    print(f"\nThe trial's own commands replayed take {replay / raw:.2f}x the raw steps at rest (the arm moves, "
          f"the pads press the object): the least wall / raw a harness could reach.")
    print(f"\nWhere the time goes (instrumented runs, {inst * 1e3 / trials:.1f} ms a trial; "
          f"{(inst - wall) * 1e3 / trials:+.1f} ms a trial against the clean runs)")
    print("| part | ms / trial | share of the trial | calls / trial |")
    print("|---|---|---|---|")
    for part in PARTS:
        t = sum(p.parts_s[part] for p in profiles)
        n = sum(p.calls[part] for p in profiles)
        print(f"| {part} | {t * 1e3 / trials:.2f} | {t / inst:.1%} | {n / trials:.0f} |")


def bench_stepping(trials: int, policy: str, repeats: int) -> None:
    """Each trial's own actuator commands stepped from Python (one ``ctrl`` write and one
    ``mj_step`` a step, as the executor steps a watched motion) against ``mujoco.rollout`` in C:
    in one call, in chunks of 100 steps and of 5 (the executor's stability and table-contact
    cadences, counted here over the whole trial rather than per motion), beside raw ``mj_step``
    at rest. Medians of ``repeats`` runs each on freshly built worlds, the ways taken in turn,
    in reverse order every other repeat; "same" says whether every way ends in the Python
    replay's qpos bit for bit ("warning" where a MuJoCo warning stopped a rollout). Then two
    trials' commands stepped in C one after the other against two Python threads at once
    (``mujoco.rollout`` releases the GIL): what many worlds in one process could gain."""
    import threading

    from graspbench.policies.registry import load_policy
    from graspbench.running.runner import trial_seed
    from graspbench.trial.profile import (RolloutWarning, raw_step_time, replay_step_time, rollout_step_time,
                                          rollout_steps, trial_controls)
    from graspbench.world.scene import build_world
    from graspbench.world.suite import load_suite

    suite, pol = load_suite("ur5-wrist-single"), load_policy(policy)
    ways = (("Python", lambda s, c: replay_step_time(suite, s, c)),
            ("C, one call", lambda s, c: rollout_step_time(suite, s, c)),
            ("C, chunks of 100", lambda s, c: rollout_step_time(suite, s, c, 100)),
            ("C, chunks of 5", lambda s, c: rollout_step_time(suite, s, c, 5)))
    print(f"\n## Stepping a trial's commands: Python against C ({policy}; {trials} ur5-wrist-single trials, "
          f"median of {repeats} runs each)")
    print("| trial | motion steps | raw mj_step at rest ms | " + " | ".join(f"{n} ms" for n, _ in ways) + " | same |")
    print("|---|---|---|" + "---|" * len(ways) + "---|")
    controls, totals = [], dict.fromkeys(["raw"] + [n for n, _ in ways], 0.0)
    for k in range(trials):
        seed = trial_seed(0, k)
        ctrls, final = trial_controls(suite, seed, pol)
        controls.append((seed, ctrls))
        times = {n: [] for n in totals}
        same = "yes"
        for r in range(repeats):
            times["raw"].append(raw_step_time(suite, seed, len(ctrls)))
            for name, fn in (ways if r % 2 == 0 else ways[::-1]):
                try:
                    t, q = fn(seed, ctrls)
                except RolloutWarning:
                    same, t = "warning", float("nan")
                else:
                    if same == "yes" and not np.array_equal(q, final):
                        same = "no"
                times[name].append(t)
        med = {n: statistics.median(v) for n, v in times.items()}
        for n in totals:
            totals[n] += med[n]
        print(f"| {k} | {len(ctrls)} | " + " | ".join(f"{med[n] * 1e3:.1f}" for n in totals) +
              f" | {same} |")
    raw, py = totals["raw"], totals["Python"]
    print("| all, / raw | | 1.00x | " + " | ".join(f"{totals[n] / raw:.2f}x" for n, _ in ways) + " | |")
    print("| all, / Python | | | " + " | ".join(f"{totals[n] / py:.2f}x" for n, _ in ways) + " | |")
    if len(controls) < 2:
        return
    (s0, c0), (s1, c1) = controls[:2]
    seq, par = [], []
    for _ in range(repeats):
        worlds = [build_world(suite.scene, s) for s in (s0, s1)]
        seq.append(sum(rollout_steps(w.model, w.data, c) for w, c in zip(worlds, (c0, c1))))
        worlds = [build_world(suite.scene, s) for s in (s0, s1)]
        threads = [threading.Thread(target=rollout_steps, args=(w.model, w.data, c)) for w, c in zip(worlds, (c0, c1))]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        par.append(time.perf_counter() - t0)
    seq_s, par_s = statistics.median(seq), statistics.median(par)
    print(f"\nTwo trials' commands in C, worlds built beforehand: one after the other {seq_s * 1e3:.0f} ms, "
          f"two threads at once {par_s * 1e3:.0f} ms ({seq_s / par_s:.2f}x on {os.cpu_count()} cores).")


#: The trivial policy of :func:`bench_isolation`: one fixed grasp, whatever it sees.
_TRIVIAL_POLICY = """
from graspbench.policies.api import ImageGrasp, Policy


class Trivial(Policy):
    name = "trivial"
    inputs = frozenset({"rgb", "depth"})

    def predict(self, observation):
        return [ImageGrasp(320.0, 240.0, 0.0, 40.0, 0.5)]
"""


def bench_isolation(calls: int, starts: int) -> None:
    """What isolating a policy costs: a trivial policy's ``predict`` at 640 x 480 RGB-D in this
    process and through its host process (plain, and in the bubblewrap sandbox where it works),
    median of ``calls`` calls after ten warm-up ones; the round trip's cost over in-process; the
    host's start (its interpreter, imports and the policy's build; median of ``starts``); and
    the per-trial end of the policy's processes (``end_trial``, nothing to end)."""
    from graspbench.observation import Observation
    from graspbench.policies.registry import load_policy, parse_policy
    from graspbench.running.isolation import sandbox
    from graspbench.running.isolation.modes import Isolation
    from graspbench.running.isolation.proxy import IsolatedPolicy

    rng = np.random.default_rng(0)
    obs = Observation(rgb=rng.integers(0, 256, (480, 640, 3), dtype=np.uint8),
                      depth=rng.uniform(0.4, 0.8, (480, 640)).astype(np.float32),
                      K=np.array([[615.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]]), T_world_camera=np.eye(4),
                      table_height=0.0, workspace_min=np.zeros(3), workspace_max=np.ones(3))

    def per_call(fn, n: int, *args) -> list[float]:
        times = []
        for _ in range(n):
            t = time.perf_counter()
            fn(*args)
            times.append(time.perf_counter() - t)
        return times

    with tempfile.TemporaryDirectory(prefix="graspbench-bench-") as d:
        path = Path(d) / "trivial.py"
        path.write_text(_TRIVIAL_POLICY)
        spec = parse_policy(f"{path}:Trivial")
        here = load_policy(spec)
        per_call(here.predict, 10, obs)
        base = statistics.median(per_call(here.predict, calls, obs))
        hows = ["process"] + (["sandbox"] if not sandbox.unusable() else [])
        print(f"\n## Policy isolation (a trivial policy, 640x480 RGB-D; predict: median of {calls} calls; "
              f"host start: median of {starts})")
        print("| policy runs | predict ms | round trip over in-process ms | host start s | end_trial ms |")
        print("|---|---|---|---|---|")
        print(f"| in the worker (none) | {base * 1e3:.3f} | - | - | - |")
        for how in hows:
            start_s, policy = [], None
            for _ in range(starts):
                if policy is not None:
                    policy.close()
                t = time.perf_counter()
                policy = IsolatedPolicy(spec, Isolation(how))
                start_s.append(time.perf_counter() - t)
            try:
                policy.reset(0)
                per_call(policy.predict, 10, obs)
                med = statistics.median(per_call(policy.predict, calls, obs))
                end = statistics.median(per_call(policy.end_trial, max(3, calls // 20)))
            finally:
                policy.close()
            print(f"| {how} | {med * 1e3:.3f} | {(med - base) * 1e3:.3f} | {statistics.median(start_s):.2f} | "
                  f"{end * 1e3:.2f} |")
        if len(hows) == 1:
            print(f"\nNo sandbox row: {sandbox.unusable()}.")


def bench_backends(trials: int, policy: str, ray_up: bool = True, on_ray: bool = True, repeats: int = 3) -> None:
    """Trials per minute of the local pool and of Ray on this machine, 2 workers each, the same
    ur5-wrist-single trials, after a warm-up run, the rows run in turn ``repeats`` times, each
    turn starting one row later (the machine's drift falls on every row alike): for the whole
    run (start-up included, Ray's own start too) and for the trials' own wall time per worker
    (their summed ``wall_s`` / 2), each row's median run, and whether every run's deterministic
    columns equal the local pool's. The ratios to the local pool are of the medians, with the
    range of the repeats' own ratios. The third row runs on a Ray
    instance started before the run with the actors' environment (as on a cluster that is up,
    started as docs/running.md says: the run pays its actors' start, not Ray's; ``ray_up=False``
    leaves it out; ``on_ray=False`` runs the local row only)."""
    missing = None
    if on_ray:
        try:
            import ray
        except ImportError:  # the local row stands
            on_ray, missing = False, "Ray is not installed (pip install 'graspbench[ray]'): the local row only."
    print(f"\n## Backends ({policy}; {trials} ur5-wrist-single trials, 2 workers; the rows in turn, {repeats} times, "
          f"median run)")
    print("| backend | wall s | trials / min | trial s per worker | trials / min of trial time | success | records as local |")
    print("|---|---|---|---|---|---|---|")
    ref = None
    rows = [("local", "local", False)] + ([("ray", "ray", False)] if on_ray else []) \
        + ([("ray, Ray already up", "ray", True)] if on_ray and ray_up else [])
    runs: dict[str, list[tuple[float, float]]] = {label: [] for label, _, _ in rows}  # (whole, trial time) / run
    same: dict[str, bool] = {label: True for label, _, _ in rows}
    _warm_up_runs(policy)
    success: dict[str, float] = {}
    skipped: dict[str, str] = {}
    for r in range(repeats):
        for label, backend, up in rows[r % len(rows):] + rows[:r % len(rows)]:  # each row first once
            if label in skipped:
                continue
            if up:
                from graspbench.running.backends.ray_backend import shutdown_own_ray, start_local_ray

                try:
                    start_local_ray(2)  # started as docs/running.md starts a cluster: its workers inherit the actors' environment
                except Exception as exc:  # the other rows stand
                    skipped[label] = f"skipped: Ray did not start ({type(exc).__name__})"
                    continue
            try:
                wall, df, _ = _timed_run(policy, trials, 200, backend=backend)
            finally:
                if up:
                    shutdown_own_ray(ray)
            runs[label].append((wall, float(df["wall_s"].sum()) / 2))  # trial time per worker, without start-up
            key = df[["trial_id", "success", "failure", "motion_s"]]
            ref = key if ref is None else ref
            same[label] = same[label] and key.equals(ref)
            success[label] = float(df["success"].mean())
    rates: dict[str, tuple[float, float]] = {}
    for label, _, _ in rows:
        if label in skipped:
            print(f"| {label} | {skipped[label]} | | | | | |")
            continue
        wall, phase = runs[label][_median_index([w for w, _ in runs[label]])]  # the median run
        rates[label] = (trials / wall * 60, trials / phase * 60 if phase > 0 else float("nan"))
        print(f"| {label} | {wall:.1f} | {rates[label][0]:.1f} | {phase:.1f} | {rates[label][1]:.1f} | "
              f"{success[label]:.2f} | {'-' if label == 'local' else 'yes' if same[label] else 'NO'} |")
    for label in [k for k in rates if k != "local"]:  # the rows that ran
        whole = [lw / w for (lw, _), (w, _) in zip(runs["local"], runs[label])]
        own = [lp / p for (_, lp), (_, p) in zip(runs["local"], runs[label])]
        print(f"| {label} / local | | {_ratio(rates[label][0] / rates['local'][0], whole)} "
              f"| | {_ratio(rates[label][1] / rates['local'][1], own)} | | |")
    if missing:
        print(f"\n{missing}")


def _blob_mesh(subdivisions: int):
    """A smooth, non-convex duck-like solid (two ellipsoids on a flat base, m, about 8 x 6 x 8
    cm) with 20 * 4^subdivisions triangles, like a dense scan."""
    from graspbench.objects.primitives import radial_blob, ray_exit_ellipsoid

    body_c, body_r = np.array([0.0, 0.0, 0.024]), np.array([0.040, 0.030, 0.024])
    head_c, head_r = np.array([0.022, 0.0, 0.058]), np.array([0.019, 0.019, 0.019])
    p = np.array([0.015, 0.0, 0.042])

    def radius(d):
        r = np.maximum(ray_exit_ellipsoid(d, p, body_c, body_r), ray_exit_ellipsoid(d, p, head_c, head_r))
        with np.errstate(divide="ignore"):
            floor = np.where(d[:, 2] < 0, (p[2] - 0.004) / np.maximum(-d[:, 2], 1e-12), np.inf)
        return np.minimum(r, floor)

    return radial_blob(radius, tuple(p), subdivisions)


def _narrowest_width_s() -> float:
    """Seconds of :func:`graspbench.objects.graspability.narrowest_grasp_width` on 12 convex parts of 64
    points each in a ring (an object of many CoACD parts), after one warm-up call."""
    from graspbench.objects.graspability import narrowest_grasp_width

    rng = np.random.default_rng(0)
    parts = []
    for k in range(12):
        d = rng.normal(size=(64, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        parts.append(np.array([0.1 * np.cos(k / 4), 0.1 * np.sin(k / 4), 0.03]) + 0.03 * d)
    narrowest_grasp_width(parts)
    t = time.perf_counter()
    narrowest_grasp_width(parts)
    return time.perf_counter() - t


def bench_meshes(subdivisions: int, max_faces: int | None = None, sphere: int = 7) -> None:
    """A large binary STL through the user-mesh loader: first load (read, repair, rest pose,
    simplification, CoACD) in a fresh cache, then the same file again from the cache; and the
    hull facets of an icosphere of ``sphere`` subdivisions (every hull triangle its own facet:
    the facet merge's worst case)."""
    import trimesh

    from graspbench.objects import decomposition, mesh_io, primitives
    from graspbench.objects.rest_pose import hull_facet_table, hull_facets

    v, f = _blob_mesh(subdivisions)
    saved = decomposition.COACD_MAX_FACES
    if max_faces is not None:
        decomposition.COACD_MAX_FACES = max_faces
    print(f"\n## Large mesh ({len(f)} triangles, binary STL; CoACD on at most {decomposition.COACD_MAX_FACES} triangles)")
    print("| step | wall s |")
    print("|---|---|")
    old_cache = os.environ.get("GRASPBENCH_CACHE")
    try:
        with tempfile.TemporaryDirectory() as tmp:
            os.environ["GRASPBENCH_CACHE"] = os.path.join(tmp, "cache")
            path = os.path.join(tmp, "blob.stl")
            trimesh.Trimesh(v, f, process=False).export(path)
            t = time.perf_counter()
            facets = hull_facets(v)
            print(f"| hull facets alone ({len(facets)} facets) | {time.perf_counter() - t:.2f} |")
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                first = mesh_io.load_mesh_object(path)
            print(f"| first load ({len(first.parts)} parts) | {time.perf_counter() - t:.2f} |")
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                again = mesh_io.load_mesh_object(path)
            print(f"| from the cache ({len(again.parts)} parts) | {time.perf_counter() - t:.3f} |")
        ball = primitives.icosphere(sphere)[0] * 0.05
        t = time.perf_counter()
        n = len(hull_facet_table(ball))
        print(f"| hull facets of a sphere, {n} triangles, each its own facet | {time.perf_counter() - t:.2f} |")
        print(f"| narrowest grasp width, 12 parts of 64 points (the load's too-wide check) | "
              f"{_narrowest_width_s():.3f} |")
    finally:
        decomposition.COACD_MAX_FACES = saved
        if old_cache is None:
            os.environ.pop("GRASPBENCH_CACHE", None)
        else:
            os.environ["GRASPBENCH_CACHE"] = old_cache


def bench_labels(scenes: int, per_object: int, replay: int, hands: tuple[str, ...] = ("arm", "free")) -> None:
    """``dataset generate`` throughput with each hand, and positive labels re-executed as full
    arm trials (the label precision of each hand's 2-worker dataset)."""
    from graspbench.learning.dataset import Dataset
    from graspbench.running.dataset_generate import generate, replay_labels

    print(f"\n## Dataset labels (ur5-wrist-single, {scenes} scenes x {per_object} candidates per object; "
          f"worker start-up included)")
    print("| hand | workers | labelled candidates | positives | wall s | candidates / s | "
          "share of labelling time in execute_grasp |")
    print("|---|---|---|---|---|---|---|")
    precision = []
    with tempfile.TemporaryDirectory() as tmp:
        for hand in hands:
            for workers in (1, 2):
                out = os.path.join(tmp, f"{hand}-w{workers}")
                r = generate("ur5-wrist-single", scenes, out, seed=100, workers=workers, candidates_per_object=per_object,
                             progress=False, hand=hand)
                busy = sum(r["times"].values()) or 1.0
                print(f"| {hand} | {workers} | {r['candidates']} | {r['positives']} | {r['wall_s']:.1f} | "
                      f"{r['candidates_per_s']:.1f} | {r['times'].get('execute_s', 0.0) / busy:.0%} |")
            if r["positives"]:
                precision.append((hand, replay_labels(out, n=replay, seed=0, progress=False)))
        if len(hands) == 2:  # the same scenes and candidates, labelled by each hand
            a, b = (Dataset(os.path.join(tmp, f"{h}-w2")) for h in hands)
            la = {sc.seed: sc.grasps for sc in a.scenes(images=False)}
            lb = {sc.seed: sc.grasps for sc in b.scenes(images=False)}
            ya = np.concatenate([la[s][:, 5] for s in sorted(la)]).astype(bool)
            yb = np.concatenate([lb[s][:, 5] for s in sorted(la)]).astype(bool)
            print(f"\nthe two hands label {int((ya == yb).sum())} of {len(ya)} candidates alike "
                  f"({(ya == yb).mean():.1%}); positive with the {hands[0]} only {int((ya & ~yb).sum())}, "
                  f"with the {hands[1]} only {int((~ya & yb).sum())}")
    for hand, p in precision:
        print(f"\nlabel precision ({hand}): {p['succeeded']} of {p['n']} positive labels succeed as full arm trials "
              f"({p['fraction']:.1%})")


def _net_rows(nets: tuple[str, ...] | None, size: int | None):
    """(name, NetInfo, input side in px, the input as a table says it) of each network or of ``nets``,
    at its design size or ``size``."""
    from graspbench.learning.nets import available_nets, net_info

    for name in nets or available_nets():
        info = net_info(name)
        s = size or info.input_size
        yield name, info, s, f"{info.channels} " + (f"{s}x{s}" if getattr(info.cls, "family", "maps") == "maps"
                                                    else "32x32 patch")


def bench_nets(repeats: int, size: int | None = None, warmup: int = 3, batches: tuple[int, ...] = (4, 8),
               nets: tuple[str, ...] | None = None, policies: tuple[str, ...] | None = None) -> None:
    """CPU inference time of each network (or of ``nets``) at batch 1 (random weights: the time does
    not depend on them), at its design size or ``size`` px square (a multiple every network takes),
    then the learned policies' (or ``policies``') whole predict with the shipped weights (and
    ``predict_batch`` at ``batches``)."""
    try:
        from graspbench.learning.nets import time_inference
    except ImportError as exc:  # torch missing: the section says so instead of failing
        print(f"\n## Network inference: skipped ({exc})")
        return
    print(f"\n## Network inference (CPU, batch 1, ms, median of {repeats}; eager float32)")
    print("| net | input | plain ms | channels-last + fused BN + sub-pixel ms | bfloat16 ms | published (GPU) |")
    print("|---|---|---|---|---|---|")
    for name, info, s, shape in _net_rows(nets, size):
        kw = {"size": s, "warmup": warmup}
        plain = time_inference(name, repeats, **kw)
        fast = time_inference(name, repeats, channels_last=True, fuse_bn=True, subpixel=True, **kw)
        bf16 = time_inference(name, repeats, channels_last=True, fuse_bn=True, subpixel=True, bfloat16=True, **kw)
        print(f"| {name} | {shape} | {plain:.1f} | {fast:.1f} | {bf16:.1f} "
              f"| {PUBLISHED_GPU_MS.get(name, '-') if s == info.input_size else '-'} |")
    bench_learned_policies(repeats, batches, policies)


def _sample_ms(size: int, repeats: int) -> float:
    """Median ms to read one stored 300 x 300 RGB-D scene (PNG and compressed depth) and make its
    augmented training sample at ``size`` px (what a loader process does per image)."""
    from graspbench.learning.dataset import Dataset, DatasetMeta, DatasetWriter
    from graspbench.learning.training import make_sample

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "one"
        depth = (0.55 + 0.05 * rng.random((300, 300))).astype(np.float32)
        rgb = rng.integers(0, 255, (300, 300, 3), dtype=np.uint8)
        grasps = np.array([[150 + 20 * k, 150, 0.3 * k, 40, 15, 1] for k in range(-2, 3)], float)
        with DatasetWriter(root, DatasetMeta(name="one", split={"train": ["a"], "val": [], "test": []})) as w:
            w.add_scene(rgb, depth, np.eye(3), None, grasps, ["a"], seed=0, split="train")
        ds = Dataset(root)
        times = []
        for k in range(repeats + 1):
            t0 = time.perf_counter()
            sc = ds[0]
            make_sample(sc.depth, sc.rgb, sc.grasps, "rgbd", size, 0.75, k % 4)
            times.append((time.perf_counter() - t0) * 1e3)
        return float(np.median(times[1:]))


def bench_training(repeats: int, size: int | None = None, batch: int = 8, nets: tuple[str, ...] | None = None) -> None:
    """CPU training time of each network, seconds per image of one optimiser step at ``batch``
    (random weights and data: the time does not depend on them), at its design size or ``size`` px:
    float32, float32 channels-last, and bfloat16 autocast channels-last (``graspbench train
    --precision bfloat16 --channels-last``), and the speed-up of the last over the first; then the
    time a loader process takes to make one image's sample."""
    try:
        from graspbench.learning.nets import time_training_step
    except ImportError as exc:
        print(f"\n## Network training: skipped ({exc})")
        return
    print(f"\n## Network training (CPU, s per image of an optimiser step at batch {batch}, median of {repeats})")
    print("| net | input | float32 s | float32 channels-last s | bfloat16 channels-last s | speed-up |")
    print("|---|---|---|---|---|---|")
    for name, _, s, shape in _net_rows(nets, size):
        kw = {"size": s, "batch": batch}
        plain = time_training_step(name, repeats, **kw)
        cl = time_training_step(name, repeats, channels_last=True, **kw)
        bf16 = time_training_step(name, repeats, channels_last=True, bfloat16=True, **kw)
        print(f"| {name} | {shape} | {plain:.3f} | {cl:.3f} | {bf16:.3f} | {plain / bf16:.2f}x |")
    ms = _sample_ms(size or 224, max(3, repeats))
    print(f"| (a loader process: read one stored scene and make its sample, {size or 224} px) | | {ms / 1e3:.3f} | | | |")


# per-image times the authors report on a GPU, for scale (not comparable hardware)
PUBLISHED_GPU_MS = {"ggcnn": "19 ms (Morrison et al. 2018)", "grconvnet": "20 ms (Kumra et al. 2020, via the DCSFC-Grasp paper)",
                    "dcsfc-grasp": "22 ms (the DCSFC-Grasp paper, Table 1)",
                    "tf-grasp": "41.6 ms, RTX 3090 (via the SGNet paper)", "sgnet": "12.5 ms, RTX 3070 (the SGNet paper)"}


def bench_learned_policies(repeats: int, batches: tuple[int, ...] = (4, 8), policies: tuple[str, ...] | None = None) -> None:
    """A learned policy's whole predict (network input, the net, post-processing, back to image
    pixels) with the shipped weights, on ur5-wrist-single's first observation; every learned
    policy, or ``policies``."""
    from graspbench.policies.registry import LEARNED, load_policy, policy_options
    from graspbench.running.runner import trial_seed
    from graspbench.trial.run import first_observation
    from graspbench.world.suite import load_suite

    suite = load_suite("ur5-wrist-single")
    _, obs = first_observation(suite.scene, trial_seed(0, 0))
    print(f"\n## Learned policies: whole predict on a ur5-wrist-single observation (ms, median of {repeats}; "
          f"shipped weights, default options; the last column with bfloat16=true)")
    print("| policy | net | predict ms | grasps | "
          + " | ".join(f"predict_batch ms per image, batch {b}" for b in batches) + " | predict ms, bfloat16 |")
    print("|---|---|---|---|" + "---|" * len(batches) + "---|")

    def predict_ms(policy) -> float:
        policy.predict(obs)  # warm-up
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            policy.predict(obs)
            times.append((time.perf_counter() - t0) * 1e3)
        return float(np.median(times))

    for name in policies or LEARNED:
        try:
            policy = load_policy(name)
        except GraspbenchError as exc:  # no shipped weights yet (or no torch): say so, the other sections stand
            print(f"| {name} | - | skipped: {str(exc).splitlines()[0][:80]} | - |" + " - |" * (len(batches) + 1))
            continue
        grasps = policy.predict(obs)
        one = predict_ms(policy)
        per_image = []
        for b in batches:
            policy.predict_batch([obs] * b)  # warm-up
            tb = []
            for _ in range(max(3, repeats // b) if repeats >= 3 else 1):  # smoke (repeats 2): one timed call
                t0 = time.perf_counter()
                policy.predict_batch([obs] * b)
                tb.append((time.perf_counter() - t0) * 1e3 / b)
            per_image.append(float(np.median(tb)))
        bf16 = "-"  # a policy without the option (cascaded-angle)
        if "bfloat16" in (policy_options(type(policy)) or ()):
            try:
                bf16 = f"{predict_ms(load_policy(name + ':bfloat16=true')):.1f}"
            except Exception as exc:  # an operation torch lacks in bfloat16 here: say so, the table stands
                bf16 = f"failed: {str(exc).splitlines()[0][:60]}"
        print(f"| {name} | {policy.meta['net']} | {one:.1f} | {len(grasps)} | "
              + " | ".join(f"{t:.1f}" for t in per_image) + f" | {bf16} |")


def bench_policy_server(trials: int, policy: str = "grconvnet", on_ray: bool = True) -> None:
    """Trials per minute of a learned policy with and without the policy server (2 workers, the
    same ur5-wrist-single trials, one run each, back to back), on the local pool and, with Ray
    installed, on a Ray instance of the run's own (the server then in a Ray actor; Ray's start
    is in the wall time), the server's batch sizes, and whether the records' deterministic
    columns are those of the local run without the server. ``on_ray`` False: the local rows only."""
    try:
        import torch  # noqa: F401
    except ImportError:
        print("\n## Policy server: skipped (torch is not installed: pip install 'graspbench[learned]')")
        return
    backends = ["local"]
    if on_ray:
        try:
            import ray  # noqa: F401

            backends.append("ray")
        except ImportError:  # Ray not installed: the local rows only
            pass
    print(f"\n## Policy server ({policy}; {trials} ur5-wrist-single trials, 2 workers, one run each, back to back)")
    print("| backend | server | wall s | trials / min | predict s (median) | batches (size: calls) | records as local without |")
    print("|---|---|---|---|---|---|---|")
    ref, rates = None, {}
    for backend in backends:
        for served in (False, True):
            wall, df, manifest = _timed_run(policy, trials, 300, policy_server=served, backend=backend)
            batches = manifest.get("policy_server_batches", {})
            key = df[["trial_id", "success", "failure", "motion_s", "grasp_x", "grasp_yaw"]]
            same = "-" if ref is None else ("yes" if key.equals(ref) else "NO")
            ref = key if ref is None else ref
            rates[backend, served] = trials / wall * 60
            sizes = ", ".join(f"{n}: {k}" for n, k in batches.items()) or "-"
            where = "Ray actor" if served and backend == "ray" else "process" if served else "no"
            print(f"| {backend} | {where} | {wall:.1f} | {rates[backend, served]:.1f} "
                  f"| {df['predict_s'].median():.3f} | {sizes} | {same} |")
    for backend in backends:
        print(f"| {backend} | with / without | | {rates[backend, True] / rates[backend, False]:.2f}x | | | |")


SECTIONS = ("scenes", "physics", "render", "trials", "overhead", "stepping", "backends", "server", "isolation", "labels", "meshes",
            "nets", "training")


def run_bench(tier: int = 2, policy: str = "oracle", only: str | None = None, out=None) -> int:
    """Print every section's table (or ``only`` one) at ``tier`` 0 (smoke: the smallest setting
    that runs every section), 1 (quick) or 2 (full); ``policy`` runs the trial sections
    (``graspbench bench``)."""
    if only is not None and only not in SECTIONS:
        raise GraspbenchError(f"unknown bench section {only!r}; known: {', '.join(SECTIONS)}")
    tier_i = tier
    from graspbench.running.backends.worker import keep_freed_memory

    keep_freed_memory()  # the in-process sections measure as a worker runs
    pick = lambda *values: values[tier_i]  # noqa: E731  (smoke, quick, full)
    print(f"# graspbench bench (mujoco {mujoco.__version__}, {os.cpu_count()} cores, numpy {np.__version__})")
    if only in (None, "scenes"):  # smoke: two suites (tests/world/test_scene.py builds every suite)
        bench_scenes(pick(1, 3, 10), pick(("ur5-wrist-single", "clutter-high"), None, None))
    if only in (None, "physics"):
        bench_physics(pick(200, 1000, 5000))
    if only in (None, "render"):
        bench_render(pick(2, 5, 20))
    if only in (None, "trials"):
        bench_trials(pick(2, 24, 120), pick(1, 6, 30), policy, pick(1, 1, 3))
    if only in (None, "overhead"):
        bench_overhead(pick(1, 5, 20), policy)
    if only in (None, "stepping"):
        bench_stepping(pick(2, 4, 10), policy, pick(1, 3, 5))
    if only in (None, "backends"):
        # smoke: the local row (tests/running/test_ray_backend.py runs Ray against the local pool)
        bench_backends(pick(4, 40, 120), "centroid-pca", on_ray=not (tier == 0), repeats=pick(1, 1, 3))
    if only in (None, "server"):
        bench_policy_server(pick(2, 20, 60), on_ray=not (tier == 0))  # smoke: the local rows (the test suite's time)
    if only in (None, "isolation"):
        bench_isolation(*pick((20, 1), (300, 3), (2000, 5)))
    if only in (None, "labels"):
        bench_labels(*pick((1, 4, 2), (6, 16, 20), (40, 32, 200)))
    if only in (None, "meshes"):
        # smoke: 20k triangles simplified to 1000 for CoACD; quick and full: 1.3M triangles
        bench_meshes(*pick((5, 1000, 5), (8, None, 7), (8, None, 7)))
    if only in (None, "nets"):
        # smoke: two networks at 96 x 96 px (a multiple of every network's), one warm-up pass, and two
        # policies (one with the bfloat16 option, one without)
        smoke = (96, 1, (2,), ("ggcnn", "grconvnet16"), ("ggcnn", "cascaded-angle"))
        bench_nets(pick(2, 10, 30), *pick(smoke, (None, 3, (4, 8)), (None, 3, (4, 8))))
    if only in (None, "training"):
        # smoke: two nets at 96 px, batch 2
        bench_training(*pick((1, 96, 2, ("ggcnn", "grconvnet16")), (1, None, 4, None), (3, None, 8, None)))
    return 0
