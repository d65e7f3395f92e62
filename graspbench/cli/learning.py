"""``graspbench dataset``, ``train``, ``evaluate-offline``, ``export-weights``, ``import-weights``,
``weights``, ``curves``: datasets, training and weights."""

from __future__ import annotations

import json
import os
import sys
from collections import Counter

from graspbench.cli.common import UsageError, int_at_least, writable


def _is_console_script() -> bool:
    """Whether this process is the ``graspbench`` command or ``python -m graspbench.cli`` (not a
    caller of :func:`graspbench.cli.main`)."""
    argv0 = sys.argv[0] if sys.argv else ""
    return os.path.basename(argv0) == "graspbench" or argv0.endswith(os.path.join("graspbench", "cli", "__main__.py"))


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
                               split_objects=args.split_objects, progress=not args.no_progress, hand=args.hand,
                               view=args.view, camera_pose=args.camera_pose)
        except KeyboardInterrupt:
            print(f"graspbench dataset: interrupted; the scenes labelled so far are in {args.out}, "
                  f"continue with --resume", file=sys.stderr)
            if _is_console_script():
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
                        map_loss=args.map_loss, frame=args.frame, precision=args.precision,
                        channels_last=args.channels_last, loader_workers=args.loader_workers,
                        optimizer=args.optimizer)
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
                          dtype="float16" if args.half else "int8" if args.int8 else "float32", view=args.view)
    acc = (meta["val"] or {}).get("accuracy")
    print(f"{args.out}: {meta['net']}, epoch {meta['epoch']} of {meta['trained']['epochs']} ({meta['pick']}), "
          f"validation accuracy {'n/a' if acc is None else f'{acc:.3f}'}, dataset {meta['trained']['dataset']['name']} "
          f"{meta['trained']['dataset']['hash'][:12]}")
    return 0


def _cmd_curves(args) -> int:
    from graspbench.analysis.learning_curves import curve_rows, curves_markdown, plot_curves

    labels = list(args.label or [])
    if len(labels) > len(args.files):
        raise UsageError(f"{len(labels)} --label for {len(args.files)} file(s)")
    if args.plot:
        writable(args.plot, "--plot")
    curves = [curve_rows(f, labels[i] if i < len(labels) else None) for i, f in enumerate(args.files)]
    print(curves_markdown(curves))
    if args.plot:
        print(f"wrote {plot_curves(curves, args.plot, title=args.title or '')}", file=sys.stderr)
    return 0


def _cmd_weights(args) -> int:
    import shlex
    import subprocess

    from graspbench.policies.learned_table import LEARNED_POLICIES, RecipeError, weights_steps

    known = [r.name for r in LEARNED_POLICIES]
    for p in args.policy or ():
        if p not in known:
            raise UsageError(f"--policy {p!r} is not a learned policy; known: {', '.join(known)}")
    epochs = {}
    for item in args.epochs:
        name, _, n = item.partition("=")
        try:
            epochs[name] = int(n)
        except ValueError:
            raise UsageError(f"--epochs {item!r}: expected NAME=N, e.g. ggcnn=2") from None
    try:
        steps = weights_steps(args.policy, epochs, args.published)
    except RecipeError as exc:
        raise UsageError(str(exc)) from None
    for k, step in enumerate(steps, 1):
        print(f"[{k}/{len(steps)}] graspbench {step}", flush=True)
        if args.dry_run:
            continue
        done = subprocess.run([sys.executable, "-m", "graspbench.cli", *shlex.split(step)])
        if done.returncode:
            print(f"graspbench weights: step {k} failed (exit {done.returncode}); run the same command again "
                  f"to continue (every step resumes)", file=sys.stderr)
            return done.returncode
    return 0


def _cmd_import_weights(args) -> int:
    from graspbench.learning.import_weights import import_weights

    meta = import_weights(args.file, args.net, args.out, licence=args.licence)
    m, pv = meta["maps"], meta["provenance"]
    print(f"{args.out}: {meta['net']} ({pv['parameters']:,} parameters) from {pv['source']} "
          f"(sha256 {pv['sha256'][:12]}); frame {meta['frame']['kind']} {meta['input_spec']['size']} px, "
          f"angle {m['angle']}, width scale {m['width_scale_px']:g} px")
    return 0


def add_parsers(sub) -> None:
    """Add this module's commands to the ``graspbench`` subparsers ``sub``."""
    s = sub.add_parser("dataset", help="grasp datasets: generate, info, import/export of Cornell and Jacquard folders")
    dsub = s.add_subparsers(dest="dataset_command", required=True)
    d = dsub.add_parser("generate", help="label grasp candidates of seeded scenes by simulated grasps")
    d.add_argument("--suite", required=True)
    d.add_argument("--scenes", type=int_at_least(1), required=True)
    d.add_argument("--out", required=True)
    d.add_argument("--seed", type=int_at_least(0), default=0, help="base seed (scene k: runner.trial_seed(seed, k))")
    d.add_argument("--workers", type=int_at_least(1), default=1, help="worker processes, one scene each")
    d.add_argument("--resume", action="store_true", help="complete a dataset generated into --out")
    d.add_argument("--candidates-per-object", type=int_at_least(1), default=None, metavar="K")
    d.add_argument("--split-objects", default=None, metavar="test=A,B;val=C",
                   help="objects held out (the rest train; default: a fixed choice per category)")
    d.add_argument("--hand", choices=["arm", "free"], default="arm",
                   help="what executes the candidates: the suite's arm from home (default, as a trial) or a "
                        "free-floating hand on a gantry, started at the pre-grasp (faster)")
    d.add_argument("--view", choices=["camera", "topdown"], default="camera",
                   help="the images stored: the camera's own (default) or re-projected into the top-down "
                        "training view, as a view=topdown policy sees them")
    d.add_argument("--camera-pose", choices=["suite", "random"], default="suite",
                   help="the suite's camera (default) or a fixed camera of the same model at a random "
                        "height (0.45-0.75 m) and tilt (3-35 deg) per scene, seeded by the scene")
    d.add_argument("--no-progress", action="store_true")
    d = dsub.add_parser("replay", help="label precision: re-run a random sample of labels as full arm trials")
    d.add_argument("dir")
    d.add_argument("--n", type=int_at_least(1), default=200, help="labels to re-run (default 200)")
    d.add_argument("--outcome", choices=["positive", "negative"], default="positive")
    d.add_argument("--seed", type=int_at_least(0), default=0, help="seed of the sample")
    d.add_argument("--json", action="store_true")
    d.add_argument("--no-progress", action="store_true")
    d = dsub.add_parser("angles", help="how much the labels say about the angle: labels near each positive, "
                                       "by angle difference")
    d.add_argument("dir")
    d.add_argument("--radius", type=float, default=8.0, metavar="PX", help="centre distance (default 8 px)")
    d.add_argument("--bins", type=int_at_least(1), default=9, help="bins over 0-90 deg (default 9)")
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
    d.add_argument("--size", type=int_at_least(1), default=None, metavar="PX",
                   help="Jacquard: scale and pad every image to PX x PX (Jacquard's is 1024)")
    d.add_argument("dir")
    d.add_argument("dst")
    s.set_defaults(func=_cmd_dataset)


    s = sub.add_parser("train", help="train a grasp network on a dataset folder (needs graspbench[learned])")
    s.add_argument("--net", required=True, help="a name of `graspbench nets`")
    s.add_argument("--data", required=True, action="append",
                   help="a dataset folder (graspbench dataset generate/import); repeat to train on several")
    s.add_argument("--out", required=True, help="checkpoint file, rewritten after every epoch")
    s.add_argument("--epochs", type=int_at_least(1), default=50, help="epochs in all (a resumed run counts its own)")
    s.add_argument("--batch-size", type=int_at_least(1), default=8)
    s.add_argument("--lr", type=float, default=1e-3)
    s.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    s.add_argument("--resume", action="store_true", help="continue from --out (same net and dataset)")
    s.add_argument("--seed", type=int_at_least(0), default=0)
    s.add_argument("--max-steps", type=int_at_least(1), default=None, help="batches per epoch at most")
    s.add_argument("--input-size", type=int_at_least(1), default=None, metavar="PX",
                   help="network input side (default: the network's design size)")
    s.add_argument("--init", default=None, metavar="WEIGHTS",
                   help="start from this weights file or checkpoint of the same net (fine-tuning)")
    s.add_argument("--map-loss", choices=["full", "region", "nearest", "nearest-region", "agree", "bins"],
                   default="full",
                   help="fit the angle and width maps on every pixel (full, the reference's), on the grasp "
                        "region only (region), or on every pixel against the label nearest the prediction "
                        "inside the region (nearest), or those targets on the region only "
                        "(nearest-region), or on every pixel with the angle left out where the labels covering "
                        "a pixel disagree on it (agree), or with the grasp region's angle an 18-bin cross-entropy "
                        "in which any label covering the pixel is right (bins); four-map networks")
    s.add_argument("--frame", choices=["square", "native"], default="square",
                   help="the network frame: the largest centred square resized to the input (square, default) or "
                        "a centred crop of the input's side at the images' resolution (native)")
    s.add_argument("--precision", choices=["float32", "bfloat16"], default="float32",
                   help="float32, or a bfloat16 autocast of the forward pass with float32 weights (fast on CPUs "
                        "with AVX512-BF16 or AMX)")
    s.add_argument("--optimizer", choices=["adam", "adamw"], default="adam",
                   help="Adam (default; the network's own weight decay) or AdamW (decoupled weight decay 0.01, "
                        "PyTorch's default)")
    s.add_argument("--channels-last", action="store_true",
                   help="the network and its batches in the channels-last memory format (faster on the CPU)")
    s.add_argument("--loader-workers", type=int_at_least(0), default=0, metavar="N",
                   help="processes that make the batches while the network trains (default 0: inline; "
                        "the weights do not depend on it)")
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
    s.add_argument("--view", choices=["topdown", "camera"], default=None,
                   help="the view the weights expect: topdown (trained on the wrist camera's top-down view: other "
                        "cameras are re-projected into it) or camera (the camera's own image); default: none recorded, "
                        "which the policies run as camera")
    size.add_argument("--half", action="store_true",
                      help="store the weights as float16 (half the file; the policy computes in float32 on them)")
    size.add_argument("--int8", action="store_true",
                      help="store convolution and linear weights as int8 with a float32 scale per channel "
                           "(about a quarter of the file; the policy computes in float32 on them)")
    s.set_defaults(func=_cmd_export_weights)

    s = sub.add_parser("curves", help="learning curves of checkpoints or weights files: a table, and a PNG with --plot")
    s.add_argument("files", nargs="+", metavar="FILE", help="training checkpoints or weights files")
    s.add_argument("--label", action="append", default=None, metavar="NAME",
                   help="a name for each file, in order (repeat; default the file's stem)")
    s.add_argument("--plot", default=None, metavar="PNG", help="draw the loss, validation accuracy and angle error here")
    s.add_argument("--title", default=None, help="a title above the picture's three panels")
    s.set_defaults(func=_cmd_curves)

    from graspbench.learning.import_weights import PUBLISHED

    s = sub.add_parser("import-weights", help="a graspbench weights file from a network's authors' published weights")
    s.add_argument("file", help="the published file: a state dict or a whole-model pickle, legacy or zip torch format")
    s.add_argument("--net", required=True, choices=list(PUBLISHED), help="the network the file holds")
    s.add_argument("--out", required=True, help="weights file to write; then run NET:weights=OUT")
    s.add_argument("--licence", default=None, metavar="FILE", help="the weights' licence file, copied beside OUT")
    s.set_defaults(func=_cmd_import_weights)

    s = sub.add_parser("weights", help="make the learned policies' weights: the datasets, then each policy's "
                                       "training or import (make weights; resumable)")
    s.add_argument("--policy", action="append", default=None, metavar="NAME",
                   help="only this learned policy's weights (repeat; default: every one)")
    s.add_argument("--epochs", action="append", default=[], metavar="NAME=N",
                   help="override an epoch count of the recipes (repeat), e.g. ggcnn=2")
    s.add_argument("--published", default="../shared/published-weights", metavar="DIR",
                   help="the folder of the networks' authors' published weights (default ../shared/published-weights)")
    s.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    s.set_defaults(func=_cmd_weights)

