"""Report: Duan et al. 2025 style tables in md/csv/latex, detail table, PNG plots, light import."""

from __future__ import annotations

import io
import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from graspbench.analysis import report
from graspbench.analysis.metrics import wilson_interval
from graspbench.record import TrialRecord

REPO = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def frame() -> pd.DataFrame:
    """good_net: 49/50 at 4.0 s; fast_net: 30/50 at 3.0 s; slow_net: 45/50 at 8.0 s."""
    rows = []
    rng = np.random.default_rng(0)
    spec = {"good_net": (49, 4.0), "fast_net": (30, 3.0), "slow_net": (45, 8.0)}
    for policy, (k, cycle) in spec.items():
        for i in range(50):
            ok = i < k
            rows.append(
                TrialRecord(
                    trial_id=f"t{i:03d}", policy=policy, suite="unit", arm="ur5", seed=i,
                    success=ok, failure="" if ok else ("missed" if i % 2 else "slipped"),
                    cycle_s=cycle, motion_s=cycle - 0.25, perception_s=0.25,
                    confidence=float(np.clip(k / 50 + rng.normal(0, 0.1), 0, 1)),
                ).to_row()
            )
    return pd.DataFrame(rows)


def expected_fs(k: int, n: int, cycle: float) -> str:
    return f"{round(0.6 * k / n + 40 / cycle, 1):.1f}"


ORDER = ["good_net", "slow_net", "fast_net"]  # success 98, 90, 60 % (Final Score 10.6, 5.5, 13.7)
COLUMNS = ["Algorithm", "Physical Grasp", "Accuracy (%)", "95% CI (%)", "Time (s)", "Stayed home", "Final Score",
           "0.6 x success", "40 / Time"]


def ci(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{100 * lo:.1f}-{100 * hi:.1f}"


def md_body(md: str) -> list[list[str]]:
    lines = [ln for ln in md.strip().splitlines() if ln.startswith("|")]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[2:]]


def test_markdown_table_ranks_by_success_not_by_final_score() -> None:
    md = report.results_table(frame(), fmt="md")
    lines = md.strip().splitlines()
    assert lines[0] == "| " + " | ".join(COLUMNS) + " |"
    assert set(lines[1].replace("|", "")) <= set(":-")
    body = md_body(md)
    assert [r[0] for r in body] == ORDER
    good = body[ORDER.index("good_net")]
    assert good == ["good_net", "49/50", "98.0", ci(49, 50), "4.00", "0", expected_fs(49, 50, 4.0), "0.59", "10.00"]
    assert expected_fs(49, 50, 4.0) == "10.6"
    assert body[2] == ["fast_net", "30/50", "60.0", ci(30, 50), "3.00", "0", expected_fs(30, 50, 3.0), "0.36", "13.33"]
    rates = [float(r[2]) for r in body]
    assert rates == sorted(rates, reverse=True)
    scores = [float(r[6]) for r in body]
    assert scores != sorted(scores, reverse=True)  # the fastest, least successful policy has the best score
    assert "never by Final Score" in md and "measures speed" in md  # the note under the table


def test_equal_rates_rank_by_the_interval_then_by_name() -> None:
    df = frame()
    df = df[(df["policy"] != "good_net") | (df["trial_id"] < "t010")]  # good_net: 10/10
    df.loc[df["policy"] == "slow_net", "success"] = True
    df.loc[df["policy"] == "slow_net", "failure"] = ""
    for col, v in (("lift_m", 0.12), ("slip_m", 0.0), ("turn_deg", 0.0)):
        df.loc[df["policy"] == "slow_net", col] = v
    # slow_net 50/50 and good_net 10/10 are both 100%: the larger sample's interval is the tighter
    assert [r[0] for r in md_body(report.results_table(df))] == ["slow_net", "good_net", "fast_net"]
    twin = frame().assign(policy=lambda d: d["policy"].replace({"slow_net": "a_net", "good_net": "z_net"}))
    twin = twin[twin["policy"] != "fast_net"]
    twin.loc[twin["policy"] == "a_net", ["success", "failure"]] = twin.loc[twin["policy"] == "z_net", ["success", "failure"]].to_numpy()
    assert [r[0] for r in md_body(report.results_table(twin))][:2] == ["a_net", "z_net"]


def test_time_and_score_count_only_attempts_that_left_home() -> None:
    df = frame()
    extra = [TrialRecord(trial_id=f"u{i}", policy="fast_net", suite="unit", arm="ur5", seed=100 + i,
                         failure=f, cycle_s=0.02, motion_s=0.0, perception_s=0.02).to_row()
             for i, f in enumerate(["no_grasp", "invalid_prediction", "unreachable", "policy_error"] * 5)]
    t = pd.read_csv(io.StringIO(report.results_table(pd.concat([df, pd.DataFrame(extra)]), fmt="csv")),
                    dtype=str).set_index("Algorithm")
    fast = t.loc["fast_net"]  # 20 instant failures: the rate falls, the time and its term do not move
    assert (fast["Physical Grasp"], fast["Time (s)"], fast["Stayed home"], fast["40 / Time"]) == (
        "30/70", "3.00", "20", "13.33")
    assert fast["Final Score"] == expected_fs(30, 70, 3.0)
    never = pd.DataFrame([dict(r, policy="crasher") for r in extra])
    t = pd.read_csv(io.StringIO(report.results_table(pd.concat([df, never]), fmt="csv")), dtype=str,
                    keep_default_na=False).set_index("Algorithm")
    assert tuple(t.loc["crasher", ["Physical Grasp", "Time (s)", "Stayed home", "Final Score"]]) == (
        "0/20", "n/a", "20", "n/a")
    assert list(t.index)[-1] == "crasher"
    note = report.final_score_note(pd.concat([df, never]))
    assert "20 did not" in note and "crasher never moved" in note


def test_csv_table_round_trips() -> None:
    csv = report.results_table(frame(), fmt="csv")
    t = pd.read_csv(io.StringIO(csv), dtype=str)
    assert list(t.columns) == COLUMNS  # csv: the table alone, no note
    assert t["Algorithm"].tolist() == ORDER
    g = t.set_index("Algorithm").loc["good_net"]
    assert (g["Physical Grasp"], g["Accuracy (%)"], g["Time (s)"], g["Final Score"]) == ("49/50", "98.0", "4.00", "10.6")


def test_latex_table_booktabs() -> None:
    tex = report.results_table(frame(), fmt="latex")
    assert tex.startswith(r"\begin{tabular}{lrrlrrrrr}")
    for rule in (r"\toprule", r"\midrule", r"\bottomrule", r"\end{tabular}"):
        assert rule in tex
    assert r"Accuracy (\%)" in tex
    assert rf"good\_net & 49/50 & 98.0 & {ci(49, 50)} & 4.00 & 0 & 10.6 & 0.59 & 10.00 \\" in tex
    rows = [ln for ln in tex.splitlines() if ln.endswith(r"\\") and "Algorithm" not in ln]
    assert [r.split(" & ")[0] for r in rows] == [n.replace("_", r"\_") for n in ORDER]
    assert tex.index(r"\toprule") < tex.index(r"\midrule") < tex.index(r"\bottomrule")
    assert "\n% Ranked by success rate" in tex  # the note as comments after the tabular


def test_bad_style_or_format() -> None:
    with pytest.raises(ValueError, match="style"):
        report.results_table(frame(), style="giga")
    with pytest.raises(ValueError, match="format"):
        report.results_table(frame(), fmt="html")


def test_md_escapes_pipes_in_names() -> None:
    df = frame()
    df.loc[df["policy"] == "good_net", "policy"] = "a|b"
    md = report.results_table(df, fmt="md")
    assert r"a\|b" in md
    assert all(ln.count("|") - ln.count(r"\|") == 10 for ln in md.strip().splitlines() if ln.startswith("|"))


def test_detail_table() -> None:
    csv = report.detail_table(frame(), fmt="csv")
    t = pd.read_csv(io.StringIO(csv), dtype=str).set_index("Algorithm")
    assert list(t.index) == ORDER
    g = t.loc["good_net"]
    lo, hi = wilson_interval(49, 50)
    assert g["95% CI (%)"] == f"{100 * lo:.1f}-{100 * hi:.1f}"
    assert (g["n"], g["Success (%)"], g["Mean cycle (s)"], g["Median cycle (s)"]) == ("50", "98.0", "4.00", "4.00")
    assert g["Perception (ms)"] == "250.0"
    assert (g["missed"], g["slipped"], g["collision"]) == ("1", "0", "0")  # trial 49 is odd
    s = t.loc["fast_net"]
    assert (s["slipped"], s["missed"]) == ("10", "10")
    assert (g["Stayed home"], g["Final Score"], g["0.6 x success"], g["40 / Time"]) == ("0", "10.6", "0.59", "10.00")
    tex = report.detail_table(frame(), fmt="latex")
    assert r"sim\_unstable" in tex and r"\bottomrule" in tex


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_plot_summary_writes_png(tmp_path: Path) -> None:
    out = report.plot_summary(frame(), tmp_path / "sub" / "summary.png")
    assert out.exists() and out.stat().st_size > 10_000
    w, h = png_size(out)
    assert w > h > 300


def test_plot_summary_of_many_policies_stacks_its_panels(tmp_path: Path) -> None:
    many = pd.concat([frame().assign(policy=f"policy-{i}") for i in range(17)], ignore_index=True)
    w, h = png_size(report.plot_summary(many, tmp_path / "many.png"))
    assert h > w / 3 > 300  # the gates' 17 policies side by side made a 15:1 strip


def test_plot_calibration_writes_png(tmp_path: Path) -> None:
    out = report.plot_calibration(frame(), tmp_path / "cal.png")
    w, h = png_size(out)
    assert w > 300 and h > 300
    no_conf = frame().assign(confidence=np.nan)
    out2 = report.plot_calibration(no_conf, tmp_path / "cal_empty.png")
    assert png_size(out2)[0] > 0


def test_plot_summary_handles_all_failures_without_cycles(tmp_path: Path) -> None:
    df = pd.DataFrame([TrialRecord(trial_id=f"t{i}", policy="dud", suite="u", arm="ur5", seed=i,
                                   success=False, failure="no_grasp").to_row() for i in range(5)])
    assert "n/a" in report.results_table(df)
    png_size(report.plot_summary(df, tmp_path / "dud.png"))


def test_import_is_light() -> None:
    code = "import sys, graspbench.analysis.report; assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)


# --------------------------------------------------------------------------- harness errors


def with_errors() -> pd.DataFrame:
    """frame() plus good_net's t050 a harness error (no cycle) and slow_net's t050 a policy_error."""
    extra = [
        TrialRecord(trial_id="t050", policy="good_net", suite="unit", arm="ur5", seed=50, failure="error",
                    detail="scene: could not place the objects").to_row(),
        TrialRecord(trial_id="t050", policy="slow_net", suite="unit", arm="ur5", seed=50, failure="policy_error",
                    cycle_s=8.0, motion_s=7.75, perception_s=0.25).to_row(),
    ]
    return pd.concat([frame(), pd.DataFrame(extra)], ignore_index=True)


def test_results_table_counts_harness_errors_apart() -> None:
    t = pd.read_csv(io.StringIO(report.results_table(with_errors(), fmt="csv")), dtype=str).set_index("Algorithm")
    assert list(t.columns) == [*COLUMNS[1:], "Harness errors"]
    good = t.loc["good_net"]
    # the error row changes neither the rate nor the time nor the score
    assert tuple(good[["Physical Grasp", "Accuracy (%)", "Time (s)", "Final Score", "Harness errors"]]) == (
        "49/50", "98.0", "4.00", "10.6", "1")
    slow = t.loc["slow_net"]  # the policy_error is a failed attempt of slow_net
    assert tuple(slow[["Physical Grasp", "Accuracy (%)", "Time (s)", "Final Score", "Harness errors"]]) == (
        "45/51", "88.2", "8.00", expected_fs(45, 51, 8.0), "0")
    assert "Harness errors" not in report.results_table(frame())  # a clean run has no such column
    md = report.results_table(with_errors(), fmt="md")
    assert md.splitlines()[0].endswith("| 40 / Time | Harness errors |")


def test_detail_and_category_tables_count_harness_errors_apart() -> None:
    t = pd.read_csv(io.StringIO(report.detail_table(with_errors(), fmt="csv")), dtype=str).set_index("Algorithm")
    assert list(t.columns[:2]) == ["n", "Harness errors"] and "error" not in t.columns
    assert (t.loc["good_net", "n"], t.loc["good_net", "Harness errors"]) == ("50", "1")
    assert (t.loc["slow_net", "n"], t.loc["slow_net", "policy_error"], t.loc["slow_net", "Harness errors"]) == (
        "51", "1", "0")
    df = with_errors()
    df["category"] = "box"
    c = pd.read_csv(io.StringIO(report.category_table(df, fmt="csv")), dtype=str).set_index("Algorithm")
    assert (c.loc["good_net", "box"], c.loc["good_net", "Harness errors"]) == ("98% (49/50)", "1")
    assert c.loc["slow_net", "box"] == "88% (45/51)"
    assert "Harness errors" not in report.category_table(frame().assign(category="box"))
    assert list(c.index) == ["good_net", "slow_net", "fast_net"]  # ranked by success, as every table


def test_plots_with_harness_errors(tmp_path: Path) -> None:
    out = report.plot_summary(with_errors(), tmp_path / "summary.png")
    w, h = png_size(out)
    assert w > h > 300
    only_errors = pd.DataFrame([TrialRecord(trial_id=f"t{i}", policy="broken", suite="u", arm="ur5", seed=i,
                                            failure="error").to_row() for i in range(3)])
    png_size(report.plot_summary(pd.concat([frame(), only_errors], ignore_index=True), tmp_path / "b.png"))
    png_size(report.plot_calibration(with_errors(), tmp_path / "cal.png"))
    assert "0/0" in report.results_table(only_errors)


def test_unpaired_note() -> None:
    df = frame()
    assert report.unpaired_note(df) == ""
    df = df[~((df["policy"] == "fast_net") & df["trial_id"].isin(["t003", "t007"]))]
    note = report.unpaired_note(df).splitlines()
    assert note[0].startswith("2 unpaired trial(s)") and "--resume" in note[0]
    assert note[1] == "  t003: no record from fast_net (has: good_net, slow_net)"
    assert note[2].startswith("  t007: no record from fast_net")
    assert len(report.unpaired_note(df, limit=1).splitlines()) == 3  # heading, one trial, "... and 1 more"


def test_cli_table_names_bad_lines_and_unpaired_trials(tmp_path: Path) -> None:
    """`graspbench table` on a run with a corrupt middle line: the line is named (path and line
    number) and the trial it held is listed as unpaired."""
    rows = frame()
    rows = rows[rows["trial_id"].isin(["t000", "t001", "t002"])].copy()
    rows.loc[rows["success"], ["lift_m", "slip_m", "turn_deg"]] = [0.118, 0.002, 1.0]
    lines = [json.dumps({k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()})
             for r in rows.to_dict("records")]
    lines[4] = lines[4][:25]  # line 5 (t001 of fast_net, in file order) cut in the middle
    (tmp_path / "trials.jsonl").write_text("\n".join(lines) + "\n")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-m", "graspbench.cli", "table", str(tmp_path)], cwd=tmp_path,
                          capture_output=True, text=True, env=env, check=True)
    assert f"{tmp_path / 'trials.jsonl'}:5: unparsable line" in proc.stderr
    assert "1 unpaired trial(s)" in proc.stderr
    assert "  t001: no record from fast_net (has: good_net, slow_net)" in proc.stderr
    assert "| good_net |" in proc.stdout


# --------------------------------------------------------------------------- the report's figures


def test_latency_category_and_clutter_plots(tmp_path: Path) -> None:
    df = frame().assign(category=["box" if i % 2 else "can" for i in range(150)], n_objects=1,
                        approach_s=1.5, close_s=0.5, capture_s=0.1, predict_s=0.1, select_s=0.05)
    w, h = png_size(report.plot_latency(df, tmp_path / "lat.png"))
    assert w > 2 * h > 300
    w, h = png_size(report.plot_categories(df, tmp_path / "cat.png"))
    assert w > h > 300
    png_size(report.plot_categories(frame(), tmp_path / "no_cat.png"))  # no category: a note, still a PNG
    pts = report.clutter_points(df)
    assert list(pts["level"]) == [1.0, 1.0, 1.0] and list(pts["successes"]) == [30, 49, 45]
    w, h = png_size(report.plot_clutter(df, tmp_path / "clutter.png"))  # one level: one column of points
    assert w > h > 300
    lat = report.latency_table(df).set_index("policy")
    assert list(lat.index) == ORDER
    assert lat.loc["good_net", "perception (capture + predict)"] == pytest.approx(0.2)
    assert lat.loc["good_net", "mean_cycle_s"] == pytest.approx(4.0)


# --------------------------------------------------------------------------- failures that show


def with_broken() -> pd.DataFrame:
    """frame() plus 'crasher' (raises in predict on every trial) and 'nan_net' (returns NaN)."""
    rows = [TrialRecord(trial_id=f"t{i:03d}", policy="crasher", suite="unit", arm="ur5", seed=i,
                        failure="policy_error", cycle_s=0.01, perception_s=0.01,
                        detail="policy raised RuntimeError: my bug in predict" if i else "policy raised KeyError: 'x'"
                        ).to_row() for i in range(5)]
    rows += [TrialRecord(trial_id=f"t{i:03d}", policy="nan_net", suite="unit", arm="ur5", seed=i,
                         failure="invalid_prediction" if i % 2 else "policy_error", cycle_s=0.01, perception_s=0.01,
                         detail="u is NaN").to_row() for i in range(4)]
    return pd.concat([frame(), pd.DataFrame(rows)], ignore_index=True)


def test_failure_summary_names_counts_and_the_most_frequent_detail() -> None:
    lines = report.failure_summary(with_broken())
    crasher = next(ln for ln in lines if ln.startswith("crasher:"))
    assert crasher == "crasher: policy_error x5 (4 of them: policy raised RuntimeError: my bug in predict)"
    fast = next(ln for ln in lines if ln.startswith("fast_net:"))
    assert "missed x10" in fast and "slipped x10" in fast
    assert [ln.split(":")[0] for ln in lines] == ["good_net", "slow_net", "fast_net", "crasher", "nan_net"]
    assert report.failure_summary(frame()[frame()["success"]]) == []


def test_a_policy_that_never_produced_a_usable_grasp_is_warned_of() -> None:
    warnings = report.broken_policy_warnings(with_broken())
    assert len(warnings) == 2
    assert warnings[0].startswith("every one of the 5 attempts of 'crasher'") and "my bug in predict" in warnings[0]
    assert "'nan_net'" in warnings[1]
    assert report.broken_policy_warnings(frame()) == []
    harness = pd.DataFrame([TrialRecord(trial_id=f"h{i}", policy="crasher", suite="unit", arm="ur5", seed=i,
                                        failure="error", detail="harness: scene could not settle").to_row()
                            for i in range(9)])
    w = report.broken_policy_warnings(pd.concat([with_broken(), harness], ignore_index=True))
    assert w[0].startswith("every one of the 5 attempts of 'crasher'") and "policy_error" in w[0]  # not the harness's
    assert "harness" not in w[0]


def test_the_note_follows_the_confidence_asked_for() -> None:
    md = report.detail_table(frame(), fmt="md", confidence=0.9)
    assert "| 90% CI (%) |" in md and "Wilson 90% interval" in md and "95%" not in md
