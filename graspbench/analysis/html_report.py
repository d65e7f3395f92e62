"""``graspbench report``: one static page of one or more run folders, as HTML and as Markdown.

``build_report(run_dirs, out)`` writes ``out/index.html`` and ``out/report.md`` with the same
content, and the figures as PNG files beside them (relative links: the page opens from disk,
with no server and nothing fetched from elsewhere; the only script is inline and counts, once
the page has loaded, the images that loaded and the tables, into ``#load-check``). Content:

- success against clutter level over all the run folders (a point per policy and run, the level
  the records' ``n_objects``), :func:`graspbench.analysis.report.plot_clutter`;
- per run folder: the detail table (:func:`graspbench.analysis.report.detail_table`), the failure
  reasons per policy, the exact McNemar test of every pair of policies on their paired trials
  (:func:`graspbench.analysis.metrics.paired_comparison`, as ``graspbench compare``), the reliability
  diagram (:func:`graspbench.analysis.report.plot_calibration`) with each policy's ECE
  (:func:`graspbench.analysis.metrics.expected_calibration_error`), the latency per stage
  (:func:`graspbench.analysis.report.plot_latency`), the success per object category (table and figure);
- a gallery of each policy's worst failures: up to ``gallery`` failed attempts per policy and
  run, among those that executed a grasp, highest predicted quality (``confidence``) first
  (ties: trial id, then attempt). Each is re-run from its seed with the keyframe code of
  ``graspbench render-trial`` (:mod:`graspbench.analysis.trial_pictures`), and the page says whether the
  re-run reproduced the recorded outcome (success, failure, object, simulated motion time,
  candidates tried) or where it differs.
"""

from __future__ import annotations

import html
import io
import itertools
import math
import re
import time
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

import pandas as pd

from graspbench.analysis import metrics, report
from graspbench.errors import GraspbenchError
from graspbench.record import ATTEMPT_FAILURES

GALLERY_DEFAULT = 2  # failed trials per policy and run re-rendered for the gallery
INDEX_FILE = "index.html"
MARKDOWN_FILE = "report.md"


class ReportError(GraspbenchError):
    """A report that cannot be made: no run folder, or an output path that is not a folder."""


# --------------------------------------------------------------------------- content blocks


@dataclass(frozen=True)
class Heading:
    level: int
    text: str
    anchor: str = ""


@dataclass(frozen=True)
class Para:
    text: str
    note: bool = False  # a warning-like remark, set apart


@dataclass(frozen=True)
class Table:
    frame: pd.DataFrame  # strings
    text_cols: tuple[str, ...] = ("Algorithm",)
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    path: str  # relative to the report folder
    caption: str
    alt: str
    narrow: bool = False  # shown at most 760 px wide (a single small plot)


Block = Heading | Para | Table | Figure


# --------------------------------------------------------------------------- runs


@dataclass
class Run:
    """One run folder: its records, its manifest ({} when missing) and a label for the page."""

    path: Path
    df: pd.DataFrame
    manifest: dict
    label: str = ""

    @property
    def config(self) -> dict:
        c = self.manifest.get("config", {})
        return c if isinstance(c, dict) else {}

    @property
    def suite(self) -> str:
        return str(self.config.get("suite") or ", ".join(sorted(set(self.df["suite"].astype(str)))))


def load_runs(run_dirs: Sequence[str | Path]) -> list[Run]:
    """The run folders' records (:func:`graspbench.running.store.load`) and manifests, labelled by
    suite (by folder and suite when two runs share a suite). A folder that is no run folder but
    holds some (``graspbench reproduce``'s, one per condition) stands for all of them
    (:func:`graspbench.running.store.run_folders`). A sealed folder whose seal does not hold is
    refused (the store's SealError, one line naming the file and the line)."""
    from graspbench.running.store import load, read_manifest, run_folders

    if not run_dirs:
        raise ReportError("no run folder given")
    runs = []
    for path in [f for d in run_dirs for f in (run_folders(d) or [Path(d)])]:
        df = load(path)
        runs.append(Run(path, df, read_manifest(path) or {}))
    suites = [r.suite for r in runs]
    for r in runs:
        r.label = r.suite if suites.count(r.suite) == 1 else f"{r.path.name} ({r.suite})"
    labels = [r.label for r in runs]
    for i, r in enumerate(runs):
        if labels.count(r.label) > 1:
            r.label = f"{r.label} #{i + 1}"
    return runs


# --------------------------------------------------------------------------- tables


def _frame(csv_text: str) -> pd.DataFrame:
    """A table written by :mod:`graspbench.analysis.report` as CSV, back as a frame of strings."""
    return pd.read_csv(io.StringIO(csv_text), dtype=str, keep_default_na=False)


def failure_counts(df: pd.DataFrame) -> pd.DataFrame:
    """Failed attempts per reason (the reasons some policy has), the failed and all attempts,
    and harness errors, one row per policy in results-table order."""
    s = metrics.summarize(df)
    reasons = [r for r in ATTEMPT_FAILURES if s[f"fail_{r}"].sum() > 0]
    out = pd.DataFrame({"Algorithm": s["policy"].astype(str)})
    for r in reasons:
        out[r] = s[f"fail_{r}"].astype(int).astype(str)
    out["failed / attempts"] = [f"{int(n - k)}/{int(n)}" for n, k in zip(s["n"], s["successes"])]
    out[report.ERRORS] = s["errors"].astype(int).astype(str)
    return out


def mcnemar_table(df: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """The exact McNemar test of every pair of policies (results-table order), and notes
    (pairs that share no trial, clutter rounds paired approximately)."""
    order = list(metrics.summarize(df)["policy"])
    rows, notes = [], []
    for a, b in itertools.combinations(order, 2):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                r = metrics.paired_comparison(df, a, b)
            except ValueError as exc:
                notes.append(f"{a} vs {b}: no test ({exc})")
                continue
        for w in caught:
            if str(w.message) not in notes:
                notes.append(str(w.message))
        rows.append({"Policy A": a, "Policy B": b, "Paired trials": str(r["n"]),
                     "A (%)": f"{100 * r['rate_a']:.1f}", "B (%)": f"{100 * r['rate_b']:.1f}",
                     "Only A succeeded": str(r["b10"]), "Only B succeeded": str(r["b01"]),
                     "Exact McNemar p": f"{r['p_value']:.4g}", "Pairs with a harness error": str(r["error_pairs"])})
    cols = ["Policy A", "Policy B", "Paired trials", "A (%)", "B (%)", "Only A succeeded", "Only B succeeded",
            "Exact McNemar p", "Pairs with a harness error"]
    return pd.DataFrame(rows, columns=cols), notes


def ece_table(df: pd.DataFrame, bins: int = 10) -> tuple[pd.DataFrame, list[str]]:
    """Each policy's expected calibration error over ``bins`` equal confidence bins, with the
    attempts that carry a confidence; and the warnings of :func:`metrics.calibration`."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = metrics.calibration(df, bins=bins)
    notes = [str(w.message) for w in caught]
    if table.empty:
        return pd.DataFrame(columns=["Algorithm", "Attempts with a confidence", "ECE"]), notes
    ece = metrics.expected_calibration_error(table)
    n = table.groupby("policy")["n"].sum()
    order = [p for p in metrics.summarize(df)["policy"] if p in n.index]  # ranked by success, as every table
    rows = [{"Algorithm": p, "Attempts with a confidence": str(int(n[p])), "ECE": f"{ece[p]:.3f}"}
            for p in order if n[p] > 0]
    return pd.DataFrame(rows, columns=["Algorithm", "Attempts with a confidence", "ECE"]), notes


# --------------------------------------------------------------------------- gallery


def worst_failures(df: pd.DataFrame, per_policy: int) -> pd.DataFrame:
    """The gallery's choice: per policy, up to ``per_policy`` failed attempts (harness errors
    excluded) that executed a grasp (``grasp_x`` recorded), highest ``confidence`` first (NaN
    last), ties by trial_id then attempt. Policies in results-table order."""
    if per_policy <= 0:
        return df.iloc[0:0]
    order = list(metrics.summarize(df)["policy"])
    failed = df[~df["success"].astype(bool) & metrics.attempt_mask(df) & df["grasp_x"].notna()]
    picks = []
    for p in order:
        g = failed[failed["policy"].astype(str) == p]
        g = g.sort_values(["confidence", "trial_id", "attempt"], ascending=[False, True, True], na_position="last",
                          kind="mergesort")
        picks.append(g.head(per_policy))
    return pd.concat(picks) if picks else df.iloc[0:0]


def _policy_specs(run: Run) -> dict[str, str]:
    """Record label -> the spec that runs it (the manifest's policies and policy_specs)."""
    labels, specs = run.config.get("policies") or [], run.config.get("policy_specs") or []
    out = {str(lab): str(s) for lab, s in zip(labels, specs)} if len(labels) == len(specs) else {}
    for label in set(run.df["policy"].astype(str)):
        if label not in out and "[" not in label:  # a plain name is its own spec
            out[label] = label
    return out


def _suite_ref(run: Run, row_suite: str) -> str:
    """The suite to re-run: the manifest's suite file if it still exists, else the suite name."""
    p = run.config.get("suite_path")
    return str(p) if p and Path(str(p)).is_file() else row_suite


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"


@dataclass
class GalleryItem:
    run: str
    row: dict
    folder: str  # relative to the report folder
    keyframes: str = ""  # relative path of keyframes.png ("" when none)
    observation: str = ""
    differences: list[str] = field(default_factory=list)
    error: str = ""  # why it could not be re-run

    @property
    def reproduced(self) -> bool:
        return not self.error and not self.differences


def render_gallery_item(run: Run, row: dict, out: Path, folder: str, cache: dict | None = None) -> GalleryItem:
    """Re-run one recorded attempt from its seed, write its keyframes into ``out/folder`` and
    compare the re-run's record with the recorded one. ``cache`` keeps re-runs by (run folder,
    suite, policy, seed, index), the last one only, so two attempts of one clutter round given one
    after the other are simulated once."""
    from graspbench.analysis.trial_pictures import outcome_differences, rerun_trial, write_keyframes
    from graspbench.running.runner import parse_trial_id

    item = GalleryItem(run.label, row, folder)
    parsed = parse_trial_id(row["trial_id"])
    spec = _policy_specs(run).get(str(row["policy"]))
    if parsed is None:
        item.error = f"trial id {row['trial_id']!r} does not name a seed and an index"
        return item
    if spec is None:
        item.error = f"the manifest does not say how to run policy {row['policy']!r}"
        return item
    _, base_seed, index = parsed
    suite = _suite_ref(run, str(row["suite"]))
    key = (str(run.path), suite, spec, base_seed, index)
    cache = {} if cache is None else cache
    try:
        if key not in cache:
            cache.clear()  # one re-run kept: its frames are large
            cache[key] = rerun_trial(suite, spec, base_seed, index)
        pictures = cache[key]
    except Exception as exc:  # one trial that cannot be re-run leaves its gallery slot saying so
        why = str(exc) if isinstance(exc, GraspbenchError) else f"{type(exc).__name__}: {exc}"
        item.error = f"could not re-run: {why}"
        return item
    attempt = int(row["attempt"])
    item.differences = outcome_differences(row, pictures.record(attempt))
    frames = pictures.frames_of(attempt)
    written = write_keyframes(frames, out / folder)
    names = {p.name for p in written}
    if "keyframes.png" in names:
        item.keyframes = f"{folder}/keyframes.png"
    if "observation.png" in names:
        item.observation = f"{folder}/observation.png"
    return item


def _gallery_caption(item: GalleryItem) -> str:
    r = item.row
    conf = r.get("confidence")
    conf_text = "n/a" if conf is None or (isinstance(conf, float) and math.isnan(conf)) else f"{float(conf):.3f}"
    attempt = f", attempt {int(r['attempt'])}" if str(r.get("mode")) == "clutter" else ""
    text = (f"{r['policy']} on {r['trial_id']}{attempt}: {r['failure']} (predicted quality {conf_text}, "
            f"object {r['object'] or '-'}, motion {float(r['motion_s']):.2f} s simulated)")
    if r.get("detail"):
        text += f"; {r['detail']}"
    return text


def _gallery_status(item: GalleryItem) -> str:
    if item.error:
        return f"Not re-rendered: {item.error}."
    if item.differences:
        return ("The re-run does NOT reproduce the recorded outcome (the pictures show the re-run): "
                + "; ".join(item.differences) + ".")
    return "The re-run from the trial's seed reproduces the recorded outcome."


# --------------------------------------------------------------------------- the report


@dataclass
class ReportResult:
    """What :func:`build_report` wrote: the page, its Markdown twin, the figures, the gallery."""

    index: Path
    markdown: Path
    figures: list[Path]
    gallery: list[GalleryItem]
    seconds: float

    @property
    def reproduced(self) -> int:
        return sum(1 for g in self.gallery if g.reproduced)


def build_report(run_dirs: Sequence[str | Path], out: str | Path, gallery: int = GALLERY_DEFAULT,
                 progress: bool = True) -> ReportResult:
    """Write ``out/index.html``, ``out/report.md`` and their figures for ``run_dirs`` (see the
    module docstring). ``gallery``: failed trials per policy and run to re-render (0: none);
    ``progress``: a progress bar (stderr) while the gallery renders."""
    t0 = time.perf_counter()
    if not isinstance(gallery, int) or gallery < 0:
        raise ReportError(f"gallery must be an integer >= 0, got {gallery!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ReportError(f"--out {out} is not a folder")
    runs = load_runs(run_dirs)
    out.mkdir(parents=True, exist_ok=True)
    figures: list[Path] = []
    blocks: list[Block] = [Heading(1, "graspbench report")]
    blocks.append(Para(_provenance(runs)))
    blocks += _runs_table(runs)

    # (a) success against clutter, over every run
    all_df = pd.concat([r.df.assign(run=r.label) for r in runs], ignore_index=True)
    figures.append(report.plot_clutter(all_df, out / "clutter.png", by="run"))
    levels = report.clutter_points(all_df, by="run")
    blocks += [Heading(2, "Success against clutter level (the RGB-D fusion paper's Fig. 5)", "clutter"),
               Figure("clutter.png", "Success rate against clutter level, one point per policy and run folder with "
                      "its 95% Wilson interval. The clutter level is the number of objects in each trial's scene "
                      "(the records' n_objects; the suite's [scene] n_objects, a range drawn per seed in some "
                      "suites: the point sits at its mean). "
                      + ("All the runs given have one level; give run folders of several suites "
                         "(e.g. clutter-low, clutter-medium, clutter-high) to see a trend."
                         if levels["level"].nunique() <= 1 else ""),
                      "success against clutter level", narrow=True)]

    picks = []
    for i, run in enumerate(runs, start=1):
        blocks += _run_section(run, i, out, figures)
        for row in worst_failures(run.df, gallery).to_dict("records"):
            picks.append((i, run, row))

    items = _render_gallery(picks, out, progress)
    if gallery:
        blocks += _gallery_blocks(items, runs, gallery)
    blocks.append(Para(f"Written {datetime.now(timezone.utc).isoformat(timespec='seconds')} in "
                       f"{time.perf_counter() - t0:.1f} s."))
    index, md = out / INDEX_FILE, out / MARKDOWN_FILE
    index.write_text(to_html(blocks), encoding="utf-8")
    md.write_text(to_markdown(blocks), encoding="utf-8")
    return ReportResult(index, md, figures, items, time.perf_counter() - t0)


def _provenance(runs: list[Run]) -> str:
    from graspbench import __version__

    return (f"graspbench {__version__}; {len(runs)} run folder{'s' if len(runs) > 1 else ''}, "
            f"{sum(len(r.df) for r in runs)} records. Rates count attempts; harness errors are left out of "
            f"every rate and time and counted apart. Times: perception (capture, predict, select) is measured on "
            f"the host, the motion stages are simulated time.")


def _runs_table(runs: list[Run]) -> list[Block]:
    rows = []
    for r in runs:
        git = r.manifest.get("git") or {}
        commit = (git.get("commit") or "")[:10] + (" (dirty)" if git.get("dirty") else "")
        rows.append({"Run": r.label, "Folder": str(r.path), "Suite": r.suite,
                     "Policies": ", ".join(sorted(set(r.df["policy"].astype(str)))),
                     "Trials": str(r.df["trial_id"].nunique()), "Records": str(len(r.df)),
                     "Seed": str(r.config.get("seed", "")), "Created (UTC)": str(r.manifest.get("created_utc", "")),
                     "Commit": commit})
    frame = pd.DataFrame(rows, columns=["Run", "Folder", "Suite", "Policies", "Trials", "Records", "Seed",
                                        "Created (UTC)", "Commit"])
    return [Table(frame, tuple(c for c in frame.columns if c not in ("Trials", "Records", "Seed")))]


def _run_section(run: Run, i: int, out: Path, figures: list[Path]) -> list[Block]:
    df, sub = run.df, f"run-{i}"
    (out / sub).mkdir(parents=True, exist_ok=True)
    blocks: list[Block] = [Heading(2, f"Run {i}: {run.label}", sub)]
    desc = run.config.get("suite_path") or ""
    blocks.append(Para(f"Folder {run.path}; suite {run.suite}" + (f" ({desc})" if desc else "") + "."))
    pct = "95% CI (%)"
    blocks.append(Table(_frame(report.detail_table(df, fmt="csv")), ("Algorithm", pct),
                        "Detail, best success rate first: n = attempts, success with its 95% Wilson interval, the "
                        "attempts that never left home (Stayed home), mean and median cycle home -> home (s), "
                        "motion (simulated s) and perception (host ms) of the attempts that left home, Final Score "
                        "(Duan et al. 2025, physical convention) with its two terms, the count of each failure reason."))
    blocks.append(Para(report.final_score_note(df), note=True))
    blocks += [Para(w, note=True) for w in report.broken_policy_warnings(df)]
    if note := report.unpaired_note(df):
        blocks.append(Para(note, note=True))
    blocks.append(Heading(3, "Failure reasons"))
    blocks.append(Table(failure_counts(df), caption="Failed attempts per reason (the reasons some policy has)."))
    if lines := report.failure_summary(df):
        blocks.append(Para("Most frequent detail of each reason: " + " | ".join(lines)))
    blocks.append(Heading(3, "Paired comparisons"))
    mc, notes = mcnemar_table(df)
    if len(mc):
        blocks.append(Table(mc, ("Policy A", "Policy B"),
                            "Exact two-sided McNemar test of each pair of policies on the trials both ran "
                            "(graspbench compare): only the discordant pairs count."))
    else:
        blocks.append(Para("One policy: nothing to compare."))
    blocks += [Para(n, note=True) for n in notes]

    blocks.append(Heading(3, "Calibration (the RGB-D fusion paper's Fig. 6)"))
    figures.append(report.plot_calibration(df, out / sub / "calibration.png"))
    ece, notes = ece_table(df)
    blocks.append(Figure(f"{sub}/calibration.png", "Reliability diagram: empirical success against the predicted "
                         "quality of the executed grasp (confidence) in 10 equal bins, with 95% Wilson intervals; "
                         "below, the attempts per bin. ECE = sum over bins of n_b / N x |success_b - confidence_b|.",
                         "reliability diagram", narrow=True))
    if len(ece):
        blocks.append(Table(ece, caption="Expected calibration error per policy (10 bins)."))
    else:
        blocks.append(Para("No attempt carries a confidence in [0, 1]: no ECE."))
    blocks += [Para(n, note=True) for n in notes]

    blocks.append(Heading(3, "Latency per stage (the RGB-D fusion paper's Fig. 7)"))
    figures.append(report.plot_latency(df, out / sub / "latency.png"))
    lat = report.latency_table(df)
    cols = [p[0] for p in report.LATENCY_PARTS]
    lat_frame = pd.DataFrame({"Algorithm": lat["policy"],
                              **{f"{c} (ms)" if where == "host" else f"{c} (s)":
                                 [report.fixed(v * (1000.0 if where == "host" else 1.0), 1 if where == "host" else 2)
                                  for v in lat[c]] for c, (_, _, where) in zip(cols, report.LATENCY_PARTS)},
                              "Mean cycle (s)": [report.fixed(v, 2) for v in lat["mean_cycle_s"]]})
    blocks.append(Figure(f"{sub}/latency.png", "Mean cycle per policy split into its parts, over the attempts "
                         "in which the arm left home (the parts add up to the detail table's mean cycle). "
                         "Host-measured (wall clock on this machine, hatched): perception = capture_s + predict_s, "
                         "candidate selection = select_s (grasp frames and IK checks). Simulated time "
                         "(deterministic): approach_s, close_s, lift_s, hold_s, place_s, return_s.",
                         "latency per stage"))
    blocks.append(Table(lat_frame, caption="Mean time per part: host-measured in ms, simulated in s."))

    blocks.append(Heading(3, "Success per object category (the RGB-D fusion paper's Fig. 4)"))
    figures.append(report.plot_categories(df, out / sub / "categories.png"))
    blocks.append(Figure(f"{sub}/categories.png", "Success rate per object category (the category of the object "
                         "lifted, or of the one nearest the grasp on a failure) with 95% Wilson intervals.",
                         "success per category", narrow=len(set(df["category"].astype(str)) - {""}) <= 4))
    blocks.append(Table(_frame(report.category_table(df, fmt="csv")), caption="Success per category: rate (k/n)."))
    return blocks


def _render_gallery(picks: list[tuple[int, Run, dict]], out: Path, progress: bool) -> list[GalleryItem]:
    from tqdm import tqdm

    first: dict[tuple, int] = {}
    for k, (i, _, row) in enumerate(picks):  # a round's attempts next to each other (one re-run)
        first.setdefault((i, str(row["policy"]), str(row["trial_id"])), k)
    picks = sorted(picks, key=lambda p: first[(p[0], str(p[2]["policy"]), str(p[2]["trial_id"]))])
    items: list[GalleryItem] = []
    cache: dict = {}
    with tqdm(total=len(picks), desc="report gallery", unit="trial", disable=not progress or not picks,
              dynamic_ncols=True) as bar:
        for i, run, row in picks:
            folder = f"run-{i}/gallery/{_slug(str(row['policy']))}-{_slug(str(row['trial_id']))}-a{int(row['attempt'])}"
            items.append(render_gallery_item(run, row, out, folder, cache))
            bar.update(1)
    return items


def _gallery_blocks(items: list[GalleryItem], runs: list[Run], per_policy: int) -> list[Block]:
    blocks: list[Block] = [
        Heading(2, "Gallery: the worst failures", "gallery"),
        Para(f"Up to {per_policy} failed attempt{'s' if per_policy > 1 else ''} per policy and run, chosen among the "
             f"failures that executed a grasp (a failure with no motion has nothing to show): the highest predicted "
             f"quality first, i.e. the policy's most confident mistakes. Each is re-run from its seed with the code "
             f"of graspbench render-trial, keyframes approach | close | lift (end of the hold) | place, and the "
             f"re-run's success, failure, object, simulated motion time and candidates tried are compared with the "
             f"record."),
    ]
    n_ok = sum(1 for it in items if it.reproduced)
    if items:
        blocks.append(Para(f"{n_ok} of {len(items)} re-runs reproduce their recorded outcome.",
                           note=n_ok != len(items)))
    for run in runs:
        s = metrics.summarize(run.df)
        shown = {str(it.row["policy"]) for it in items if it.run == run.label}
        for p, n, k in zip(s["policy"], s["n"], s["successes"]):
            if p not in shown:
                why = "no failed attempt" if n == k else f"{int(n - k)} failed attempt(s), none of which executed a grasp"
                blocks.append(Para(f"{run.label}: {p}: {why}; nothing to show."))
    for it in items:
        attempt = f", attempt {int(it.row['attempt'])}" if str(it.row.get("mode")) == "clutter" else ""
        blocks.append(Heading(3, f"{it.run}: {it.row['policy']}, {it.row['trial_id']}{attempt}"))
        status = _gallery_status(it)
        blocks.append(Para(status, note=not it.reproduced))
        if it.observation:
            blocks.append(Figure(it.observation, "What the policy saw and the grasp it executed (red: jaw line, "
                                 "yellow: pads, green: centre); right: the depth image.", "observation", narrow=True))
        if it.keyframes:
            blocks.append(Figure(it.keyframes, _gallery_caption(it), "keyframes"))
    return blocks


# --------------------------------------------------------------------------- writers

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1180px;
       padding: 0 1em; color: #1d1d1f; line-height: 1.45; }
h1 { border-bottom: 2px solid #ddd; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #e5e5e5; margin-top: 2em; }
table { border-collapse: collapse; margin: .6em 0 1.2em; font-size: 13px; }
caption { caption-side: bottom; text-align: left; font-size: 12px; color: #555; padding-top: .3em; }
th, td { border: 1px solid #d0d0d0; padding: 3px 7px; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0 1.6em; }
figure img { max-width: 100%; border: 1px solid #e5e5e5; }
figure img.narrow { max-width: min(100%, 760px); }
div.scroll { overflow-x: auto; }
figcaption { font-size: 13px; color: #444; max-width: 1000px; }
p.note { background: #fff6e0; border-left: 4px solid #e0a800; padding: .4em .7em; }
nav a { margin-right: 1em; }
#load-check { font-size: 11px; color: #888; }
"""

_CHECK_SCRIPT = """
window.addEventListener("load", function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].complete && imgs[i].naturalWidth > 0) { ok++; } }
  var tables = document.getElementsByTagName("table").length;
  var el = document.getElementById("load-check");
  el.setAttribute("data-images-loaded", String(ok));
  el.setAttribute("data-images-total", String(imgs.length));
  el.setAttribute("data-tables", String(tables));
  el.textContent = "page check: " + ok + " of " + imgs.length + " images loaded, " + tables + " tables";
});
"""


def to_html(blocks: list[Block]) -> str:
    """The blocks as one self-contained HTML page (inline CSS and script, relative image links)."""
    e = html.escape
    body = []
    anchors = [b for b in blocks if isinstance(b, Heading) and b.anchor]
    nav = "<nav>" + "".join(f'<a href="#{e(b.anchor)}">{e(b.text)}</a>' for b in anchors) + "</nav>"
    for i, b in enumerate(blocks):
        if i == 1 and anchors:  # under the title
            body.append(nav)
        if isinstance(b, Heading):
            aid = f' id="{e(b.anchor)}"' if b.anchor else ""
            body.append(f"<h{b.level}{aid}>{e(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            text = e(b.text).replace("\n", "<br>\n")
            body.append(f'<p class="note">{text}</p>' if b.note else f"<p>{text}</p>")
        elif isinstance(b, Table):
            head = "".join(f"<th>{e(str(c))}</th>" for c in b.frame.columns)
            rows = []
            for rec in b.frame.itertuples(index=False):
                cells = "".join(f"<td>{e(str(v))}</td>" if c in b.text_cols else f'<td class="num">{e(str(v))}</td>'
                                for c, v in zip(b.frame.columns, rec))
                rows.append(f"<tr>{cells}</tr>")
            cap = f"<caption>{e(b.caption)}</caption>" if b.caption else ""
            body.append(f'<div class="scroll"><table>{cap}<thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody>'
                        "</table></div>")
        elif isinstance(b, Figure):
            cls = ' class="narrow"' if b.narrow else ""
            body.append(f'<figure><img{cls} src="{e(b.path)}" alt="{e(b.alt)}"><figcaption>{e(b.caption)}'
                        "</figcaption></figure>")
    body.append('<p id="load-check">page check: not run (scripts off)</p>')
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>graspbench report</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
            + "\n".join(body) + f"\n<script>{_CHECK_SCRIPT}</script>\n</body>\n</html>\n")


def to_markdown(blocks: list[Block]) -> str:
    """The same blocks as Markdown (GitHub pipe tables, relative image links)."""
    parts = []
    for b in blocks:
        if isinstance(b, Heading):
            parts.append(f"{'#' * b.level} {b.text}")
        elif isinstance(b, Para):
            text = b.text.replace("\n", "  \n")
            parts.append(f"> **Note:** {text}" if b.note else text)
        elif isinstance(b, Table):
            parts.append(report.render_table(b.frame, "md", list(b.text_cols)).rstrip("\n")
                         + (f"\n\n*{b.caption}*" if b.caption else ""))
        elif isinstance(b, Figure):
            parts.append(f"![{b.alt}]({b.path})\n\n*{b.caption}*")
    return "\n\n".join(parts) + "\n"
