"""graspbench report: the page and its Markdown twin, its figures and tables, the gallery's
re-runs, and the page as a real headless browser (Debian's chromium) shows it."""

from __future__ import annotations

import io
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from graspbench.analysis import html_report, metrics, report
from graspbench.cli import main
from graspbench.record import TrialRecord
from graspbench.running.store import ResultStore, load

HOLD = dict(lift_m=0.118, slip_m=0.002, turn_deg=1.0, hold_pads=2)
STAGES = dict(approach_s=1.5, close_s=0.5, lift_s=0.9, hold_s=2.0, place_s=1.4, return_s=1.0)  # the protocol's lift, hold


def synthetic_run(out: Path, suite: str, n_objects: int, spec: dict[str, int], trials: int = 20) -> Path:
    """A run folder of made-up records: policy -> successes out of ``trials`` (the first k
    trials succeed), ``n_objects`` objects per scene, categories box / can alternating."""
    store = ResultStore(out)
    for policy, k in spec.items():
        for i in range(trials):
            ok = i < k
            motion = sum(STAGES.values()) if ok else 4.0
            stages = STAGES if ok else dict(approach_s=1.5, close_s=1.0, return_s=1.5)
            store.append(TrialRecord(
                trial_id=f"{suite}-s0-{i:04d}", policy=policy, suite=suite, arm="ur5", seed=i, success=ok,
                failure="" if ok else "missed", capture_s=0.004, predict_s=0.010, select_s=0.002,
                perception_s=0.016, motion_s=motion, cycle_s=motion + 0.016, n_objects=n_objects,
                category="box" if i % 2 else "can", object="obj", confidence=0.2 + 0.6 * (i % 5) / 4,
                grasp_x=0.5, **stages, **(HOLD if ok else {})))
    store.write_manifest({"suite": suite, "policies": list(spec), "policy_specs": list(spec), "trials": trials,
                          "seed": 0})
    return out


@pytest.fixture(scope="module")
def two_levels(tmp_path_factory) -> list[Path]:
    base = tmp_path_factory.mktemp("levels")
    return [synthetic_run(base / "low", "clutter-low", 3, {"good": 18, "poor": 10}),
            synthetic_run(base / "high", "clutter-high", 10, {"good": 12, "poor": 4})]


def test_import_is_light():
    code = "import sys, graspbench.analysis.html_report; assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[2], check=True)


def test_clutter_points_are_one_per_policy_and_run(two_levels):
    df = pd.concat([load(d).assign(run=d.name) for d in two_levels], ignore_index=True)
    pts = report.clutter_points(df, by="run").set_index(["policy", "run"])
    assert len(pts) == 4
    assert pts.loc[("good", "low"), "level"] == 3 and pts.loc[("good", "high"), "level"] == 10
    assert (pts.loc[("poor", "high"), "successes"], pts.loc[("poor", "high"), "n"]) == (4, 20)
    lo, hi = metrics.wilson_interval(12, 20)
    assert pts.loc[("good", "high"), "ci_lo"] == pytest.approx(lo) and pts.loc[("good", "high"), "ci_hi"] == pytest.approx(hi)


def test_latency_parts_add_up_to_the_detail_table_s_mean_cycle(two_levels):
    df = load(two_levels[0])
    lat = report.latency_table(df).set_index("policy")
    parts = [p[0] for p in report.LATENCY_PARTS]
    good = df[df["policy"] == "good"]
    assert lat.loc["good", parts].sum() == pytest.approx(lat.loc["good", "mean_cycle_s"])
    assert lat.loc["good", "mean_cycle_s"] == pytest.approx(good["cycle_s"].mean())
    assert lat.loc["good", "perception (capture + predict)"] == pytest.approx(0.014)
    assert lat.loc["good", "hold"] == pytest.approx(2.0 * 18 / 20)  # the failures never held
    detail = pd.read_csv(io.StringIO(report.detail_table(df, fmt="csv")), dtype=str).set_index("Algorithm")
    assert detail.loc["good", "Mean cycle (s)"] == f"{lat.loc['good', 'mean_cycle_s']:.2f}"


def test_worst_failures_are_the_most_confident_executed_failures():
    rows = [
        dict(trial_id="t0", confidence=0.9, success=True, failure="", grasp_x=0.5, **HOLD),
        dict(trial_id="t1", confidence=0.3, success=False, failure="missed", grasp_x=0.5),
        dict(trial_id="t2", confidence=0.8, success=False, failure="slipped", grasp_x=0.5),
        dict(trial_id="t3", confidence=0.95, success=False, failure="no_grasp"),  # nothing executed
        dict(trial_id="t4", confidence=0.99, success=False, failure="error"),  # the harness's, not the policy's
        dict(trial_id="t5", confidence=0.8, success=False, failure="collision", grasp_x=0.5),
    ]
    df = pd.DataFrame([TrialRecord(policy="p", suite="s", arm="ur5", seed=0, **r).to_row() for r in rows])
    assert list(html_report.worst_failures(df, 2)["trial_id"]) == ["t2", "t5"]  # 0.8 tie: by trial id
    assert list(html_report.worst_failures(df, 5)["trial_id"]) == ["t2", "t5", "t1"]
    assert html_report.worst_failures(df, 0).empty


def test_the_keyframes_of_a_clutter_round_s_attempts():
    from graspbench.analysis.trial_pictures import TrialPictures

    recs = [TrialRecord(trial_id="t", policy="p", suite="s", arm="ur5", seed=0, mode="clutter", attempt=k,
                        failure=f, grasp_x=x) for k, (f, x) in enumerate([("missed", 0.5), ("unreachable", float("nan")),
                                                                          ("slipped", 0.4)])]
    pics = TrialPictures(recs, attempts=[{"approach": np.zeros((2, 2, 3))}, {"approach": np.ones((2, 2, 3))}])
    assert pics.frames_of(0)["approach"].max() == 0  # the first executed attempt
    assert pics.frames_of(1) == {}  # executed nothing
    assert pics.frames_of(2)["approach"].max() == 1  # the second executed attempt
    assert pics.record(2) is recs[2] and pics.record(3) is None


def test_report_of_two_clutter_levels(two_levels, tmp_path):
    res = html_report.build_report(two_levels, tmp_path / "rep", gallery=0, progress=False)
    page, md = res.index.read_text(), res.markdown.read_text()
    assert [p.name for p in res.figures] == ["clutter.png"] + ["calibration.png", "latency.png", "categories.png"] * 2
    for f in res.figures:
        assert f.exists() and cv2.imread(str(f)) is not None
    for text in (page, md):
        assert "Run 1: clutter-low" in text and "Run 2: clutter-high" in text
        assert "Gallery" not in text  # --gallery 0
    # the McNemar line of each run is graspbench compare's (pairs in results-table order, by success:
    # good first, although poor fails fast and so has the higher Final Score)
    r = metrics.paired_comparison(load(two_levels[1]), "good", "poor")
    assert f"| good | poor | 20 | 60.0 | 20.0 | {r['b10']} | {r['b01']} | {r['p_value']:.4g} | 0 |" in md
    assert '<td>good</td><td>poor</td><td class="num">20</td>' in page
    s = metrics.summarize(load(two_levels[1])).set_index("policy")
    assert s.loc["poor", "final_score"] > s.loc["good", "final_score"]
    assert "never by Final Score" in md and "never by Final Score" in page
    # the ECE printed is metrics' own
    ece = metrics.expected_calibration_error(metrics.calibration(load(two_levels[0])))
    assert f"| good | 20 | {ece['good']:.3f} |" in md and f">{ece['poor']:.3f}<" in page
    # the page and the Markdown hold the same tables and images
    assert page.count("<table>") == md.count("\n|:---") + md.startswith("|:---")
    imgs = re.findall(r'<img[^>]* src="([^"]+)"', page)
    assert imgs == re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert all((res.index.parent / i).is_file() for i in imgs)
    # nothing from elsewhere: every link is relative or an anchor
    for link in re.findall(r'(?:src|href)="([^"]+)"', page):
        assert not re.match(r"[a-z]+:", link), link


def test_report_rejects_bad_input_in_one_line(two_levels, tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["report", str(two_levels[0]), "--out", str(tmp_path / "file")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"graspbench report: --out {tmp_path / 'file'} is not a folder"
    assert main(["report", str(tmp_path / "nothing"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no results in" in err and "\n" not in err
    assert main(["report", str(two_levels[0]), "--out", str(tmp_path / "r"), "--gallery", "-1"]) == 2
    assert "--gallery" in capsys.readouterr().err
    with pytest.raises(html_report.ReportError, match="no run folder"):
        html_report.build_report([], tmp_path / "r")


# ----------------------------------------------------------------------------- a real run, its gallery, a browser


@pytest.fixture(scope="module")
def real_run(tmp_path_factory) -> Path:
    from graspbench.running.runner import run

    out = tmp_path_factory.mktemp("real")
    run("ur5-wrist-single", ["oracle", "random"], 3, seed=1, workers=1, out=out, progress=False)
    return out


@pytest.fixture(scope="module")
def real_report(real_run, tmp_path_factory) -> html_report.ReportResult:
    return html_report.build_report([real_run], tmp_path_factory.mktemp("report"), gallery=1, progress=False)


def test_gallery_reruns_reproduce_their_records(real_run, real_report):
    df = load(real_run)
    random_failures = df[(df["policy"] == "random") & ~df["success"] & df["grasp_x"].notna()]
    assert len(random_failures)  # random's grasps fail (the gallery has something to show)
    items = {it.row["policy"]: it for it in real_report.gallery}
    it = items["random"]
    assert it.row["trial_id"] == html_report.worst_failures(df, 1).query("policy == 'random'")["trial_id"].iloc[0]
    assert it.reproduced, it.differences or it.error
    sheet = cv2.imread(str(real_report.index.parent / it.keyframes))
    assert sheet is not None and sheet.shape[0] == 300 and sheet.shape[1] > 2 * 300
    page = real_report.index.read_text()
    assert "reproduces the recorded outcome" in page and it.keyframes in page


def test_gallery_says_when_a_rerun_differs_from_the_record(real_run, tmp_path):
    from tests.run_folders import unseal

    run = tmp_path / "run"
    shutil.copytree(real_run, run)
    unseal(run)  # a changed record: a folder as written before graspbench sealed records (a sealed one is refused)
    lines = (run / "trials.jsonl").read_text().splitlines()
    rows = [json.loads(ln) for ln in lines]
    i = next(k for k, r in enumerate(rows) if r["policy"] == "random" and not r["success"] and r["grasp_x"] is not None)
    was = rows[i]["failure"]
    rows[i]["failure"] = "collision" if was != "collision" else "slipped"  # a record the trial does not give
    rows[i]["confidence"] = 1.0  # the gallery's first pick
    (run / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    res = html_report.build_report([run], tmp_path / "rep", gallery=1, progress=False)
    it = next(g for g in res.gallery if g.row["policy"] == "random")
    assert it.row["trial_id"] == rows[i]["trial_id"]
    assert not it.reproduced and it.differences == [f"failure: recorded {rows[i]['failure']!r}, re-run {was!r}"]
    assert "does NOT reproduce the recorded outcome" in res.index.read_text()
    assert "does NOT reproduce the recorded outcome" in res.markdown.read_text()


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--virtual-time-budget=5000"]


@pytest.mark.skipif(_chromium() is None, reason="chromium is not installed (scripts/setup.sh installs it: "
                                                 "apt-get install chromium)")
def test_the_page_in_headless_chromium(real_report, tmp_path):
    url = real_report.index.resolve().as_uri()
    dom = subprocess.run([_chromium(), *CHROMIUM_FLAGS, "--dump-dom", url], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    check = re.search(r'<p id="load-check"([^>]*)>', dom)
    assert check, "the page's load check did not run"
    attrs = dict(re.findall(r'data-([a-z-]+)="(\d+)"', check.group(1)))
    page = real_report.index.read_text()
    n_img, n_table = page.count("<img "), page.count("<table>")
    assert n_img >= 6 and n_table >= 6
    assert attrs == {"images-loaded": str(n_img), "images-total": str(n_img), "tables": str(n_table)}
    shot = tmp_path / "page.png"
    subprocess.run([_chromium(), *CHROMIUM_FLAGS, "--window-size=1280,2000", f"--screenshot={shot}", url],
                   capture_output=True, timeout=60, check=True)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imread(str(shot))
    assert img.shape[:2] == (2000, 1280)
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    assert grey.std() > 20 and (grey < 128).mean() > 0.01  # text, tables and plots, not a blank page
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 100  # the plots' colours


def test_cli_report(real_run, tmp_path, capsys):
    assert main(["report", str(real_run), "--out", str(tmp_path / "r"), "--gallery", "0"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"wrote {tmp_path / 'r' / 'index.html'} and {tmp_path / 'r' / 'report.md'} (4 figures)")
    md = (tmp_path / "r" / "report.md").read_text()
    assert "| oracle | random | 3 |" in md or "| random | oracle | 3 |" in md
    assert "*Expected calibration error per policy (10 bins).*" in md and "No attempt carries a confidence" not in md


def test_the_ece_table_is_ranked_by_success(two_levels):
    df = load(two_levels[1])
    ece, _ = html_report.ece_table(df)
    order = [p for p in metrics.summarize(df)["policy"] if p in set(ece["Algorithm"])]
    assert list(ece["Algorithm"]) == order and order[0] == "good"
