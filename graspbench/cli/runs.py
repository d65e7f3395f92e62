"""``graspbench run``, ``table``, ``report``, ``reproduce``, ``compare``: running trials and reading their records."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from graspbench.cli.common import (UsageError, int_at_least, print_failures, writable,
                                   record_name, seconds)


def _cmd_run(args) -> int:
    from graspbench.running.runner import Interrupted, run

    try:
        out = run(args.suite, args.policy, args.trials, seed=args.seed, workers=args.workers, out=args.out,
                  resume=args.resume, progress=not args.no_progress, trial_timeout_s=args.trial_timeout,
                  backend=args.backend, address=args.address, policy_server=args.policy_server,
                  server_batch=args.server_batch, isolation=args.isolation)
    except Interrupted as exc:
        print(f"graspbench run: {exc}", file=sys.stderr)
        return 130
    from graspbench.analysis.report import results_table
    from graspbench.running.store import load

    df = load(out)
    all_errors = bool(len(df)) and bool((df["failure"].astype(str) == "error").all())
    print(results_table(df, style="duan2025", fmt="md"))
    print_failures(df, "run")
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

    df = load(args.dir)  # a sealed folder's seal checked: one line naming the file and the line where it fails
    from graspbench.running.store import incomplete, read_manifest, sealed

    short = incomplete(df, read_manifest(args.dir))  # of the whole run, before any filter
    if not sealed(args.dir):
        print(f"graspbench table: note: {args.dir} is unsealed (written before graspbench sealed its records): "
              f"nothing shows whether its records were changed since", file=sys.stderr)
    if args.suite:
        suites = sorted(set(df["suite"].astype(str)))
        if args.suite not in suites:
            raise UsageError(f"--suite {args.suite!r}: no records of it in {args.dir} (its suites: "
                             f"{', '.join(suites) or 'none'})")
        df = df[df["suite"] == args.suite]
    if args.policy:
        present = sorted(set(df["policy"].astype(str)))
        df = df[df["policy"].astype(str).isin([record_name(p, present, args.dir) for p in args.policy])]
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
    shown = set(df["policy"].astype(str))
    if short := {p: kn for p, kn in short.items() if p in shown}:
        text += ("\nIncomplete run: " + "; ".join(f"{p} {k} of {n} trials" for p, (k, n) in short.items())
                 + f" (graspbench run ... --out {args.dir} --resume completes it).\n")
    if args.out:
        _write_text(args.out, text + ("\n" if not text.endswith("\n") else ""), "--out")
    print(text)
    if args.detail:  # md: the failure lines are in the table's text already
        print_failures(df, "table", file=sys.stderr, with_lines=args.format != "md")
    if note := unpaired_note(df):
        print(note, file=sys.stderr)
    if args.plot:
        from graspbench.analysis.report import plot_summary

        writable(args.plot, "--plot")
        plot_summary(df, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.calibration:
        from graspbench.analysis.report import plot_calibration

        writable(args.calibration, "--calibration")
        plot_calibration(df, args.calibration)
        print(f"wrote {args.calibration}", file=sys.stderr)
    return 0


def _write_text(path: str, text: str, option: str) -> None:
    writable(path, option)
    try:
        Path(path).write_text(text)
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write it ({exc.strerror or exc})") from None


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
    a, b = (record_name(p, present, args.dir) for p in (args.policy_a, args.policy_b))
    if a == b:
        raise UsageError(f"compare two different policies (both are {a!r})")
    r = paired_comparison(df, a, b)
    print(f"{a}: {r['rate_a'] * 100:.1f}%  {b}: {r['rate_b'] * 100:.1f}%  on {r['n']} paired trials")
    print(f"only {a} succeeded: {r['b10']}   only {b} succeeded: {r['b01']}")
    print(f"exact McNemar p = {r['p_value']:.4g}")
    if r["error_pairs"]:
        print(f"left out {r['error_pairs']} trial(s) with a harness error on either side")
    return 0


def add_parsers(sub) -> None:
    """Add this module's commands to the ``graspbench`` subparsers ``sub``."""
    s = sub.add_parser("run", help="run paired trials of one or more policies")
    s.add_argument("--suite", required=True, metavar="SUITE",
                   help="a suite of `graspbench suites` (scenes/SUITE.toml) or a path to a suite file")
    s.add_argument("--policy", action="append", required=True, metavar="NAME[:key=value,...]",
                   help="a name of `graspbench policies`, or path/to/file.py:Class, optionally with constructor "
                        "options (ggcnn:weights=a.pt,device=cuda:0; values int/float/bool/str); repeat for a "
                        "head-to-head")
    s.add_argument("--trials", type=int_at_least(1), default=20, metavar="N",
                   help="trials per policy, the same N scenes for every policy (default 20)")
    s.add_argument("--seed", type=int_at_least(0), default=0, metavar="S",
                   help="base seed of the run: trial k's scene comes from (S, k) (default 0)")
    s.add_argument("--workers", type=int_at_least(1), default=None,
                   help="worker processes (default: CPU cores; 1 = one worker, trials in series; with "
                        "--backend ray --address: the cluster's CPUs)")
    s.add_argument("--trial-timeout", type=seconds, default=None, metavar="SECONDS",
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
    s.add_argument("--server-batch", type=int_at_least(1), default=None, metavar="N",
                   help="with --policy-server: images per batch at most (default: --workers)")
    s.add_argument("--isolation", choices=["auto", "sandbox", "process", "none"], default="auto",
                   help="where policy code runs: auto (default): plugins and policy files in a process of their "
                        "own under the bubblewrap sandbox (a plain process where bubblewrap does not work, with a "
                        "warning), built-ins in the workers; sandbox: every policy sandboxed; process: every policy "
                        "in a plain process; none: every policy in the workers (debugging: it can then patch the "
                        "harness and read the run folder)")
    s.add_argument("--out", default="runs/latest", metavar="DIR",
                   help="run folder for trials.jsonl and manifest.json (default runs/latest)")
    s.add_argument("--resume", action="store_true",
                   help="complete an interrupted run in --out (it says what it adds if the policies or the trial "
                        "count changed)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=_cmd_run)


    s = sub.add_parser("table", help="print a results table from a run folder")
    s.add_argument("dir")
    s.add_argument("--style", default="duan2025", choices=["duan2025"])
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
    s.add_argument("--gallery", type=int_at_least(0), default=2, metavar="N",
                   help="re-render up to N failed trials per policy and run (default 2; 0: no gallery)")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_report)


    s = sub.add_parser("reproduce", help="rerun a source paper's table and print it beside the published figures")
    s.add_argument("name", metavar="NAME", help="duan2025-table4, duan2025-table5, dcsfc2023-table6, weng-cascade-table3 or rgbd-fusion-fig5")
    s.add_argument("--trials", type=int_at_least(1), default=None,
                   help="trials per policy and condition (default: the paper's count, see the table's notes)")
    s.add_argument("--workers", type=int_at_least(1), default=None, help="worker processes (default: CPU cores)")
    s.add_argument("--out", default=None, help="run folders and the table file (default: runs/reproduce/NAME)")
    s.add_argument("--seed", type=int_at_least(0), default=0)
    s.add_argument("--format", default="md", choices=["md", "csv", "latex"])
    s.add_argument("--resume", action="store_true", help="complete an interrupted reproduce run in --out")
    s.add_argument("--policy", action="append", default=None, metavar="NAME",
                   help="run only this one of the table's graspbench policies (repeat for several)")
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_cmd_reproduce)


    s = sub.add_parser("compare", help="exact McNemar test of two policies on the same trials")
    s.add_argument("dir")
    s.add_argument("policy_a", help="a policy as recorded (rgbd-fusion[refine=false]) or as --policy spells it "
                                    "(rgbd-fusion:refine=false)")
    s.add_argument("policy_b")
    s.set_defaults(func=_cmd_compare)

