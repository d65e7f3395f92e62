"""Metrics over trial records: success rate with Wilson CI, Final Score, McNemar, GSR/DR, calibration.

All functions take the DataFrame of :func:`graspbench.running.store.load` (or any frame with the
columns they name). Times are in seconds unless a name says otherwise.

Attempts and harness errors: a record whose failure is ``Failure.ERROR`` (the harness could not
run the trial) is no attempt of the policy. It is left out of every rate, time and Final Score
and counted apart (an ``errors`` column in each table; McNemar drops the pairs it touches).
Every other failure, ``policy_error`` and ``timeout`` included, is a failed attempt.

Timing convention: the mean cycle of a policy is taken over its attempts in which the arm left
home (``motion_s`` > 0 s, :func:`moved_mask`), successful or not: a failed grasp costs robot
time too. An attempt that never moved (no grasp, an invalid or unreachable prediction, a policy
that raised) has a cycle of perception time alone; it is counted apart (``stayed_home``), so
that failing before the arm moves cannot shorten a policy's time or raise its Final Score.

Ranking: policies rank by success rate (:func:`ranked`), never by Final Score. Duan et al.'s Final
Score, 0.6 x success fraction + 40 / cycle (s), is reported with its two terms because its time
term (40 / 4-8 s = 5-10) outweighs its success term (at most 0.6): it measures speed.
"""

from __future__ import annotations

import math
import warnings
from statistics import NormalDist
from typing import Any, Sequence

import numpy as np
import pandas as pd

from graspbench.record import FAILURE_REASONS, HARNESS_FAILURES, Failure

CONVENTIONS = ("physical", "dataset")


# --------------------------------------------------------------------------- scalar statistics


def _z(confidence: float) -> float:
    """Two-sided standard-normal quantile for a confidence level in (0, 1)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (lo, hi) for k successes in n Bernoulli trials.

    Returns (nan, nan) for n == 0 (no trials, no information).
    """
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return (math.nan, math.nan)
    z = _z(confidence)
    p = k / n
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z / (1.0 + z2n) * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def final_score(accuracy: float, time: float, convention: str) -> float:
    """Duan et al.'s Final Score, FS = 0.6 * accuracy + 40 / time, in one of its two unit conventions.

    - ``"physical"`` (Duan et al. 2025 Tables 4-5): accuracy is the success fraction in [0, 1], time the
      mean cycle in seconds (home -> home).
    - ``"dataset"`` (Duan et al. 2025 Table 2): accuracy in percent [0, 100], time the inference in ms.
    """
    if convention not in CONVENTIONS:
        raise ValueError(f"unknown convention {convention!r}; use one of {CONVENTIONS}")
    accuracy = float(accuracy)
    time = float(time)
    if not math.isfinite(accuracy) or accuracy < 0.0:
        raise ValueError(f"accuracy must be finite and >= 0, got {accuracy}")
    if not math.isfinite(time) or time <= 0.0:
        raise ValueError(f"time must be finite and > 0, got {time}")
    if convention == "physical" and accuracy > 1.0:
        raise ValueError(
            f"physical convention takes a success fraction in [0, 1], got {accuracy} "
            "(a percentage? use convention='dataset' or divide by 100)"
        )
    if convention == "dataset" and accuracy > 100.0:
        raise ValueError(f"dataset convention takes accuracy in percent [0, 100], got {accuracy}")
    return 0.6 * accuracy + 40.0 / time


def _as_bool_array(x: Sequence[Any] | np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional")
    if arr.dtype == bool:
        return arr
    if arr.size and not np.isin(arr, [0, 1]).all():
        raise ValueError(f"{name} must hold booleans (or 0/1), got values {np.unique(arr)[:5]}")
    return arr.astype(bool)


def _binom_cdf_half(k: int, n: int) -> float:
    """P[X <= k] for X ~ Binomial(n, 1/2), exactly (integer arithmetic)."""
    return sum(math.comb(n, i) for i in range(k + 1)) / (1 << n)


def mcnemar_exact(a_success: Sequence[Any] | np.ndarray, b_success: Sequence[Any] | np.ndarray) -> dict:
    """Exact two-sided McNemar test on paired outcomes (index i is the same trial for a and b).

    Returns ``{"b01", "b10", "n", "p_value"}`` with b01 = a failed and b succeeded,
    b10 = a succeeded and b failed, n = number of pairs,
    p = min(1, 2 * BinomCDF(min(b01, b10); b01 + b10, 1/2)) and p = 1 with no discordant pair.
    """
    a = _as_bool_array(a_success, "a_success")
    b = _as_bool_array(b_success, "b_success")
    if a.shape != b.shape:
        raise ValueError(f"paired arrays differ in length: {a.size} vs {b.size}")
    b01 = int(np.count_nonzero(~a & b))
    b10 = int(np.count_nonzero(a & ~b))
    m = b01 + b10
    p = 1.0 if m == 0 else min(1.0, 2.0 * _binom_cdf_half(min(b01, b10), m))
    return {"b01": b01, "b10": b10, "n": int(a.size), "p_value": p}


# --------------------------------------------------------------------------- frame helpers


def require_columns(df: pd.DataFrame, cols: Sequence[str]) -> None:
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise KeyError(f"results frame lacks column(s) {missing}")


def _success(df: pd.DataFrame) -> pd.Series:
    """The success column as bool, refusing missing values."""
    s = df["success"]
    if s.isna().any():
        raise ValueError("success column has missing values")
    return s.astype(bool)


def harness_error_mask(df: pd.DataFrame) -> pd.Series:
    """Boolean mask of the rows the harness could not run (failure in HARNESS_FAILURES)."""
    return df["failure"].astype(str).isin(HARNESS_FAILURES)


def attempt_mask(df: pd.DataFrame) -> pd.Series:
    """Boolean mask of the rows that are attempts of their policy (all but harness errors)."""
    return ~harness_error_mask(df)


def moved_mask(df: pd.DataFrame) -> pd.Series:
    """Boolean mask of the rows in which the arm left home (``motion_s`` finite and > 0 s) and
    whose cycle is recorded (``cycle_s`` finite and > 0 s): the rows every time figure is over."""
    c = pd.to_numeric(df["cycle_s"], errors="coerce")
    m = pd.to_numeric(df["motion_s"], errors="coerce")
    return np.isfinite(c) & (c > 0) & np.isfinite(m) & (m > 0)


def _check_failures(df: pd.DataFrame) -> None:
    bad = sorted(set(df["failure"].astype(str)) - {""} - set(FAILURE_REASONS))
    if bad:
        raise ValueError(f"unknown failure reason(s) {bad}; expected one of {FAILURE_REASONS}")


SUMMARY_COLUMNS = [
    "policy",
    "n",
    "errors",
    "successes",
    "success_rate",
    "ci_lo",
    "ci_hi",
    "physical_grasp",
    "moved",
    "stayed_home",
    "mean_cycle_s",
    "median_cycle_s",
    "mean_motion_s",
    "mean_perception_s",
    "final_score",
    "fs_success_term",
    "fs_time_term",
    *[f"fail_{r}" for r in FAILURE_REASONS],
]


def summarize(df: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """One row per policy, ranked (:func:`ranked`): counts, rate + Wilson CI, times, Final
    Score and its terms, failures.

    ``n`` is the policy's attempts (records that are not harness errors), ``errors`` its
    harness errors, left out of everything else; ``success_rate`` = successes / n. ``moved``
    counts the attempts in which the arm left home (:func:`moved_mask`), ``stayed_home`` the
    others; the time means (s) are over the moved attempts only. ``final_score`` is Duan et al.'s
    (physical convention: success fraction, mean cycle in s) = ``fs_success_term`` (0.6 x
    fraction) + ``fs_time_term`` (40 / mean cycle); all three are NaN when no attempt moved.
    ``fail_<reason>`` counts each failure reason (``fail_error`` equals ``errors``).
    """
    require_columns(df, ["policy", "success", "failure", "cycle_s", "motion_s", "perception_s"])
    _check_failures(df)
    succ = _success(df).to_numpy()
    attempt = attempt_mask(df).to_numpy()
    moved = moved_mask(df).to_numpy() & attempt
    rows = []
    for policy in sorted(df["policy"].astype(str).unique()):
        mine = (df["policy"].astype(str) == policy).to_numpy()
        m = mine & attempt
        n = int(m.sum())
        k = int(succ[m].sum())
        lo, hi = wilson_interval(k, n, confidence)
        t = df[mine & moved]
        mean_cycle = float(t["cycle_s"].mean()) if len(t) else math.nan
        rate = k / n if n else math.nan
        score = final_score(rate, mean_cycle, "physical") if len(t) else math.nan
        row = {
            "policy": policy,
            "n": n,
            "errors": int((mine & ~attempt).sum()),
            "successes": k,
            "success_rate": rate,
            "ci_lo": lo,
            "ci_hi": hi,
            "physical_grasp": f"{k}/{n}",
            "moved": len(t),
            "stayed_home": n - len(t),
            "mean_cycle_s": mean_cycle,
            "median_cycle_s": float(t["cycle_s"].median()) if len(t) else math.nan,
            "mean_motion_s": float(t["motion_s"].mean()) if len(t) else math.nan,
            "mean_perception_s": float(t["perception_s"].mean()) if len(t) else math.nan,
            "final_score": score,
            "fs_success_term": 0.6 * rate if len(t) else math.nan,
            "fs_time_term": 40.0 / mean_cycle if len(t) else math.nan,
        }
        failures = df.loc[mine, "failure"].astype(str)
        for reason in FAILURE_REASONS:
            row[f"fail_{reason}"] = int((failures == reason).sum())
        rows.append(row)
    out = pd.DataFrame(rows, columns=SUMMARY_COLUMNS)
    for c in ["n", "errors", "successes", "moved", "stayed_home", *[f"fail_{r}" for r in FAILURE_REASONS]]:
        out[c] = out[c].astype("int64")
    return ranked(out)


def ranked(summary: pd.DataFrame) -> pd.DataFrame:
    """Summary rows ranked by success: success rate, then the Wilson interval's lower bound (the
    larger sample first on equal rates), best first; a policy with no attempt last; ties by name.
    The Final Score never ranks."""
    return summary.sort_values(
        ["success_rate", "ci_lo", "policy"], ascending=[False, False, True], na_position="last", kind="mergesort"
    ).reset_index(drop=True)


FAILURE_DETAIL_COLUMNS = ["policy", "failure", "count", "detail", "detail_count"]


def failure_details(df: pd.DataFrame) -> pd.DataFrame:
    """Each policy's failures by reason, most frequent first, with the reason's most frequent
    ``detail`` message (and how many records carry it): one row per (policy, reason), policies
    in :func:`ranked` order. Harness errors are included (reason ``error``)."""
    require_columns(df, ["policy", "success", "failure", "detail"])
    order = list(summarize(df)["policy"])  # ranked
    failed = df[~_success(df)]
    rows = []
    for policy in order:
        mine = failed[failed["policy"].astype(str) == policy]
        counts = mine["failure"].astype(str).value_counts()
        for reason in sorted(counts.index, key=lambda r: (-int(counts[r]), r)):
            details = mine.loc[mine["failure"].astype(str) == reason, "detail"].fillna("").astype(str)
            top = details.value_counts()
            top = top[top.index != ""]
            rows.append({"policy": policy, "failure": reason, "count": int(counts[reason]),
                         "detail": str(top.index[0]) if len(top) else "",
                         "detail_count": int(top.iloc[0]) if len(top) else 0})
    return pd.DataFrame(rows, columns=FAILURE_DETAIL_COLUMNS)


#: Failures that mean the policy itself did not work (its code raised, or what it returned was
#: no grasp a trial can use): a policy with nothing else is most likely broken.
BROKEN_POLICY_FAILURES = (Failure.POLICY_ERROR.value, Failure.INVALID_PREDICTION.value)


def broken_policies(df: pd.DataFrame) -> list[str]:
    """The policies every one of whose attempts failed with a :data:`BROKEN_POLICY_FAILURES`
    reason (at least one attempt), in name order."""
    require_columns(df, ["policy", "failure"])
    att = df[attempt_mask(df)]
    out = []
    for policy, g in att.groupby(att["policy"].astype(str), sort=True):
        if len(g) and g["failure"].astype(str).isin(BROKEN_POLICY_FAILURES).all():
            out.append(str(policy))
    return out


CATEGORY_COLUMNS = ["policy", "category", "n", "errors", "successes", "success_rate", "ci_lo", "ci_hi"]


def per_category(df: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Long table, one row per (policy, category): n (attempts), errors (harness errors, left
    out of the rate), successes, success_rate, ci_lo, ci_hi.

    Pivot for a policy x category grid: ``per_category(df).pivot(index="policy",
    columns="category", values="success_rate")``.
    """
    require_columns(df, ["policy", "category", "success", "failure"])
    g = (
        pd.DataFrame({"policy": df["policy"].astype(str), "category": df["category"].astype(str),
                      "s": _success(df) & attempt_mask(df), "a": attempt_mask(df), "e": harness_error_mask(df)})
        .groupby(["policy", "category"], sort=True)
        .agg(n=("a", "sum"), k=("s", "sum"), e=("e", "sum"))
        .reset_index()
    )
    rows = []
    for r in g.itertuples(index=False):
        n, k = int(r.n), int(r.k)
        lo, hi = wilson_interval(k, n, confidence)
        rows.append(
            {"policy": r.policy, "category": r.category, "n": n, "errors": int(r.e), "successes": k,
             "success_rate": k / n if n else math.nan, "ci_lo": lo, "ci_hi": hi}
        )
    return pd.DataFrame(rows, columns=CATEGORY_COLUMNS)


CLUTTER_COLUMNS = [
    "policy",
    "rounds",
    "attempts",
    "successes",
    "no_grasp",
    "errors",
    "error_rounds",
    "objects_placed",
    "gsr",
    "dr",
    "gsr_mean",
    "gsr_std",
    "dr_mean",
    "dr_std",
]


def clutter_metrics(df: pd.DataFrame) -> pd.DataFrame:
    """VGN/GIGA clutter-removal metrics per policy over rows with mode == "clutter".

    A round is one trial_id (per policy); ``n_objects`` is the objects placed in that round,
    taken once per round (its maximum over the round's rows).
    - gsr = 100 * successes / attempts, pooled over rounds. As in VGN, a ``no_grasp`` row (the
      planner returned nothing, which ends the round) is not an attempt; ``no_grasp`` counts them.
    - dr = 100 * successes / objects placed, pooled over rounds.
    - gsr_mean/gsr_std and dr_mean/dr_std: the same per round, mean and sample std (ddof=1)
      over rounds (a round without attempts has no GSR and is left out of gsr_mean/std).
    - A round in which the harness failed (an ``error`` row) was cut short by the harness, not
      the policy: the whole round is left out of every figure above; ``errors`` counts such
      rows and ``error_rounds`` such rounds. ``rounds`` counts the rounds kept.
    Empty frame (with these columns) when there are no clutter rows.
    """
    require_columns(df, ["policy", "mode", "trial_id", "success", "failure", "n_objects"])
    c = df[df["mode"].astype(str) == "clutter"]
    if c.empty:
        return pd.DataFrame(columns=CLUTTER_COLUMNS)
    failure = c["failure"].astype(str)
    c = c.assign(
        _succ=_success(c).astype(int),
        _att=((failure != Failure.NO_GRASP.value) & attempt_mask(c)).astype(int),
        _ng=(failure == Failure.NO_GRASP.value).astype(int),
        _err=harness_error_mask(c).astype(int),
    )
    all_rounds = (
        c.groupby(["policy", "trial_id"], sort=True)
        .agg(succ=("_succ", "sum"), att=("_att", "sum"), ng=("_ng", "sum"), err=("_err", "sum"),
             placed=("n_objects", "max"))
        .reset_index()
    )
    all_rounds["err_round"] = (all_rounds["err"] > 0).astype(int)
    errs = all_rounds.groupby("policy", sort=True).agg(errors=("err", "sum"), error_rounds=("err_round", "sum"))
    rounds = all_rounds[all_rounds["err"] == 0].copy()
    if (rounds["placed"] <= 0).any():
        raise ValueError("a clutter round has n_objects <= 0")
    if (rounds["succ"] > rounds["placed"]).any():
        raise ValueError("a clutter round removed more objects than it placed (check n_objects)")
    rounds["gsr"] = 100.0 * rounds["succ"] / rounds["att"].where(rounds["att"] > 0)
    rounds["dr"] = 100.0 * rounds["succ"] / rounds["placed"]
    rows = []
    for policy, e in errs.iterrows():
        r = rounds[rounds["policy"] == policy]
        att, succ, placed = int(r["att"].sum()), int(r["succ"].sum()), int(r["placed"].sum())
        gsr_r = r["gsr"].dropna()
        rows.append(
            {
                "policy": policy,
                "rounds": len(r),
                "attempts": att,
                "successes": succ,
                "no_grasp": int(r["ng"].sum()),
                "errors": int(e["errors"]),
                "error_rounds": int(e["error_rounds"]),
                "objects_placed": placed,
                "gsr": 100.0 * succ / att if att else math.nan,
                "dr": 100.0 * succ / placed if placed else math.nan,
                "gsr_mean": float(gsr_r.mean()) if len(gsr_r) else math.nan,
                "gsr_std": float(gsr_r.std(ddof=1)) if len(gsr_r) > 1 else math.nan,
                "dr_mean": float(r["dr"].mean()) if len(r) else math.nan,
                "dr_std": float(r["dr"].std(ddof=1)) if len(r) > 1 else math.nan,
            }
        )
    return pd.DataFrame(rows, columns=CLUTTER_COLUMNS)


CALIBRATION_COLUMNS = [
    "policy",
    "errors",
    "bin",
    "bin_lo",
    "bin_hi",
    "n",
    "successes",
    "mean_confidence",
    "success_rate",
    "ci_lo",
    "ci_hi",
]


def calibration(df: pd.DataFrame, bins: int = 10, confidence: float = 0.95) -> pd.DataFrame:
    """Reliability table: per policy, equal-width confidence bins on [0, 1] vs empirical success.

    Rows with NaN confidence and harness errors are left out (``errors``: the policy's
    harness-error count, the same on each of its rows); a policy whose confidences leave
    [0, 1] is not a probability and is skipped with a warning. Every bin gets a row
    (n = 0 -> NaN rates).
    """
    require_columns(df, ["policy", "confidence", "success", "failure"])
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    edges = np.linspace(0.0, 1.0, bins + 1)
    conf_all = pd.to_numeric(df["confidence"], errors="coerce").to_numpy(dtype=float)
    succ_all = _success(df).to_numpy()
    pol_all = df["policy"].astype(str).to_numpy()
    err_all = harness_error_mask(df).to_numpy()
    rows = []
    for policy in sorted(set(pol_all)):
        errors = int(((pol_all == policy) & err_all).sum())
        m = (pol_all == policy) & np.isfinite(conf_all) & ~err_all
        conf, succ = conf_all[m], succ_all[m]
        if conf.size == 0:
            continue
        if conf.min() < 0.0 or conf.max() > 1.0:
            warnings.warn(
                f"calibration: policy {policy!r} has confidences outside [0, 1] "
                f"({conf.min():.3g}..{conf.max():.3g}); skipped",
                stacklevel=2,
            )
            continue
        # Bin b holds bin_lo <= c < bin_hi (the last bin also holds c == 1), by the same edges
        # that are reported, so a confidence equal to an edge lands where the table says.
        idx = np.minimum(np.searchsorted(edges, conf, side="right") - 1, bins - 1)
        for b in range(bins):
            sel = idx == b
            n, k = int(sel.sum()), int(succ[sel].sum())
            lo, hi = wilson_interval(k, n, confidence)
            rows.append(
                {
                    "policy": policy,
                    "errors": errors,
                    "bin": b,
                    "bin_lo": float(edges[b]),
                    "bin_hi": float(edges[b + 1]),
                    "n": n,
                    "successes": k,
                    "mean_confidence": float(conf[sel].mean()) if n else math.nan,
                    "success_rate": k / n if n else math.nan,
                    "ci_lo": lo,
                    "ci_hi": hi,
                }
            )
    return pd.DataFrame(rows, columns=CALIBRATION_COLUMNS)


def expected_calibration_error(table: pd.DataFrame) -> pd.Series:
    """ECE per policy from a :func:`calibration` table: sum_b n_b / N * |success_b - conf_b|."""
    t = table[table["n"] > 0]
    gap = (t["success_rate"] - t["mean_confidence"]).abs() * t["n"]
    return gap.groupby(t["policy"]).sum() / t.groupby("policy")["n"].sum()


def paired_comparison(df: pd.DataFrame, policy_a: str, policy_b: str) -> dict:
    """Paired McNemar comparison of two policies on the trials both ran.

    Rows align on (trial_id, attempt); the first record of a duplicated key is used. A pair
    with a harness ``error`` on either side says nothing about either policy and is dropped
    (``error_pairs`` counts them). Returns the :func:`mcnemar_exact` dict (``n`` = pairs kept)
    plus ``policy_a``, ``policy_b``, ``rate_a``, ``rate_b`` (on the pairs kept),
    ``error_pairs`` and ``unpaired_a``/``unpaired_b`` (trials only one policy ran).
    In clutter mode attempts after the first differ in scene state between policies, so
    pairing them is approximate; a warning says so.
    """
    require_columns(df, ["policy", "trial_id", "attempt", "success", "failure"])
    if policy_a == policy_b:
        raise ValueError("compare two different policies")
    key = ["trial_id", "attempt"]
    sides = []
    for p in (policy_a, policy_b):
        d = df[df["policy"].astype(str) == p]
        if d.empty:
            raise ValueError(f"no records for policy {p!r}")
        if "mode" in d.columns and (d["mode"].astype(str) == "clutter").any():
            warnings.warn("paired_comparison: clutter attempts beyond the first are not truly paired", stacklevel=2)
        d = d.drop_duplicates(subset=key, keep="first")
        sides.append(pd.DataFrame({"trial_id": d["trial_id"].astype(str), "attempt": d["attempt"].astype(int),
                                   "s": _success(d).to_numpy(), "e": harness_error_mask(d).to_numpy()}))
    a, b = sides
    both = a.merge(b, on=key, how="inner", suffixes=("_a", "_b"))
    if both.empty:
        raise ValueError(f"{policy_a!r} and {policy_b!r} share no trial")
    j = both[~(both["e_a"] | both["e_b"])]
    if j.empty:
        raise ValueError(f"{policy_a!r} and {policy_b!r} share no trial free of harness errors "
                         f"({len(both)} shared, all with an error on one side)")
    res = mcnemar_exact(j["s_a"].to_numpy(), j["s_b"].to_numpy())
    res.update(
        policy_a=policy_a,
        policy_b=policy_b,
        rate_a=float(j["s_a"].mean()),
        rate_b=float(j["s_b"].mean()),
        error_pairs=len(both) - len(j),
        unpaired_a=len(a) - len(both),
        unpaired_b=len(b) - len(both),
    )
    return res


UNPAIRED_COLUMNS = ["trial_id", "has", "lacks"]


def unpaired_trials(df: pd.DataFrame, policies: Sequence[str] | None = None) -> pd.DataFrame:
    """The trials that some policy has a record of and another lacks, one row per trial_id.

    ``policies`` defaults to every policy in ``df`` (pass a run's configured policies to also
    catch one with no record left). ``has`` and ``lacks`` are tuples of policy names. A trial
    goes missing when its record was lost or left out as malformed (see
    :func:`graspbench.running.store.load`); ``graspbench run --resume`` runs it again.
    """
    require_columns(df, ["policy", "trial_id"])
    names = sorted(set(df["policy"].astype(str)) if policies is None else set(policies))
    have = df.groupby(df["trial_id"].astype(str), sort=True)["policy"].agg(lambda p: set(p.astype(str)))
    rows = []
    for tid, present in have.items():
        lacks = tuple(p for p in names if p not in present)
        if lacks:
            rows.append({"trial_id": tid, "has": tuple(p for p in names if p in present), "lacks": lacks})
    return pd.DataFrame(rows, columns=UNPAIRED_COLUMNS)
