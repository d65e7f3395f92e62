"""``graspbench render-trial``, ``render-grasps``, ``render-maps``: pictures and videos of trials."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from graspbench.cli.common import UsageError, frame_rate, frame_size, int_at_least


def _cmd_render_trial(args) -> int:
    from graspbench.analysis.trial_pictures import rerun_trial, write_keyframes

    if not args.out and not args.video:
        raise UsageError("say where the pictures go: --out FOLDER (keyframes), --video FILE.mp4, or both")
    video = None
    if args.video:
        from graspbench.analysis.video import TrialVideo

        video = TrialVideo(args.video, fps=args.fps, size=args.video_size)
    try:
        pictures = rerun_trial(args.suite, args.policy, args.seed, args.index, on_step=video)
    finally:
        frames_written = video.close() if video is not None else 0
    rec = pictures.records[0]
    frames = pictures.attempts[-1] if pictures.attempts else {}
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
    written = write_keyframes(frames, args.out) if args.out else []
    print(json.dumps({k: v for k, v in rec.to_row().items() if k in (
        "trial_id", "policy", "success", "failure", "object", "cycle_s", "motion_s", "perception_s", "detail")}, indent=2))
    if "approach" not in frames:
        print("no motion was executed (see failure); wrote no keyframes", file=sys.stderr)
    for p in written:
        print(f"wrote {p}", file=sys.stderr)
    if video is not None:
        if frames_written:
            print(f"wrote {args.video} ({frames_written} frames at {args.fps:g} fps, {video.size[0]}x{video.size[1]}, "
                  f"{video.duration_s:.2f} s simulated)", file=sys.stderr)
        else:
            print("the trial moved nothing: no video written", file=sys.stderr)
    return 0


def _cmd_render_grasps(args) -> int:
    """A sheet of executed grasps: a row per trial, a column per policy, each tile the capture the
    policy saw with the grasp the trial executed and how the trial ended."""
    import numpy as np

    from graspbench.analysis.render import draw_grasp, save_png, side_by_side
    from graspbench.policies.registry import load_policy, policy_label
    from graspbench.running.runner import trial_id, trial_seed
    from graspbench.trial.run import run_trial
    from graspbench.world.suite import load_suite

    suite = load_suite(args.suite)
    policies = [(policy_label(p), load_policy(p)) for p in args.policy]
    rows = []
    for k in range(args.first, args.first + args.trials):
        seed = trial_seed(args.seed, k)
        tiles, labels = [], []
        for label, policy in policies:
            seen: dict[str, object] = {}

            def on_grasp(obs, target, seen=seen):
                seen["img"] = draw_grasp(obs.rgb, obs, target) if target is not None else obs.rgb

            rec = run_trial(suite.scene, suite.name, seed, policy, label, trial_id(suite.name, args.seed, k),
                            suite.trial, on_grasp=on_grasp, always_rgb=True)[0]
            img = seen.get("img")
            if img is None:  # nothing executed (no grasp, invalid, unreachable): the scene as it was seen
                from graspbench.trial.run import first_observation

                img = first_observation(suite.scene, seed)[1].rgb
            tiles.append(img)
            labels.append(f"{label}: {'success' if rec.success else rec.failure}")
        rows.append(side_by_side(tiles, height=args.size, labels=labels))
    path = save_png(args.out, np.vstack(rows))
    first = f" from trial {args.first}" if args.first else ""
    print(f"wrote {path} ({args.trials} trials{first} x {len(policies)} policies, {suite.name}, seed {args.seed})")
    return 0


def _cmd_render_maps(args) -> int:
    """A sheet of what grasp-map network policies see and predict: a row per trial (its first
    capture), two tiles per policy (the input with its peaks, the quality map with the frame its
    peaks must lie in; :mod:`graspbench.analysis.map_pictures`)."""
    import numpy as np

    from graspbench.analysis.map_pictures import map_tiles
    from graspbench.analysis.render import save_png, side_by_side
    from graspbench.policies.registry import load_policy, policy_label
    from graspbench.running.runner import trial_seed
    from graspbench.trial.run import first_observation
    from graspbench.world.suite import load_suite

    suite = load_suite(args.suite)
    policies = [(policy_label(p), load_policy(p)) for p in args.policy]
    rows = []
    for k in range(args.first, args.first + args.trials):
        obs = first_observation(suite.scene, trial_seed(args.seed, k))[1]
        tiles, labels = [], []
        for label, policy in policies:
            t = map_tiles(policy, obs, args.size)
            tiles += [t.input, t.quality]
            labels += [f"{label}, trial {k}: {len(t.grasps)} peaks",
                       f"q max {t.max_quality:.2f}, border {t.border_px}/{policy.size}"]
        rows.append(side_by_side(tiles, height=args.size, labels=labels))
    path = save_png(args.out, np.vstack(rows))
    first = f" from trial {args.first}" if args.first else ""
    print(f"wrote {path} ({args.trials} trials{first} x {len(policies)} policies, {suite.name}, seed {args.seed})")
    return 0


def _sheet_arguments(s, policy_help: str, size: int, size_help: str) -> None:
    """The arguments of a picture sheet of trials (rows) and policies: render-grasps, render-maps."""
    s.add_argument("--suite", required=True)
    s.add_argument("--policy", required=True, action="append", help=policy_help)
    s.add_argument("--seed", type=int_at_least(0), default=0, help="base seed of the run")
    s.add_argument("--trials", type=int_at_least(1), default=4, help="rows: N trials of the run, from --first")
    s.add_argument("--first", type=int_at_least(0), default=0, help="the first row's trial index (default 0)")
    s.add_argument("--size", type=int_at_least(32), default=size, help=size_help)
    s.add_argument("--out", required=True, help="PNG file")


def add_parsers(sub) -> None:
    """Add this module's commands to the ``graspbench`` subparsers ``sub``."""
    s = sub.add_parser("render-trial", help="keyframes (PNG) and a video (MP4) of one trial")
    s.add_argument("--suite", required=True)
    s.add_argument("--policy", required=True)
    s.add_argument("--seed", type=int, default=0, help="base seed of the run")
    s.add_argument("--index", type=int, default=0, help="trial index within the run")
    s.add_argument("--out", help="folder for the PNGs")
    s.add_argument("--video", metavar="FILE.mp4", help="also film the trial's simulation (MP4, mp4v codec)")
    s.add_argument("--fps", type=frame_rate, default=25.0, help="video frames per simulated second (default 25)")
    s.add_argument("--video-size", type=frame_size, default=(640, 480), metavar="WIDTHxHEIGHT",
                   help="video frame size in pixels (default 640x480)")
    s.set_defaults(func=_cmd_render_trial)


    s = sub.add_parser("render-grasps", help="a PNG sheet of the grasps policies execute on the same trials")
    _sheet_arguments(s, "repeat for each column", 220, "tile height (px)")
    s.set_defaults(func=_cmd_render_grasps)


    s = sub.add_parser("render-maps", help="a PNG sheet of grasp-map networks' inputs, peaks and quality maps")
    _sheet_arguments(s, "a grasp-map network policy; repeat for more", 240, "tile side (px)")
    s.set_defaults(func=_cmd_render_maps)

