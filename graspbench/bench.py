"""Benchmarks (``make bench`` / ``python -m graspbench.bench``): figures printed, never asserted.

Prints, for this machine: scene build + settle wall time per suite, mj_step rate with the arm
still, RGB and depth render times at 640x480 and 300x300, and trial throughput (median wall time
per trial, trials per minute, real-time factor, resident memory) with 1 and 2 workers.
Medians over repeats; every figure of one table comes from the same run.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def bench_scenes(seeds: int) -> None:
    from graspbench.scene import build_world
    from graspbench.suite import available_suites, load_suite

    print(f"\n## Scene build + settle (wall s, median of {seeds} seeds)")
    print("| suite | objects | median s | max s | layout tries (max) |")
    print("|---|---|---|---|---|")
    for name in available_suites():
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
    from graspbench.scene import build_world
    from graspbench.suite import load_suite

    print(f"\n## Physics, arm still at home ({steps} steps of 2 ms)")
    print("| suite | us / step | real-time factor |")
    print("|---|---|---|")
    for name in ("seed000-single", "clutter-high"):
        w = build_world(load_suite(name).scene, 0)
        t = time.perf_counter()
        mujoco.mj_step(w.model, w.data, nstep=steps)
        dt = time.perf_counter() - t
        print(f"| {name} | {dt / steps * 1e6:.1f} | {steps * w.model.opt.timestep / dt:.1f}x |")


def bench_render(repeats: int) -> None:
    from graspbench.camera import RGBDRenderer, CameraSpec
    from graspbench.scene import build_world
    from graspbench.suite import load_suite

    print(f"\n## Rendering (ms, median of {repeats})")
    print("| size | RGB ms | depth ms |")
    print("|---|---|---|")
    w = build_world(load_suite("seed000-single").scene, 0)
    for W, H in ((640, 480), (300, 300)):
        spec = CameraSpec("bench", W, H, 58.0, 0.1, 5.0)
        r = RGBDRenderer(w.model, spec, "wrist")
        r.render(w.data)
        rgb_ms = _median_time(lambda: r._render_rgb(w.data), repeats) * 1e3
        depth_ms = _median_time(lambda: r.render(w.data, rgb=False), repeats) * 1e3
        r.close()
        print(f"| {W}x{H} | {rgb_ms:.1f} | {depth_ms:.1f} |")


def bench_trials(trials: int, policy: str) -> None:
    """Throughput of whole runs (worker start-up included, as a user sees it)."""
    from graspbench.results import load
    from graspbench.runner import run

    print(f"\n## Trials ({policy}; {4 * trials} seed000-single and {trials} clutter-high trials per cell; worker start-up included)")
    print("| suite | workers | median wall s / trial | trials / min | real-time factor | success | peak RSS MiB (largest process) |")
    print("|---|---|---|---|---|---|---|")
    for name, n in (("seed000-single", 4 * trials), ("clutter-high", trials)):
        per_min = {}
        for workers in (1, 2):
            with tempfile.TemporaryDirectory() as out:
                t = time.perf_counter()
                run(name, [policy], n, seed=100, workers=workers, out=out, progress=False)
                wall = time.perf_counter() - t
                df = load(out)
            per_min[workers] = n / wall * 60
            sim = float(df["motion_s"].sum())
            rss = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024
            print(f"| {name} | {workers} | {df['wall_s'].median():.3f} | {per_min[workers]:.1f} | "
                  f"{sim / wall:.1f}x | {df['success'].mean():.2f} | {rss:.0f} |")
        print(f"| {name} | 2 vs 1 | | {per_min[2] / per_min[1]:.2f}x | | | |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--quick", action="store_true", help="fewer repeats")
    p.add_argument("--policy", default="oracle")
    p.add_argument("--only", choices=["scenes", "physics", "render", "trials"])
    a = p.parse_args(argv)
    q = a.quick
    print(f"# graspbench bench (mujoco {mujoco.__version__}, {os.cpu_count()} cores, numpy {np.__version__})")
    if a.only in (None, "scenes"):
        bench_scenes(3 if q else 10)
    if a.only in (None, "physics"):
        bench_physics(1000 if q else 5000)
    if a.only in (None, "render"):
        bench_render(5 if q else 20)
    if a.only in (None, "trials"):
        bench_trials(6 if q else 30, a.policy)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
