"""Metrics: Duan et al. 2025 Final Scores, Wilson CI, exact McNemar, summaries, GSR/DR, calibration."""

from __future__ import annotations

import math
from fractions import Fraction
from math import comb

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from graspbench.analysis import metrics
from graspbench.analysis.metrics import final_score, mcnemar_exact, wilson_interval
from graspbench.record import FAILURE_REASONS, Failure, TrialRecord

# Duan et al.'s printed tables, as the paper's data: (table, method, accuracy, time, printed FS).
# Table 2: accuracy in %, time = inference in ms. Tables 4/5: "k/n" physical grasps, mean cycle s.
DUAN2025 = [
    ("2", "Multi-grasp", 86.4, 25.7, 53.4),
    ("2", "GraspNet", 90.5, 24.4, 55.9),
    ("2", "ROI-GD", 92.3, 40.1, 56.4),
    ("2", "GRPN", 88.7, 189.6, 53.4),
    ("2", "Multilevel CNNs", 95.3, 6.5, 58.6),
    ("2", "GK-Net", 96.9, 41.7, 59.1),
    ("2", "GPWRG", 94.4, 12.9, 59.7),
    ("2", "GGS-CNN", 95.5, 43.5, 58.2),
    ("2", "Confinet + BEM", 92.3, 18.7, 57.5),
    ("2", "FANet-CPU", 95.3, 25.6, 58.7),
    ("2", "UPG", 93.7, 21.1, 58.1),
    ("2", "Faster R-CNN + CBAM", 94.6, 42.9, 57.7),
    ("2", "Grasp-DSC", 96.6, 14.4, 60.7),
    ("4", "UPG", "91/100", 4.83, 8.8),
    ("4", "Faster R-CNN + CBAM", "94/100", 4.96, 8.6),
    ("4", "Grasp-DSC", "98/100", 4.08, 10.4),
    ("5", "UPG", "96/100", 4.83, 8.9),
    ("5", "Faster R-CNN + CBAM", "90/100", 4.98, 8.6),
    ("5", "Grasp-DSC", "94/100", 4.09, 10.3),
]
ERRATUM = ("2", "Multilevel CNNs")  # printed 58.6; 0.6 * 95.3 + 40 / 6.5 = 63.33


def duan2025_score(table: str, accuracy, time: float) -> float:
    if table == "2":
        return final_score(accuracy, time, "dataset")
    k, n = map(int, accuracy.split("/"))
    return final_score(k / n, time, "physical")


@pytest.mark.parametrize("table,method,accuracy,time,printed", DUAN2025, ids=[f"T{r[0]}-{r[1]}" for r in DUAN2025])
def test_duan2025_final_scores(table: str, method: str, accuracy, time: float, printed: float) -> None:
    fs = round(duan2025_score(table, accuracy, time), 1)
    if (table, method) == ERRATUM:
        assert fs == 63.3
        assert fs != printed
    else:
        assert fs == printed


def test_duan2025_eighteen_of_nineteen_reproduce() -> None:
    ok = [round(duan2025_score(t, a, s), 1) == p for t, _, a, s, p in DUAN2025]
    assert len(ok) == 19 and sum(ok) == 18
    assert [m for (t, m, *_), good in zip(DUAN2025, ok) if not good] == ["Multilevel CNNs"]


def test_final_score_formula_and_validation() -> None:
    assert final_score(0.98, 4.08, "physical") == pytest.approx(0.6 * 0.98 + 40 / 4.08)
    assert final_score(96.6, 14.4, "dataset") == pytest.approx(0.6 * 96.6 + 40 / 14.4)
    with pytest.raises(ValueError, match="convention"):
        final_score(0.9, 4.0, "robot")
    with pytest.raises(ValueError, match="fraction"):
        final_score(98.0, 4.08, "physical")  # percent given to the physical convention
    with pytest.raises(ValueError, match="percent"):
        final_score(180.0, 10.0, "dataset")
    for bad_time in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="time"):
            final_score(0.9, bad_time, "physical")
    with pytest.raises(ValueError, match="accuracy"):
        final_score(-0.1, 4.0, "physical")
    with pytest.raises(ValueError, match="accuracy"):
        final_score(math.nan, 4.0, "physical")


# --------------------------------------------------------------------------- Wilson


def test_wilson_known_value() -> None:
    lo, hi = wilson_interval(98, 100)
    assert lo == pytest.approx(0.9300, abs=1e-4)
    assert hi == pytest.approx(0.9945, abs=1e-4)


@pytest.mark.parametrize("k,n", [(1, 7), (98, 100), (50, 100), (382, 400), (3, 1000)])
def test_wilson_bounds_solve_the_score_equation(k: int, n: int) -> None:
    # The Wilson bounds are the p with |p_hat - p| = z * sqrt(p (1 - p) / n).
    z = stats.norm.ppf(0.975)
    for p in wilson_interval(k, n):
        assert abs(k / n - p) == pytest.approx(z * math.sqrt(p * (1 - p) / n), rel=1e-9)
    lo, hi = wilson_interval(k, n)
    assert lo < k / n < hi


def test_wilson_edges_and_confidence() -> None:
    n = 10
    z2 = stats.norm.ppf(0.975) ** 2
    assert wilson_interval(0, n) == (0.0, pytest.approx(z2 / (n + z2)))
    assert wilson_interval(n, n) == (pytest.approx(n / (n + z2)), 1.0)
    lo95, hi95 = wilson_interval(7, 20, 0.95)
    lo99, hi99 = wilson_interval(7, 20, 0.99)
    assert lo99 < lo95 and hi99 > hi95
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    for k, nn in [(-1, 5), (6, 5)]:
        with pytest.raises(ValueError):
            wilson_interval(k, nn)
    with pytest.raises(ValueError):
        wilson_interval(1, 2, confidence=1.0)


# --------------------------------------------------------------------------- McNemar


def paired(b01: int, b10: int, both: int = 3, neither: int = 2) -> tuple[np.ndarray, np.ndarray]:
    a = [False] * b01 + [True] * b10 + [True] * both + [False] * neither
    b = [True] * b01 + [False] * b10 + [True] * both + [False] * neither
    return np.array(a), np.array(b)


@pytest.mark.parametrize(
    "b01,b10,p",
    [
        (1, 6, Fraction(2 * (comb(7, 0) + comb(7, 1)), 2**7)),  # 16/128 = 0.125
        (0, 5, Fraction(2, 2**5)),  # 0.0625
        (6, 1, Fraction(16, 128)),  # symmetric
        (2, 10, Fraction(2 * (1 + 12 + 66), 2**12)),
        (3, 3, Fraction(1)),  # 2 * 42/64 > 1 -> capped at 1
        (0, 0, Fraction(1)),  # no discordant pair
    ],
)
def test_mcnemar_hand_computed(b01: int, b10: int, p: Fraction) -> None:
    a, b = paired(b01, b10)
    r = mcnemar_exact(a, b)
    assert (r["b01"], r["b10"], r["n"]) == (b01, b10, len(a))
    assert r["p_value"] == pytest.approx(float(p), rel=1e-12)


def test_mcnemar_matches_scipy_binomtest() -> None:
    rng = np.random.default_rng(3)
    a = rng.random(300) < 0.8
    b = rng.random(300) < 0.7
    r = mcnemar_exact(a, b)
    ref = stats.binomtest(r["b01"], r["b01"] + r["b10"], 0.5).pvalue
    assert r["p_value"] == pytest.approx(ref, rel=1e-9)
    assert mcnemar_exact([1, 0, 1], [0, 0, 1])["b10"] == 1  # 0/1 ints accepted


def test_mcnemar_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="length"):
        mcnemar_exact([True, False], [True])
    with pytest.raises(ValueError, match="booleans"):
        mcnemar_exact([0.5, 1.0], [1.0, 0.0])


# --------------------------------------------------------------------------- frames


def row(trial: str, policy: str, success: bool, failure: str = "", **kw) -> dict:
    base = TrialRecord(trial_id=trial, policy=policy, suite="unit", arm="ur5", seed=0,
                       success=success, failure="" if success else (failure or "missed")).to_row()
    base.update(kw)
    return base


def synthetic() -> pd.DataFrame:
    rows = []
    for i in range(50):  # policy a: 49/50, cycle 4.0 s (3.8 motion + 0.2 perception)
        ok = i != 7
        rows.append(row(f"t{i}", "a", ok, "slipped", cycle_s=4.0, motion_s=3.8, perception_s=0.2,
                        category="box" if i < 20 else "cup"))
    cycles_b = [3.0, 3.2, 3.4, 3.6, 3.8, 4.0, 4.2, 4.4, 4.6]
    for i in range(10):  # policy b: 7/10; trial 9 is a no_grasp without a cycle
        fail = {2: "missed", 5: "unreachable", 9: "no_grasp"}.get(i, "")
        rows.append(row(f"t{i}", "b", not fail, fail, cycle_s=cycles_b[i] if i < 9 else 0.0,
                        motion_s=cycles_b[i] - 0.1 if i < 9 else 0.0, perception_s=0.1,
                        category="box" if i < 4 else "cup"))
    return pd.DataFrame(rows)


def test_summarize_synthetic() -> None:
    s = metrics.summarize(synthetic()).set_index("policy")
    assert list(metrics.summarize(synthetic()).columns) == metrics.SUMMARY_COLUMNS
    a, b = s.loc["a"], s.loc["b"]
    assert (a["n"], a["successes"], a["physical_grasp"]) == (50, 49, "49/50")
    assert a["success_rate"] == pytest.approx(0.98)
    assert (a["ci_lo"], a["ci_hi"]) == pytest.approx(wilson_interval(49, 50))
    assert a["mean_cycle_s"] == pytest.approx(4.0) and a["median_cycle_s"] == pytest.approx(4.0)
    assert a["mean_motion_s"] == pytest.approx(3.8) and a["mean_perception_s"] == pytest.approx(0.2)
    assert a["final_score"] == pytest.approx(0.6 * 0.98 + 40 / 4.0)
    assert a["fail_slipped"] == 1 and sum(a[f"fail_{r}"] for r in FAILURE_REASONS) == 1
    # b: the untimed no_grasp attempt is left out of the time means.
    assert (b["n"], b["successes"], b["physical_grasp"]) == (10, 7, "7/10")
    assert b["mean_cycle_s"] == pytest.approx(np.mean([3.0 + 0.2 * i for i in range(9)]))
    assert b["median_cycle_s"] == pytest.approx(3.8)
    assert b["final_score"] == pytest.approx(0.6 * 0.7 + 40 / b["mean_cycle_s"])
    assert (b["fail_missed"], b["fail_unreachable"], b["fail_no_grasp"], b["fail_slipped"]) == (1, 1, 1, 0)


def test_summary_is_ranked_by_success_never_by_final_score() -> None:
    s = metrics.summarize(synthetic())
    assert list(s["policy"]) == ["a", "b"]  # 98% before 70%, although b's Final Score is the higher
    assert s.loc[1, "final_score"] > s.loc[0, "final_score"]
    fast = pd.DataFrame([row(f"t{i}", "fast", False, "missed", cycle_s=1.0, motion_s=0.9, perception_s=0.1)
                         for i in range(10)])
    s = metrics.summarize(pd.concat([synthetic(), fast], ignore_index=True))
    assert list(s["policy"]) == ["a", "b", "fast"] and s["final_score"].idxmax() == 2


def test_instant_failures_leave_the_time_and_final_score_alone() -> None:
    base = metrics.summarize(synthetic()).set_index("policy").loc["a"]
    instant = [row(f"x{i}", "a", False, f, cycle_s=0.05, motion_s=0.0, perception_s=0.05)
               for i, f in enumerate(["no_grasp", "invalid_prediction", "unreachable", "policy_error"])]
    s = metrics.summarize(pd.concat([synthetic(), pd.DataFrame(instant)], ignore_index=True)).set_index("policy").loc["a"]
    assert (s["n"], s["moved"], s["stayed_home"]) == (54, 50, 4)
    assert s["mean_cycle_s"] == base["mean_cycle_s"] == pytest.approx(4.0)
    assert s["fs_time_term"] == pytest.approx(40 / 4.0) and s["fs_success_term"] == pytest.approx(0.6 * 49 / 54)
    assert s["final_score"] == pytest.approx(s["fs_success_term"] + s["fs_time_term"])
    assert s["final_score"] < base["final_score"]  # failing at home lowers the score, never raises it
    never = metrics.summarize(pd.DataFrame(instant)).iloc[0]
    assert (never["n"], never["moved"], never["stayed_home"]) == (4, 0, 4)
    assert math.isnan(never["final_score"]) and math.isnan(never["fs_time_term"]) and math.isnan(never["mean_cycle_s"])


def test_failure_details_and_broken_policies() -> None:
    df = pd.concat([synthetic(), pd.DataFrame(
        [row(f"t{i}", "c", False, "policy_error", detail="policy raised ValueError: bad" if i < 3 else "other")
         for i in range(4)] + [row("t9", "c", False, "invalid_prediction", detail="")])], ignore_index=True)
    d = metrics.failure_details(df)
    c = d[d["policy"] == "c"].reset_index(drop=True)
    assert list(c["failure"]) == ["policy_error", "invalid_prediction"]
    assert (c.loc[0, "count"], c.loc[0, "detail"], c.loc[0, "detail_count"]) == (4, "policy raised ValueError: bad", 3)
    assert (c.loc[1, "count"], c.loc[1, "detail"], c.loc[1, "detail_count"]) == (1, "", 0)
    assert metrics.broken_policies(df) == ["c"]
    harness = pd.DataFrame([row("t0", "h", False, "error"), row("t1", "h", False, "policy_error")])
    assert metrics.broken_policies(harness) == ["h"]  # the harness error is no attempt
    assert metrics.broken_policies(pd.DataFrame([row("t0", "h", False, "error")])) == []


def test_summarize_no_cycle_gives_nan_score_and_rejects_unknown_reason() -> None:
    df = pd.DataFrame([row("t0", "p", False, "no_grasp"), row("t1", "p", False, "policy_error"),
                       row("t2", "p", False, "error")])
    s = metrics.summarize(df)
    assert s.loc[0, "n"] == 2 and s.loc[0, "successes"] == 0 and s.loc[0, "errors"] == 1
    assert math.isnan(s.loc[0, "final_score"]) and math.isnan(s.loc[0, "mean_cycle_s"])
    bad = pd.DataFrame([row("t0", "p", False, "gremlins")])
    with pytest.raises(ValueError, match="gremlins"):
        metrics.summarize(bad)
    with pytest.raises(KeyError, match="cycle_s"):
        metrics.summarize(df.drop(columns=["cycle_s"]))


def test_per_category() -> None:
    pc = metrics.per_category(synthetic()).set_index(["policy", "category"])
    assert pc.loc[("a", "box"), "n"] == 20 and pc.loc[("a", "box"), "successes"] == 19
    assert pc.loc[("a", "cup"), "success_rate"] == 1.0
    assert pc.loc[("b", "box"), "successes"] == 3 and pc.loc[("b", "box"), "n"] == 4
    assert pc.loc[("b", "cup"), "success_rate"] == pytest.approx(4 / 6)
    assert pc["n"].sum() == 60


def clutter_frame() -> pd.DataFrame:
    rows = []

    def round_(policy: str, trial: str, placed: int, outcomes: list[str]) -> None:
        for att, o in enumerate(outcomes):
            rows.append(row(trial, policy, o == "S", "" if o == "S" else o, mode="clutter", attempt=att,
                            n_objects=placed))

    # policy v: r1 5 placed, S S missed S S S (5/6); r2 5 placed, S missed slipped (1/3);
    # r3 4 placed, S then the planner finds nothing (no_grasp is not an attempt: 1/1).
    round_("v", "r1", 5, ["S", "S", "missed", "S", "S", "S"])
    round_("v", "r2", 5, ["S", "missed", "slipped"])
    round_("v", "r3", 4, ["S", "no_grasp"])
    round_("w", "r1", 5, ["collision", "missed"])
    rows.append(row("single0", "v", True, cycle_s=4.0))  # single mode: ignored
    return pd.DataFrame(rows)


def test_clutter_gsr_dr_hand_made() -> None:
    c = metrics.clutter_metrics(clutter_frame()).set_index("policy")
    v = c.loc["v"]
    assert (v["rounds"], v["attempts"], v["successes"], v["no_grasp"], v["objects_placed"]) == (3, 10, 7, 1, 14)
    assert v["gsr"] == pytest.approx(100 * 7 / 10)
    assert v["dr"] == pytest.approx(100 * 7 / 14)
    gsr_rounds = [100 * 5 / 6, 100 * 1 / 3, 100 * 1 / 1]
    dr_rounds = [100 * 5 / 5, 100 * 1 / 5, 100 * 1 / 4]
    assert v["gsr_mean"] == pytest.approx(np.mean(gsr_rounds))
    assert v["gsr_std"] == pytest.approx(np.std(gsr_rounds, ddof=1))
    assert v["dr_mean"] == pytest.approx(np.mean(dr_rounds))
    assert v["dr_std"] == pytest.approx(np.std(dr_rounds, ddof=1))
    w = c.loc["w"]
    assert (w["gsr"], w["dr"], w["attempts"], w["objects_placed"]) == (0.0, 0.0, 2, 5)
    assert math.isnan(w["gsr_std"])  # one round: no spread


def test_clutter_empty_and_inconsistent() -> None:
    out = metrics.clutter_metrics(synthetic())
    assert out.empty and list(out.columns) == metrics.CLUTTER_COLUMNS
    bad = pd.DataFrame([row("r", "p", True, mode="clutter", attempt=a, n_objects=1) for a in range(2)])
    with pytest.raises(ValueError, match="more objects"):
        metrics.clutter_metrics(bad)


def test_calibration_bins_and_ece() -> None:
    confs = [0.05, 0.05, 0.55, 0.55, 0.55, 0.55, 0.95, 0.95, 1.0, math.nan]
    succ = [False, False, True, False, True, False, True, True, True, False]
    df = pd.DataFrame([row(f"t{i}", "p", s, confidence=c) for i, (c, s) in enumerate(zip(confs, succ))])
    df = pd.concat([df, pd.DataFrame([row("t0", "logit", True, confidence=3.2)])], ignore_index=True)
    with pytest.warns(UserWarning, match="logit"):
        t = metrics.calibration(df, bins=10)
    assert set(t["policy"]) == {"p"} and len(t) == 10
    t = t.set_index("bin")
    assert t["n"].sum() == 9  # NaN confidence left out
    assert (t.loc[0, "n"], t.loc[0, "successes"]) == (2, 0)
    assert (t.loc[5, "n"], t.loc[5, "success_rate"]) == (4, 0.5)
    assert (t.loc[9, "n"], t.loc[9, "successes"]) == (3, 3)  # confidence 1.0 lands in the last bin
    assert t.loc[9, "mean_confidence"] == pytest.approx((0.95 + 0.95 + 1.0) / 3)
    assert t.loc[3, "n"] == 0 and math.isnan(t.loc[3, "success_rate"])
    assert (t.loc[9, "bin_lo"], t.loc[9, "bin_hi"]) == pytest.approx((0.9, 1.0))
    ece = metrics.expected_calibration_error(t.reset_index())
    expect = (2 * abs(0 - 0.05) + 4 * abs(0.5 - 0.55) + 3 * abs(1 - (2.9 / 3))) / 9
    assert ece["p"] == pytest.approx(expect)
    with pytest.raises(ValueError):
        metrics.calibration(df, bins=0)


def test_paired_comparison() -> None:
    rows = []
    a_out = [True] * 8 + [False] * 2 + [True]  # 11 trials for a
    b_out = [True] * 3 + [False] * 5 + [True] * 2  # 10 trials for b (t10 only a ran)
    for i, s in enumerate(a_out):
        rows.append(row(f"t{i}", "a", s))
    for i, s in enumerate(b_out):
        rows.append(row(f"t{i}", "b", s))
    rows.append(row("t0", "b", False))  # duplicate: the first (success) wins
    r = metrics.paired_comparison(pd.DataFrame(rows), "a", "b")
    # a wins t3..t7 (b10 = 5), b wins t8, t9 (b01 = 2)
    assert (r["b01"], r["b10"], r["n"]) == (2, 5, 10)
    assert r["p_value"] == pytest.approx(2 * sum(comb(7, i) for i in range(3)) / 2**7)
    assert (r["unpaired_a"], r["unpaired_b"]) == (1, 0)
    assert r["rate_a"] == pytest.approx(0.8) and r["rate_b"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="no records"):
        metrics.paired_comparison(pd.DataFrame(rows), "a", "zzz")
    with pytest.raises(ValueError, match="share no trial"):
        metrics.paired_comparison(pd.DataFrame([row("x", "a", True), row("y", "b", True)]), "a", "b")


# --------------------------------------------------------------------------- harness errors vs policy faults


def with_extra(failure: str, cycle_s: float) -> pd.DataFrame:
    """synthetic() plus one more failed row of policy a (trial t50)."""
    extra = row("t50", "a", False, failure, cycle_s=cycle_s, motion_s=cycle_s - 0.2, perception_s=0.2,
                category="cup")
    return pd.concat([synthetic(), pd.DataFrame([extra])], ignore_index=True)


def test_harness_error_is_not_an_attempt() -> None:
    base = metrics.summarize(synthetic()).set_index("policy").loc["a"]
    s = metrics.summarize(with_extra(Failure.ERROR, 40.0)).set_index("policy").loc["a"]
    assert (s["n"], s["errors"], s["successes"], s["physical_grasp"]) == (50, 1, 49, "49/50")
    assert s["success_rate"] == base["success_rate"] == pytest.approx(0.98)
    assert s["mean_cycle_s"] == base["mean_cycle_s"] == pytest.approx(4.0)
    assert s["final_score"] == base["final_score"]
    assert (s["ci_lo"], s["ci_hi"]) == (base["ci_lo"], base["ci_hi"])
    assert s["fail_error"] == 1


@pytest.mark.parametrize("failure", [Failure.POLICY_ERROR, Failure.TIMEOUT])
def test_policy_error_and_timeout_are_failed_attempts(failure: Failure) -> None:
    s = metrics.summarize(with_extra(failure, 40.0)).set_index("policy").loc["a"]
    assert (s["n"], s["errors"], s["successes"], s["physical_grasp"]) == (51, 0, 49, "49/51")
    assert s["success_rate"] == pytest.approx(49 / 51)
    assert s["mean_cycle_s"] == pytest.approx((50 * 4.0 + 40.0) / 51)
    assert s["final_score"] == pytest.approx(0.6 * 49 / 51 + 40 / s["mean_cycle_s"])
    assert s[f"fail_{failure.value}"] == 1


def test_invalid_prediction_stays_a_failed_attempt() -> None:
    s = metrics.summarize(with_extra(Failure.INVALID_PREDICTION, 0.3)).set_index("policy").loc["a"]
    assert (s["n"], s["errors"], s["fail_invalid_prediction"]) == (51, 0, 1)


def test_only_harness_errors_give_no_rate() -> None:
    df = pd.DataFrame([row(f"t{i}", "p", False, "error", cycle_s=1.0) for i in range(3)])
    s = metrics.summarize(df).iloc[0]
    assert (s["n"], s["errors"], s["physical_grasp"]) == (0, 3, "0/0")
    assert math.isnan(s["success_rate"]) and math.isnan(s["final_score"]) and math.isnan(s["mean_cycle_s"])


def test_per_category_counts_errors_apart() -> None:
    pc = metrics.per_category(with_extra(Failure.ERROR, 4.0)).set_index(["policy", "category"])
    cup = pc.loc[("a", "cup")]
    assert (cup["n"], cup["errors"], cup["successes"], cup["success_rate"]) == (30, 1, 30, 1.0)
    pc = metrics.per_category(with_extra(Failure.POLICY_ERROR, 4.0)).set_index(["policy", "category"])
    assert (pc.loc[("a", "cup"), "n"], pc.loc[("a", "cup"), "errors"]) == (31, 0)


def test_clutter_round_with_harness_error_left_out() -> None:
    df = clutter_frame()
    extra = [row("r4", "v", True, mode="clutter", attempt=0, n_objects=5),
             row("r4", "v", False, "error", mode="clutter", attempt=1, n_objects=5)]
    c = metrics.clutter_metrics(pd.concat([df, pd.DataFrame(extra)], ignore_index=True)).set_index("policy")
    base = metrics.clutter_metrics(df).set_index("policy")
    v = c.loc["v"]
    assert (v["rounds"], v["errors"], v["error_rounds"]) == (3, 1, 1)
    for col in ("attempts", "successes", "objects_placed", "gsr", "dr", "gsr_mean", "dr_mean"):
        assert v[col] == base.loc["v", col], col
    assert (c.loc["w", "errors"], c.loc["w", "error_rounds"]) == (0, 0)
    # a policy_error is an attempt of the round
    pe = [row("r5", "v", False, "policy_error", mode="clutter", attempt=0, n_objects=3)]
    c = metrics.clutter_metrics(pd.concat([df, pd.DataFrame(pe)], ignore_index=True)).set_index("policy")
    assert (c.loc["v", "rounds"], c.loc["v", "attempts"], c.loc["v", "errors"]) == (4, 11, 0)


def test_calibration_leaves_out_harness_errors() -> None:
    rows = [row(f"t{i}", "p", i % 2 == 0, confidence=0.55) for i in range(4)]
    rows.append(row("t9", "p", False, "error", confidence=0.55))
    t = metrics.calibration(pd.DataFrame(rows), bins=10).set_index("bin")
    assert (t.loc[5, "n"], t.loc[5, "successes"]) == (4, 2)
    assert set(t["errors"]) == {1}


def test_paired_comparison_drops_pairs_with_a_harness_error() -> None:
    rows = []
    for i in range(6):
        rows.append(row(f"t{i}", "a", True))
        rows.append(row(f"t{i}", "b", i < 3))
    rows[1] = row("t0", "b", False, "error")  # b's t0: a harness error, the pair is dropped
    rows[10] = row("t5", "a", False, "policy_error")  # a's t5: a failed attempt, the pair is kept
    r = metrics.paired_comparison(pd.DataFrame(rows), "a", "b")
    assert (r["n"], r["error_pairs"], r["unpaired_a"], r["unpaired_b"]) == (5, 1, 0, 0)
    # kept: t1..t4 a wins t3, t4; t5 both fail
    assert (r["b10"], r["b01"]) == (2, 0)
    assert r["rate_b"] == pytest.approx(2 / 5) and r["rate_a"] == pytest.approx(4 / 5)
    only_err = pd.DataFrame([row("t0", "a", True), row("t0", "b", False, "error")])
    with pytest.raises(ValueError, match="harness errors"):
        metrics.paired_comparison(only_err, "a", "b")


def test_unpaired_trials_lists_who_lacks_what() -> None:
    rows = [row(f"t{i}", p, True) for i in range(4) for p in ("a", "b", "c")]
    rows = [r for r in rows if not (r["trial_id"] == "t1" and r["policy"] == "b")
            and not (r["trial_id"] == "t3" and r["policy"] in ("a", "c"))]
    u = metrics.unpaired_trials(pd.DataFrame(rows))
    assert list(u.columns) == metrics.UNPAIRED_COLUMNS
    assert u["trial_id"].tolist() == ["t1", "t3"]
    assert u.iloc[0]["has"] == ("a", "c") and u.iloc[0]["lacks"] == ("b",)
    assert u.iloc[1]["has"] == ("b",) and u.iloc[1]["lacks"] == ("a", "c")
    complete = pd.DataFrame([row(f"t{i}", p, True) for i in range(2) for p in ("a", "b")])
    assert metrics.unpaired_trials(complete).empty
    assert metrics.unpaired_trials(complete, policies=["a", "b", "d"])["lacks"].tolist() == [("d",), ("d",)]
