"""The ``graspbench`` command line: objects, suites, policies, nets, scene, run, table, report, compare, render-trial, render-grasps, render-maps, dataset,
train, evaluate-offline, export-weights, reproduce.

``graspbench run`` takes each policy as ``--policy NAME[:key=value,...]``: a built-in or plugin
name, or ``path/to/file.py:Class``, optionally followed by constructor options
(``--policy ggcnn:weights=weights/a.pt,device=cuda:0``, ``--policy nets/mine.py:Mine:width=300``).
Values read as int, float, bool (true/false) or string; a policy with options is recorded as
``ggcnn[weights=weights/a.pt,device=cuda:0]``, so two option sets of one policy are two policies;
``table --policy`` and ``compare`` take either spelling.
``--trial-timeout SECONDS`` bounds each trial's wall-clock time (default: the suite's
``trial_timeout_s``, else 300 s); a trial past it is recorded as ``timeout`` and the run goes on.
``--backend ray`` runs the trials in Ray actors (``graspbench[ray]``): on a Ray instance of its
own with ``--workers`` CPUs, or with ``--address HOST:PORT`` on a running Ray cluster.

Bad input is one line on stderr, ``graspbench COMMAND: message``, and exit status 2; Ctrl-C
(or SIGTERM) during a run exits 130 and says how to continue. Only graspbench's own errors are caught this
way: a bug shows its traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import warnings
from collections import Counter
from pathlib import Path

from graspbench.errors import GraspbenchError


class UsageError(GraspbenchError):
    """A command line that names something the data does not hold."""


class _Parser(argparse.ArgumentParser):
    """argparse, with a bad argument reported in one line (exit 2) instead of the usage block,
    and an unknown option named before anything else is checked (argparse would first complain
    of the required option it mistook it for)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} -h)\n")

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        self._refuse_unknown_options(args)
        return super().parse_known_args(args, namespace)

    def _refuse_unknown_options(self, args: list[str]) -> None:
        """One line naming the first option in ``args`` that this parser does not know (with the
        nearest known one), for a parser without subcommands; one with subcommands checks only
        the options before its subcommand (the subcommand's parser checks the rest)."""
        import difflib

        known = [o for o in self._option_string_actions if o.startswith("--")]
        has_sub = any(isinstance(a, argparse._SubParsersAction) for a in self._actions)
        for arg in args:
            if arg == "--":
                return
            if not arg.startswith("-") or arg == "-" or _is_number(arg):
                if has_sub:
                    return  # the subcommand: its own parser checks what follows
                continue
            name = arg.split("=", 1)[0]
            if name in self._option_string_actions or (name.startswith("--") and any(k.startswith(name) for k in known)):
                continue
            if not name.startswith("--") and name[:2] in self._option_string_actions:
                continue  # a short option with its value attached (-n3)
            near = difflib.get_close_matches(name, known, n=1)
            self.error(f"unknown option {name}" + (f" (did you mean {near[0]}?)" if near else ""))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _int_at_least(lo: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}")
        return value

    parse.__name__ = f"integer >= {lo}"
    return parse


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds > 0, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected seconds > 0, got {text!r}")
    return value


def _cmd_objects(args) -> int:
    from graspbench.objects.library import get_object_set, objects_table

    rows = objects_table(get_object_set(args.set, scale=args.scale, density_kg_m3=args.density, strict=args.strict))
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'name':<22} {'category':<8} {'size (m)':<22} {'mass (kg)':>9} {'parts':>5}")
    for r in rows:
        size = " x ".join(f"{s:.3f}" for s in r["size_m"])
        print(f"{r['name']:<22} {r['category']:<8} {size:<22} {r['mass_kg']:>9.3f} {r['n_parts']:>5}")
    print(f"{len(rows)} objects")
    return 0


def _cmd_suites(args) -> int:
    from graspbench.world.suite import available_suites, load_suite

    for name in available_suites():
        s = load_suite(name)
        print(f"{name:<16} {s.scene.arm:<5} {s.scene.camera_mount:<6} {s.mode:<8} {s.description}")
    return 0


def _cmd_policies(args) -> int:
    from graspbench.policies.registry import known_policies, policies_markdown, policy_class, policy_options

    if args.markdown:
        print(policies_markdown(), end="")
        return 0
    if args.learned:
        from graspbench.policies.registry import LEARNED

        print(" ".join(LEARNED))
        return 0

    for name in known_policies():
        try:
            opts = policy_options(policy_class(name))
            text = "any keyword" if opts is None else (", ".join(opts) or "none")
        except GraspbenchError as exc:
            text = f"(cannot load: {exc})"
        print(f"{name:<18} options: {text}")
    return 0


def _cmd_nets(args) -> int:
    from graspbench.learning.nets import nets_table  # raises TorchMissing (one line) without torch

    rows = nets_table(receptive_field=args.receptive_field)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    rf = args.receptive_field
    print(f"{'name':<16} {'parameters':>10} {'channels':<9} {'input':<9} {'paper':>10}  "
          + ("receptive field  " if rf else "") + "description")
    for r in rows:
        size = f"{r['input_size']}x{r['input_size']}"
        paper = f"{r['paper_parameters']:,}" if r["paper_parameters"] else "-"
        field = "-"
        if rf and r["receptive_field_px"]:  # as large as the input: at least that
            at_least = ">= " if r["receptive_field_px"] >= r["input_size"] else ""
            field = f"{at_least}{r['receptive_field_px']} px"
        print(f"{r['name']:<16} {r['parameters']:>10,} {r['channels']:<9} {size:<9} {paper:>10}  "
              + (f"{field:<15}  " if rf else "") + r["description"])
    return 0


def _cmd_scene(args) -> int:
    import numpy as np

    from graspbench.analysis.render import depth_to_colour, overview, save_png, side_by_side
    from graspbench.trial.run import first_observation
    from graspbench.world.suite import load_suite

    suite = load_suite(args.suite)
    world, obs = first_observation(suite.scene, args.seed)
    img = side_by_side([obs.rgb, depth_to_colour(obs.depth), overview(world.model, world.data)],
                       labels=[f"{suite.name} seed {args.seed}: RGB", "depth", "overview"])
    if args.out:
        save_png(args.out, img)
        print(f"wrote {args.out}", file=sys.stderr)
    if args.json:
        print(json.dumps({"suite": suite.name, "seed": args.seed, "arm": suite.scene.arm,
                          "camera": suite.scene.camera, "layout_tries": world.layout_tries,
                          "objects": world.object_poses(),
                          "depth_range_m": [float(obs.depth[obs.depth > 0].min()), float(obs.depth.max())] if np.any(obs.depth > 0) else None},
                         indent=2))
    return 0


def _cmd_run(args) -> int:
    from graspbench.running.runner import Interrupted, run

    try:
        out = run(args.suite, args.policy, args.trials, seed=args.seed, workers=args.workers, out=args.out,
                  resume=args.resume, progress=not args.no_progress, trial_timeout_s=args.trial_timeout,
                  backend=args.backend, address=args.address, policy_server=args.policy_server,
                  server_batch=args.server_batch)
    except Interrupted as exc:
        print(f"graspbench run: {exc}", file=sys.stderr)
        return 130
    from graspbench.analysis.report import results_table
    from graspbench.running.store import load

    df = load(out)
    all_errors = bool(len(df)) and bool((df["failure"].astype(str) == "error").all())
    print(results_table(df, style="seed000", fmt="md"))
    _print_failures(df, "run")
    reran = _reran(out)
    if reran:
        print(f"graspbench run: {out} holds {len(reran)} trial(s) re-run alone after their worker died under "
              f"them (a crash, out of memory, a lost node); manifest.json names them (reran)", file=sys.stderr)
    if all_errors:
        detail = str(df["detail"].iloc[0])
        print(f"graspbench run: every one of the {len(df)} records in {out} is a harness error, none a result "
              f"(the first: {detail})", file=sys.stderr)
        return 1
    return 0


def _print_failures(df, command: str, file=None, lines: bool = True) -> None:
    """Each policy's failures with their most frequent detail (``file``, default stdout; not with
    ``lines=False``), and a one-line warning on stderr for each policy that never produced a
    usable grasp."""
    from graspbench.analysis.report import broken_policy_warnings, failure_summary

    if lines and (lines := failure_summary(df)):
        print("Failures by policy (most frequent detail):", file=file or sys.stdout)
        for line in lines:
            print(f"- {line}", file=file or sys.stdout)
    for w in broken_policy_warnings(df):
        print(f"graspbench {command}: warning: {w}", file=sys.stderr)


def _record_name(text: str, present: list[str], where) -> str:
    """The record name of a policy given as the records spell it (``fusion-004[refine=false]``)
    or as ``--policy`` does (``fusion-004:refine=false``); a UsageError naming what ``where``
    holds if neither is there."""
    if text in present:
        return text
    from graspbench.policies.registry import policy_label

    try:
        label = policy_label(text)
    except GraspbenchError:
        label = text
    if label not in present:
        also = f" (recorded as {label!r})" if label != text else ""
        raise UsageError(f"no policy {text!r}{also} in {where}; it holds: {', '.join(present)}")
    return label


def _reran(out) -> list:
    """The manifest's ``reran`` list of the run in ``out`` (empty where it has none)."""
    from graspbench.running.store import MANIFEST_FILE

    try:
        reran = json.loads((Path(out) / MANIFEST_FILE).read_text()).get("reran", [])
    except (OSError, ValueError, AttributeError):
        return []
    return reran if isinstance(reran, list) else []


def _cmd_reproduce(args) -> int:
    from graspbench.analysis.reproduce import reproduce
    from graspbench.running.runner import Interrupted

    try:
        res = reproduce(args.name, trials=args.trials, workers=args.workers, out=args.out, seed=args.seed,
                        fmt=args.format, resume=args.resume, progress=not args.no_progress, policies=args.policy)
    except Interrupted as exc:
        print(f"graspbench reproduce: {exc}", file=sys.stderr)
        return 130
    print(res.text, end="")
    if args.format == "csv":  # stdout stays one CSV table
        for note in res.notes:
            print(note, file=sys.stderr)
    print(f"wrote {res.path}", file=sys.stderr)
    return 0


def _cmd_table(args) -> int:
    from graspbench.analysis.report import category_table, detail_table, results_table, unpaired_note
    from graspbench.running.store import load

    df = load(args.dir)
    if args.suite:
        df = df[df["suite"] == args.suite]
    if args.policy:
        present = sorted(set(df["policy"].astype(str)))
        df = df[df["policy"].astype(str).isin([_record_name(p, present, args.dir) for p in args.policy])]
    if args.by_category:
        text = category_table(df, fmt=args.format)
    elif args.detail:
        text = detail_table(df, fmt=args.format)
    else:
        text = results_table(df, style=args.style, fmt=args.format)
    if args.detail and args.format == "md":
        from graspbench.analysis.report import failure_summary

        if lines := failure_summary(df):
            text += "\nFailures by policy (most frequent detail):\n\n" + "".join(f"- {line}\n" for line in lines)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + ("\n" if not text.endswith("\n") else ""))
    print(text)
    if args.detail:  # md: the failure lines are in the table's text already
        _print_failures(df, "table", file=sys.stderr, lines=args.format != "md")
    if note := unpaired_note(df):
        print(note, file=sys.stderr)
    if args.plot:
        from graspbench.analysis.report import plot_summary

        plot_summary(df, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.calibration:
        from graspbench.analysis.report import plot_calibration

        plot_calibration(df, args.calibration)
        print(f"wrote {args.calibration}", file=sys.stderr)
    return 0


def _cmd_report(args) -> int:
    from graspbench.analysis.html_report import build_report

    res = build_report(args.dirs, args.out, gallery=args.gallery, progress=not args.no_progress)
    gallery = (f", gallery {len(res.gallery)} trial(s), {res.reproduced} reproduced by their re-run"
               if args.gallery else "")
    print(f"wrote {res.index} and {res.markdown} ({len(res.figures)} figures{gallery}) in {res.seconds:.1f} s")
    return 0


def _cmd_compare(args) -> int:
    from graspbench.analysis.metrics import paired_comparison
    from graspbench.running.store import load

    df = load(args.dir)
    present = sorted(set(df["policy"].astype(str)))
    a, b = (_record_name(p, present, args.dir) for p in (args.policy_a, args.policy_b))
    if a == b:
        raise UsageError(f"compare two different policies (both are {a!r})")
    r = paired_comparison(df, a, b)
    print(f"{a}: {r['rate_a'] * 100:.1f}%  {b}: {r['rate_b'] * 100:.1f}%  on {r['n']} paired trials")
    print(f"only {a} succeeded: {r['b10']}   only {b} succeeded: {r['b01']}")
    print(f"exact McNemar p = {r['p_value']:.4g}")
    if r["error_pairs"]:
        print(f"left out {r['error_pairs']} trial(s) with a harness error on either side")
    return 0


def _frame_rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected frames per second > 0, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected frames per second > 0, got {text!r}")
    return value


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (640x480), got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"expected a width and a height of at least 16 px, got {text!r}")
    return w, h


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
    s.add_argument("--seed", type=_int_at_least(0), default=0, help="base seed of the run")
    s.add_argument("--trials", type=_int_at_least(1), default=4, help="rows: N trials of the run, from --first")
    s.add_argument("--first", type=_int_at_least(0), default=0, help="the first row's trial index (default 0)")
    s.add_argument("--size", type=_int_at_least(32), default=size, help=size_help)
    s.add_argument("--out", required=True, help="PNG file")


def _is_console_script() -> bool:
    """Whether this process is the ``graspbench`` command (not a caller of :func:`main`)."""
    return os.path.basename(sys.argv[0]) == "graspbench"


def _leave_if_pool_abandoned(code: int) -> None:
    """End the command now if it ended a labelling pool mid-scene (its shards are written and
    closed by then), since Python's own exit could wait forever on a torn worker message."""
    from graspbench.running.dataset_generate import pool_abandoned

    if pool_abandoned():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _cmd_dataset(args) -> int:
    from graspbench.learning.dataset import SPLITS, Dataset
    from graspbench.learning.dataset_formats import export_dataset, import_dataset, parse_split

    if args.dataset_command == "generate":
        from graspbench.running.dataset_generate import generate

        try:
            summary = generate(args.suite, args.scenes, args.out, seed=args.seed, workers=args.workers,
                               resume=args.resume, candidates_per_object=args.candidates_per_object,
                               split_objects=args.split_objects, progress=not args.no_progress, hand=args.hand)
        except KeyboardInterrupt:
            print(f"graspbench dataset: interrupted; the scenes labelled so far are in {args.out}, "
                  f"continue with --resume", file=sys.stderr)
            if __name__ == "__main__" or _is_console_script():
                _leave_if_pool_abandoned(130)
            return 130
        print(json.dumps(summary))
        return 0
    if args.dataset_command == "info":
        info = Dataset(args.dir).info()
        if args.json:
            print(json.dumps(info, indent=2))
            return 0
        print(f"{info['name']} ({info['path']}): {info['shards']} shard(s)")
        print(f"{'split':<6} {'objects':>8} {'scenes':>8} {'images':>8} {'positives':>10} {'negatives':>10}")
        for s in (*SPLITS, "total"):
            c = info["total"] if s == "total" else info["splits"][s]
            objects = sum(v["objects"] for v in info["splits"].values()) if s == "total" else c["objects"]
            print(f"{s:<6} {objects:>8} {c['scenes']:>8} {c['images']:>8} {c['positives']:>10} {c['negatives']:>10}")
        return 0
    if args.dataset_command == "angles":
        from graspbench.learning.label_angles import angle_agreement

        res = angle_agreement(args.dir, radius_px=args.radius, bins=args.bins, split=args.split)
        if args.json:
            print(json.dumps(res, indent=2))
            return 0
        print(f"labels within {res['radius_px']:g} px of a positive label's centre, by angle difference "
              f"({res['scenes']} scenes, {res['pairs']} pairs{', split ' + args.split if args.split else ''})")
        e = res["bin_edges_deg"]
        names = [f"{lo:.4g}-{hi:.4g}" for lo, hi in zip(e, e[1:])]
        w = max(12, max(len(n) for n in names) + 1)
        print(f"{'angle (deg)':<{w}} {'positive':>9} {'negative':>9} {'positive fraction':>18}")
        for n, a, b, f in zip(names, res["positive"], res["negative"], res["positive_fraction"]):
            print(f"{n:<{w}} {a:>9} {b:>9} {'-' if f is None else f'{f:.3f}':>18}")
        return 0
    if args.dataset_command == "replay":
        from graspbench.running.dataset_generate import replay_labels

        res = replay_labels(args.dir, n=args.n, seed=args.seed, outcome=1 if args.outcome == "positive" else 0,
                            progress=not args.no_progress)
        if args.json:
            print(json.dumps(res, indent=2))
            return 0
        fails = Counter(r["failure"] for r in res["records"] if not r["success"])
        print(f"{res['succeeded']} of {res['n']} {args.outcome} labels of {args.dir} succeed as full trials "
              f"({res['fraction']:.1%}); failures: {dict(fails) or 'none'}")
        return 0
    if args.dataset_command == "import":
        summary = import_dataset(args.format, args.src, args.dir, split=parse_split(args.split))
    else:
        if args.point_clouds and args.format != "cornell":
            raise UsageError("--point-clouds is for --format cornell (Jacquard has depth images only)")
        if args.size is not None and args.format != "jacquard":
            raise UsageError("--size is for --format jacquard")
        kw = {"point_clouds": True} if args.point_clouds else {"size": args.size} if args.size else {}
        summary = export_dataset(args.format, args.dir, args.dst, **kw)
    print(json.dumps(summary))
    return 0


def _cmd_train(args) -> int:
    from graspbench.learning.training import train

    try:
        summary = train(args.net, args.data, args.out, args.epochs, batch_size=args.batch_size, lr=args.lr,
                        device=args.device, resume=args.resume, seed=args.seed, progress=not args.no_progress,
                        max_steps=args.max_steps, input_size=args.input_size, init=args.init,
                        map_loss=args.map_loss)
    except KeyboardInterrupt:
        print(f"graspbench train: interrupted; {args.out} holds the last completed epoch, continue with --resume",
              file=sys.stderr)
        return 130
    last = summary["history"][-1] if summary["history"] else {}
    print(json.dumps({k: v for k, v in summary.items() if k != "history"} | {"last_epoch": last}))
    return 0


def _cmd_evaluate_offline(args) -> int:
    from graspbench.analysis.offline import evaluate_offline

    source, cascade = args.ckpt, {}
    if args.policy is not None:
        from graspbench.policies.learned import CascadedAnglePolicy, GraspNetPolicy
        from graspbench.policies.registry import LEARNED, parse_policy, policy_class

        spec = parse_policy(args.policy)
        cls = policy_class(spec)
        if issubclass(cls, CascadedAnglePolicy):
            from graspbench.learning.weights import TRAINED_DIR

            extra = sorted(set(spec.kwargs) - {"detector", "angle_net", "refine", "device"})
            if extra or not isinstance(spec.kwargs.get("refine", True), bool):
                raise UsageError(f"--policy {spec.name}: the offline metric takes the options detector, angle_net "
                                 f"and refine (true or false), not {', '.join(extra) or 'refine=' + str(spec.kwargs['refine'])}")
            source = spec.kwargs.get("detector") or str(TRAINED_DIR / "cascade-detector.pt")
            if spec.kwargs.get("refine", True) is False:
                cascade = {"coarse_angles": True}
            else:
                cascade = {"angle_net": spec.kwargs.get("angle_net") or str(TRAINED_DIR / "angle-net.pt")}
        elif not issubclass(cls, GraspNetPolicy):
            raise UsageError(f"--policy {spec.name!r} is not a grasp-map network policy; the offline metric "
                             f"runs the learned policies ({', '.join(LEARNED)}) "
                             f"and subclasses of GraspNetPolicy")
        from graspbench.learning.weights import TRAINED_DIR

        if not cascade:
            extra = sorted(set(spec.kwargs) - {"weights", "device"})
            if extra:
                raise UsageError(f"--policy {spec.name}: the offline metric scores the network's own top-1 grasp and "
                                 f"takes the options weights and device, not {', '.join(extra)}")
            source = spec.kwargs.get("weights") or str(TRAINED_DIR / cls.weights_file)
            from graspbench.learning.weights import load_weights

            net = load_weights(source)["net"]
            if net not in cls.nets:
                raise UsageError(f"--policy {spec.name}: {source} holds {net!r} weights; {spec.name} runs {', '.join(cls.nets)}")
    res = evaluate_offline(source, args.data, split=args.split, device=args.device, **cascade)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    what = res["net"] if res["angles"] == "network" else f"{res['net']} ({res['angles']} angles)"
    print(f"{what} on {res['split']} ({res['images']} images): accuracy {res['accuracy']:.3f} "
          f"(top-1, IoU > {res['iou_threshold']}, angle {res['angle_threshold_deg']:.0f} deg)")
    if res.get("angle_magnitude") is not None:
        print(f"angle heads inside the labels: |(cos, sin)| {res['angle_magnitude']:.3f} (target 1), "
              f"angle error {res['angle_error_deg']:.1f} deg (chance 45)"
              + (f", {res['angle_error_nearest_deg']:.1f} deg to the nearest label"
                 if res.get("angle_error_nearest_deg") is not None else ""))
    sw = res["sweep"]
    print("angle \\ IoU " + " ".join(f"{t:>6.2f}" for t in sw["iou_thresholds"]))
    for a, row in zip(sw["angle_thresholds_deg"], sw["accuracy"]):
        print(f"{a:>9.0f}   " + " ".join(f"{x:>6.3f}" for x in row))
    return 0


def _cmd_export_weights(args) -> int:
    from graspbench.learning.weights import export_weights

    meta = export_weights(args.ckpt, args.out, pick=args.pick,
                          dtype="float16" if args.half else "int8" if args.int8 else "float32")
    acc = (meta["val"] or {}).get("accuracy")
    print(f"{args.out}: {meta['net']}, epoch {meta['epoch']} of {meta['trained']['epochs']} ({meta['pick']}), "
          f"validation accuracy {'n/a' if acc is None else f'{acc:.3f}'}, dataset {meta['trained']['dataset']['name']} "
          f"{meta['trained']['dataset']['hash'][:12]}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from graspbench.objects.library import DEFAULT_DENSITY_KG_M3

    p = _Parser(prog="graspbench", description="Physical grasp trials in MuJoCo.")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("objects", help="list the object library")
    s.add_argument("--json", action="store_true")
    s.add_argument("--set", default="builtin", help="'builtin', 'ycb' (75 YCB objects), 'procedural:N:SEED' (N seeded random objects) or a folder of OBJ/STL/PLY/GLB meshes")
    s.add_argument("--scale", type=float, default=1.0, help="metres per mesh unit of a folder (0.001 for mm)")
    s.add_argument("--density", type=float, default=DEFAULT_DENSITY_KG_M3, help="kg/m^3 for the masses of a folder's meshes")
    s.add_argument("--strict", action="store_true",
                   help="a folder's mesh file that cannot be an object is an error "
                        "(default: left out, with one warning)")
    s.set_defaults(func=_cmd_objects)

    s = sub.add_parser("suites", help="list the suite files in scenes/")
    s.set_defaults(func=_cmd_suites)

    s = sub.add_parser("policies", help="list the known policies (built-ins and installed plugins)")
    s.add_argument("--markdown", action="store_true",
                   help="the built-ins as docs/policies.md's Markdown table (what each reads, what it is, its options)")
    s.add_argument("--learned", action="store_true",
                   help="the learned built-ins' names on one line (the Makefile's gates run them)")
    s.set_defaults(func=_cmd_policies)

    s = sub.add_parser("nets", help="list the grasp networks (needs graspbench[learned])")
    s.add_argument("--json", action="store_true")
    s.add_argument("--receptive-field", action="store_true",
                   help="also the input square (px) one output pixel sees, measured by a backward pass")
    s.set_defaults(func=_cmd_nets)

    s = sub.add_parser("scene", help="build a scene and render its observation")
    s.add_argument("--suite", required=True)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", help="PNG: RGB | depth | overview")
    s.add_argument("--json", action="store_true", help="print the objects and their settled poses")
    s.set_defaults(func=_cmd_scene)

    s = sub.add_parser("run", help="run paired trials of one or more policies")
    s.add_argument("--suite", required=True, metavar="SUITE",
                   help="a suite of `graspbench suites` (scenes/SUITE.toml) or a path to a suite file")
    s.add_argument("--policy", action="append", required=True, metavar="NAME[:key=value,...]",
                   help="a name of `graspbench policies`, or path/to/file.py:Class, optionally with constructor "
                        "options (ggcnn:weights=a.pt,device=cuda:0; values int/float/bool/str); repeat for a "
                        "head-to-head")
    s.add_argument("--trials", type=_int_at_least(1), default=20, metavar="N",
                   help="trials per policy, the same N scenes for every policy (default 20)")
    s.add_argument("--seed", type=_int_at_least(0), default=0, metavar="S",
                   help="base seed of the run: trial k's scene comes from (S, k) (default 0)")
    s.add_argument("--workers", type=_int_at_least(1), default=None,
                   help="worker processes (default: CPU cores; 1 = one worker, trials in series; with "
                        "--backend ray --address: the cluster's CPUs)")
    s.add_argument("--trial-timeout", type=_seconds, default=None, metavar="SECONDS",
                   help="wall-clock limit of one trial and of loading a policy; a trial past it is recorded as "
                        "`timeout` (default: the suite's trial_timeout_s, else 300)")
    s.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="where trials run: local worker processes, or Ray actors (pip install 'graspbench[ray]')")
    s.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="with --backend ray: a running Ray cluster to join (`ray start --head` prints it; 'auto' finds "
                        "one on this machine); default: a Ray instance of its own with --workers CPUs")
    s.add_argument("--policy-server", action="store_true",
                   help="run the learned policies in one server process that batches the workers' predictions "
                        "(the records are the same); with --backend ray in a Ray actor, on a GPU node when the "
                        "cluster has one (give the policy device=cuda)")
    s.add_argument("--server-batch", type=_int_at_least(1), default=None, metavar="N",
                   help="with --policy-server: images per batch at most (default: --workers)")
    s.add_argument("--out", default="runs/latest", metavar="DIR",
                   help="run folder for trials.jsonl and manifest.json (default runs/latest)")
    s.add_argument("--resume", action="store_true",
                   help="complete an interrupted run in --out (it says what it adds if the policies or the trial "
                        "count changed)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=_cmd_run)

    s = sub.add_parser("table", help="print a results table from a run folder")
    s.add_argument("dir")
    s.add_argument("--style", default="seed000", choices=["seed000"])
    s.add_argument("--format", default="md", choices=["md", "csv", "latex"])
    s.add_argument("--detail", action="store_true",
                   help="CI, median cycle, Final Score terms, failure counts and their most frequent details")
    s.add_argument("--by-category", action="store_true", help="success per object category")
    s.add_argument("--suite", help="only rows of this suite")
    s.add_argument("--policy", action="append", default=None, metavar="NAME",
                   help="only this policy, as recorded (ggcnn[weights=a.pt]) or as --policy spells it "
                        "(ggcnn:weights=a.pt); repeat for several")
    s.add_argument("--out", help="also write the table to this file")
    s.add_argument("--plot", help="also write a summary plot (PNG)")
    s.add_argument("--calibration", help="also write a reliability diagram of confidence vs success (PNG)")
    s.set_defaults(func=_cmd_table)

    s = sub.add_parser("report", help="a static HTML page (and Markdown) of run folders: tables, figures, gallery")
    s.add_argument("dirs", nargs="+", metavar="RUN_DIR", help="run folders (graspbench run --out)")
    s.add_argument("--out", required=True, help="folder for index.html, report.md and the figures")
    s.add_argument("--gallery", type=_int_at_least(0), default=2, metavar="N",
                   help="re-render up to N failed trials per policy and run (default 2; 0: no gallery)")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_report)

    s = sub.add_parser("reproduce", help="rerun a seed paper's table and print it beside the published figures")
    s.add_argument("name", metavar="NAME", help="seed000-table4, seed000-table5, seed001-table6, seed003-table3 or seed004-fig5")
    s.add_argument("--trials", type=_int_at_least(1), default=None,
                   help="trials per policy and condition (default: the paper's count, see the table's notes)")
    s.add_argument("--workers", type=_int_at_least(1), default=None, help="worker processes (default: CPU cores)")
    s.add_argument("--out", default=None, help="run folders and the table file (default: runs/reproduce/NAME)")
    s.add_argument("--seed", type=_int_at_least(0), default=0)
    s.add_argument("--format", default="md", choices=["md", "csv", "latex"])
    s.add_argument("--resume", action="store_true", help="complete an interrupted reproduce run in --out")
    s.add_argument("--policy", action="append", default=None, metavar="NAME",
                   help="run only this one of the table's graspbench policies (repeat for several)")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_reproduce)

    s = sub.add_parser("compare", help="exact McNemar test of two policies on the same trials")
    s.add_argument("dir")
    s.add_argument("policy_a", help="a policy as recorded (fusion-004[refine=false]) or as --policy spells it "
                                    "(fusion-004:refine=false)")
    s.add_argument("policy_b")
    s.set_defaults(func=_cmd_compare)

    s = sub.add_parser("render-trial", help="keyframes (PNG) and a video (MP4) of one trial")
    s.add_argument("--suite", required=True)
    s.add_argument("--policy", required=True)
    s.add_argument("--seed", type=int, default=0, help="base seed of the run")
    s.add_argument("--index", type=int, default=0, help="trial index within the run")
    s.add_argument("--out", help="folder for the PNGs")
    s.add_argument("--video", metavar="FILE.mp4", help="also film the trial's simulation (MP4, mp4v codec)")
    s.add_argument("--fps", type=_frame_rate, default=25.0, help="video frames per simulated second (default 25)")
    s.add_argument("--video-size", type=_size, default=(640, 480), metavar="WIDTHxHEIGHT",
                   help="video frame size in pixels (default 640x480)")
    s.set_defaults(func=_cmd_render_trial)

    s = sub.add_parser("render-grasps", help="a PNG sheet of the grasps policies execute on the same trials")
    _sheet_arguments(s, "repeat for each column", 220, "tile height (px)")
    s.set_defaults(func=_cmd_render_grasps)

    s = sub.add_parser("render-maps", help="a PNG sheet of grasp-map networks' inputs, peaks and quality maps")
    _sheet_arguments(s, "a grasp-map network policy; repeat for more", 240, "tile side (px)")
    s.set_defaults(func=_cmd_render_maps)

    s = sub.add_parser("dataset", help="grasp datasets: generate, info, import/export of Cornell and Jacquard folders")
    dsub = s.add_subparsers(dest="dataset_command", required=True)
    d = dsub.add_parser("generate", help="label grasp candidates of seeded scenes by simulated grasps")
    d.add_argument("--suite", required=True)
    d.add_argument("--scenes", type=_int_at_least(1), required=True)
    d.add_argument("--out", required=True)
    d.add_argument("--seed", type=_int_at_least(0), default=0, help="base seed (scene k: runner.trial_seed(seed, k))")
    d.add_argument("--workers", type=_int_at_least(1), default=1, help="worker processes, one scene each")
    d.add_argument("--resume", action="store_true", help="complete a dataset generated into --out")
    d.add_argument("--candidates-per-object", type=_int_at_least(1), default=None, metavar="K")
    d.add_argument("--split-objects", default=None, metavar="test=A,B;val=C",
                   help="objects held out (the rest train; default: a fixed choice per category)")
    d.add_argument("--hand", choices=["arm", "free"], default="arm",
                   help="what executes the candidates: the suite's arm from home (default, as a trial) or a "
                        "free-floating hand on a gantry, started at the pre-grasp (faster)")
    d.add_argument("--no-progress", action="store_true")
    d = dsub.add_parser("replay", help="label precision: re-run a random sample of labels as full arm trials")
    d.add_argument("dir")
    d.add_argument("--n", type=_int_at_least(1), default=200, help="labels to re-run (default 200)")
    d.add_argument("--outcome", choices=["positive", "negative"], default="positive")
    d.add_argument("--seed", type=_int_at_least(0), default=0, help="seed of the sample")
    d.add_argument("--json", action="store_true")
    d.add_argument("--no-progress", action="store_true")
    d = dsub.add_parser("angles", help="how much the labels say about the angle: labels near each positive, "
                                       "by angle difference")
    d.add_argument("dir")
    d.add_argument("--radius", type=float, default=8.0, metavar="PX", help="centre distance (default 8 px)")
    d.add_argument("--bins", type=_int_at_least(1), default=9, help="bins over 0-90 deg (default 9)")
    d.add_argument("--split", choices=["train", "val", "test"], default=None, help="one split only")
    d.add_argument("--json", action="store_true")
    d = dsub.add_parser("info", help="scene, image, positive and negative counts per split")
    d.add_argument("dir")
    d.add_argument("--json", action="store_true")
    d = dsub.add_parser("import", help="a Cornell or Jacquard folder into a new dataset folder")
    d.add_argument("--format", required=True, choices=["cornell", "jacquard"])
    d.add_argument("--split", default="0.8,0.1,0.1", help="object-wise train,val,test fractions")
    d.add_argument("src")
    d.add_argument("dir")
    d = dsub.add_parser("export", help="a dataset folder as a Cornell or Jacquard folder")
    d.add_argument("--format", required=True, choices=["cornell", "jacquard"])
    d.add_argument("--point-clouds", action="store_true", help="Cornell: also write pcdNNNN.txt point clouds")
    d.add_argument("--size", type=_int_at_least(1), default=None, metavar="PX",
                   help="Jacquard: scale and pad every image to PX x PX (Jacquard's is 1024)")
    d.add_argument("dir")
    d.add_argument("dst")
    s.set_defaults(func=_cmd_dataset)

    s = sub.add_parser("train", help="train a grasp network on a dataset folder (needs graspbench[learned])")
    s.add_argument("--net", required=True, help="a name of `graspbench nets`")
    s.add_argument("--data", required=True, action="append",
                   help="a dataset folder (graspbench dataset generate/import); repeat to train on several")
    s.add_argument("--out", required=True, help="checkpoint file, rewritten after every epoch")
    s.add_argument("--epochs", type=_int_at_least(1), default=50, help="epochs in all (a resumed run counts its own)")
    s.add_argument("--batch-size", type=_int_at_least(1), default=8)
    s.add_argument("--lr", type=float, default=1e-3)
    s.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    s.add_argument("--resume", action="store_true", help="continue from --out (same net and dataset)")
    s.add_argument("--seed", type=_int_at_least(0), default=0)
    s.add_argument("--max-steps", type=_int_at_least(1), default=None, help="batches per epoch at most")
    s.add_argument("--input-size", type=_int_at_least(1), default=None, metavar="PX",
                   help="network input side (default: the network's design size)")
    s.add_argument("--init", default=None, metavar="WEIGHTS",
                   help="start from this weights file or checkpoint of the same net (fine-tuning)")
    s.add_argument("--map-loss", choices=["full", "region", "nearest", "nearest-region"], default="full",
                   help="fit the angle and width maps on every pixel (full, the reference's), on the grasp "
                        "region only (region), or on every pixel against the label nearest the prediction "
                        "inside the region (nearest), or those targets on the region only "
                        "(nearest-region); four-map networks")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_train)

    s = sub.add_parser("evaluate-offline", help="rectangle metric and threshold sweeps of a network on a split")
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument("--ckpt", help="a checkpoint of graspbench train or a weights file of export-weights")
    g.add_argument("--policy", help="a learned policy (ggcnn, ggcnn2, grconvnet[:weights=FILE]): its weights")
    s.add_argument("--data", required=True)
    s.add_argument("--split", default="test", choices=["train", "val", "test"])
    s.add_argument("--device", default="cpu")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_cmd_evaluate_offline)

    s = sub.add_parser("export-weights", help="the weights file a learned policy loads, from a training checkpoint")
    s.add_argument("--ckpt", required=True, help="a checkpoint written by graspbench train")
    s.add_argument("--out", required=True, help="weights file to write (graspbench/trained/NET.pt are the shipped ones)")
    s.add_argument("--pick", default="best", choices=["best", "last"],
                   help="the epoch of highest validation accuracy (default) or the last")
    size = s.add_mutually_exclusive_group()
    size.add_argument("--half", action="store_true",
                      help="store the weights as float16 (half the file; the policy computes in float32 on them)")
    size.add_argument("--int8", action="store_true",
                      help="store convolution and linear weights as int8 with a float32 scale per channel "
                           "(about a quarter of the file; the policy computes in float32 on them)")
    s.set_defaults(func=_cmd_export_weights)
    return p


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings as the command line shows them: one line, no echo of the source line."""
    return f"graspbench: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _one_line_warning
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # -h, or a bad argument already reported in one line
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    installed, previous = _stop_on_sigterm()
    try:
        return int(args.func(args) or 0)
    except GraspbenchError as exc:  # bad input or an unusable run: one clear line, no traceback
        print(f"graspbench {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"graspbench {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if installed:  # put back what was there (None: a handler set outside Python; the default then)
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _stop_on_sigterm():
    """Make SIGTERM (``kill PID``, a batch system's stop) stop a command exactly as Ctrl-C does:
    what is whole is kept, the command says how to continue, exit 130. Returns (installed, the
    handler it replaced); nothing is installed off the main thread, where signals cannot be handled."""
    if threading.current_thread() is not threading.main_thread():
        return False, None
    return True, signal.signal(signal.SIGTERM, _interrupt)

