"""Result tables (Markdown, CSV, LaTeX) and summary plots from a results frame.

Harness errors (``Failure.ERROR``: the harness could not run the trial) are no attempts of a
policy: the rates, times and Final Scores leave them out (see :mod:`graspbench.analysis.metrics`) and
each table shows them as a separate count, a "Harness errors" column (in the Duan et al. 2025 and
per-category tables only when the results hold any, so a clean run keeps Duan et al.'s columns).

matplotlib is imported inside the plotting functions only, and they draw on an Agg canvas of
their own (``matplotlib.figure.Figure``), so importing this module stays light and plotting
never changes the caller's pyplot backend.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from graspbench._io import new_figure, save_figure
from graspbench.analysis import metrics
from graspbench.record import ATTEMPT_FAILURES, Failure

FORMATS = ("md", "csv", "latex")
STYLES = ("duan2025",)
NA = "n/a"
ERRORS = "Harness errors"  # the column that counts them, apart from the attempts
_NOT_GREY = (0, 1, 2, 3, 4, 5, 6, 8, 9)  # tab10 colours for failed attempts; grey marks harness errors


# --------------------------------------------------------------------------- formatting


def fixed(x: float, digits: int) -> str:
    """Fixed-point text of a number, NA for NaN/None."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return NA
    return f"{x:.{digits}f}"


def final_score_note(df: pd.DataFrame, confidence: float = 0.95) -> str:
    """The note every table with a Final Score carries: the ranking, what dominates the score and
    how to read it, and how many attempts its time leaves out (never moved from home)."""
    return _note(metrics.summarize(df, confidence=confidence), confidence)


def _note(s: pd.DataFrame, confidence: float) -> str:
    """:func:`final_score_note` of a :func:`metrics.summarize` frame ``s``."""
    stayed = int(s["stayed_home"].sum())
    none = [str(p) for p, n, m in zip(s["policy"], s["n"], s["moved"]) if n and not m]
    text = (f"Ranked by success rate (Wilson {round(100 * confidence)}% interval), never by Final Score. Final Score = 0.6 x success "
            "fraction + 40 / Time (s), as Duan et al. 2025 (Grasp-DSC) print it: its time term (5-10 at 4-8 s) "
            "outweighs its success term (at most 0.6), so it measures speed; read it beside the success rate. Time "
            f"and the score count only the attempts in which the arm left home: {stayed} did not (Stayed home)")
    if none:
        text += f"; {', '.join(none)} never moved (Final Score {NA})"
    return text + "."


def _with_note(text: str, note: str, fmt: str) -> str:
    """A rendered table followed by its note (md: a paragraph, latex: % comments, csv: none)."""
    if fmt == "md":
        return text + "\n" + note + "\n"
    if fmt == "latex":
        import textwrap

        return text + "".join(f"% {line}\n" for line in textwrap.wrap(note, 96))
    return text


def _fs_columns(s: pd.DataFrame) -> dict[str, list[str]]:
    """The Final Score and its two terms, as table cells (NA where no attempt moved)."""
    return {"Final Score": [fixed(f, 1) for f in s["final_score"]],
            "0.6 x success": [fixed(f, 2) for f in s["fs_success_term"]],
            "40 / Time": [fixed(f, 2) for f in s["fs_time_term"]]}


def _latex_escape(text: str) -> str:
    repl = {
        "\\": r"\textbackslash{}",
        "&": r"\&",
        "%": r"\%",
        "$": r"\$",
        "#": r"\#",
        "_": r"\_",
        "{": r"\{",
        "}": r"\}",
        "~": r"\textasciitilde{}",
        "^": r"\textasciicircum{}",
    }
    return "".join(repl.get(ch, ch) for ch in text)


def render_table(table: pd.DataFrame, fmt: str, text_cols: Sequence[str]) -> str:
    """Render a frame of strings; columns not in text_cols are right-aligned (numbers)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; use one of {FORMATS}")
    cols = list(table.columns)
    if fmt == "csv":
        return table.to_csv(index=False)
    if fmt == "md":
        def cell(s: str) -> str:
            return str(s).replace("|", r"\|")

        lines = ["| " + " | ".join(cell(c) for c in cols) + " |"]
        lines.append("|" + "|".join(":---" if c in text_cols else "---:" for c in cols) + "|")
        for row in table.itertuples(index=False):
            lines.append("| " + " | ".join(cell(v) for v in row) + " |")
        return "\n".join(lines) + "\n"
    align = "".join("l" if c in text_cols else "r" for c in cols)
    lines = [
        rf"\begin{{tabular}}{{{align}}}",
        r"\toprule",
        " & ".join(_latex_escape(str(c)) for c in cols) + r" \\",
        r"\midrule",
    ]
    for row in table.itertuples(index=False):
        lines.append(" & ".join(_latex_escape(str(v)) for v in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- tables


def _ci_cells(s: pd.DataFrame) -> list[str]:
    return [f"{fixed(100.0 * lo, 1)}-{fixed(100.0 * hi, 1)}" for lo, hi in zip(s["ci_lo"], s["ci_hi"])]


def results_table(df: pd.DataFrame, style: str = "duan2025", fmt: str = "md", note: bool = True) -> str:
    """Duan et al.'s physical-trial table, ranked by success: Algorithm, Physical Grasp (k/n),
    Accuracy (%) with its Wilson 95% interval, Time (s, mean cycle of the attempts that left
    home), Stayed home (attempts that never left home), Final Score (physical convention) and
    its two terms, one row per policy, best success rate first.

    n counts attempts; when any record is a harness error a last column, "Harness errors",
    counts them per policy (they are in none of the other columns).
    fmt: "md" (GitHub pipe table), "csv" or "latex" (tabular with booktabs rules). ``note``:
    follow an md or latex table with :func:`final_score_note`.
    """
    if style not in STYLES:
        raise ValueError(f"unknown style {style!r}; use one of {STYLES}")
    s = metrics.summarize(df)
    table = pd.DataFrame(
        {
            "Algorithm": s["policy"].astype(str),
            "Physical Grasp": s["physical_grasp"].astype(str),
            "Accuracy (%)": [fixed(100.0 * r, 1) for r in s["success_rate"]],
            "95% CI (%)": _ci_cells(s),
            "Time (s)": [fixed(t, 2) for t in s["mean_cycle_s"]],
            "Stayed home": s["stayed_home"].astype(int).astype(str),
            **_fs_columns(s),
        }
    )
    if s["errors"].any():
        table[ERRORS] = s["errors"].astype(int).astype(str)
    text = render_table(table, fmt, text_cols=["Algorithm", "95% CI (%)"])
    return _with_note(text, _note(s, 0.95), fmt) if note else text


def detail_table(df: pd.DataFrame, fmt: str = "md", confidence: float = 0.95, note: bool = True) -> str:
    """Per-policy detail, ranked by success as :func:`results_table`: n (attempts), harness
    errors (apart from n), success % with Wilson CI, the attempts that stayed home, mean/median
    cycle (s), motion (s) and perception (ms) of the attempts that left home, Final Score and its
    terms, and the count of each failure reason of an attempt. ``note`` as in results_table."""
    s = metrics.summarize(df, confidence=confidence)
    pct = f"{round(100 * confidence)}% CI (%)"
    table = pd.DataFrame(
        {
            "Algorithm": s["policy"].astype(str),
            "n": s["n"].astype(int).astype(str),
            ERRORS: s["errors"].astype(int).astype(str),
            "Success (%)": [fixed(100.0 * r, 1) for r in s["success_rate"]],
            pct: _ci_cells(s),
            "Stayed home": s["stayed_home"].astype(int).astype(str),
            "Mean cycle (s)": [fixed(t, 2) for t in s["mean_cycle_s"]],
            "Median cycle (s)": [fixed(t, 2) for t in s["median_cycle_s"]],
            "Motion (s)": [fixed(t, 2) for t in s["mean_motion_s"]],
            "Perception (ms)": [fixed(1000.0 * t, 1) for t in s["mean_perception_s"]],
            **_fs_columns(s),
            **{r: s[f"fail_{r}"].astype(int).astype(str) for r in ATTEMPT_FAILURES},
        }
    )
    text = render_table(table, fmt, text_cols=["Algorithm", pct])
    return _with_note(text, _note(s, confidence), fmt) if note else text


def failure_summary(df: pd.DataFrame, limit: int = 3, width: int = 120) -> list[str]:
    """One line per policy with failures, ranked as the tables: each reason's count, the most
    frequent first, with its most frequent detail message (up to ``limit`` reasons, details cut
    to ``width`` characters), e.g. ``my-plugin: policy_error x3 (RuntimeError: my bug)``."""
    d = metrics.failure_details(df)
    lines = []
    for policy, g in d.groupby("policy", sort=False):
        parts = []
        for r in g.head(limit).itertuples(index=False):
            detail = r.detail if len(r.detail) <= width else r.detail[: width - 3] + "..."
            same = "" if not r.detail or r.detail_count == r.count else f"{r.detail_count} of them: "
            parts.append(f"{r.failure} x{r.count}" + (f" ({same}{detail})" if r.detail else ""))
        if len(g) > limit:
            parts.append(f"{len(g) - limit} more reason(s)")
        lines.append(f"{policy}: " + "; ".join(parts))
    return lines


def broken_policy_warnings(df: pd.DataFrame) -> list[str]:
    """A one-line warning for each policy every attempt of which is a ``policy_error`` or an
    ``invalid_prediction`` (:func:`metrics.broken_policies`), naming its most frequent detail."""
    d = metrics.failure_details(df)
    out = []
    for policy in metrics.broken_policies(df):
        mine = d[(d["policy"] == policy) & d["failure"].isin(metrics.BROKEN_POLICY_FAILURES)]
        top, n = mine.iloc[0], int(mine["count"].sum())
        detail = f": {top['detail'][:160]}" if top["detail"] else ""
        out.append(f"every one of the {n} attempts of {policy!r} is a policy_error or an invalid_prediction: the "
                   f"policy does not work (most often {top['failure']}{detail})")
    return out


def category_table(df: pd.DataFrame, fmt: str = "md") -> str:
    """Success per object category: one row per policy (ranked by success as the results table),
    "rate % (k/n)" per category (n counts attempts), and a "Harness errors" column per policy
    when the results hold any."""
    pc = metrics.per_category(df)
    errors = pc.groupby("policy", sort=True)["errors"].sum()
    pc = pc[pc["category"].astype(str) != ""]
    cats = sorted(pc["category"].unique())
    rows = []
    for policy in [p for p in metrics.summarize(df)["policy"] if p in errors.index]:
        g = pc[pc["policy"] == policy]
        row = {"Algorithm": policy}
        for c in cats:
            hit = g[g["category"] == c]
            n = 0 if hit.empty else int(hit["n"].iloc[0])
            k = 0 if hit.empty else int(hit["successes"].iloc[0])
            row[c] = "-" if n == 0 else f"{100.0 * k / n:.0f}% ({k}/{n})"
        row[ERRORS] = str(int(errors[policy]))
        rows.append(row)
    cols = ["Algorithm", *cats, *([ERRORS] if errors.any() else [])]
    table = pd.DataFrame(rows, columns=["Algorithm", *cats, ERRORS])[cols]
    return render_table(table, fmt, text_cols=["Algorithm"])


def unpaired_note(df: pd.DataFrame, policies: Sequence[str] | None = None, limit: int = 10) -> str:
    """One line per unpaired trial (a policy has its record, another lacks it), up to ``limit``,
    after a heading; "" when every trial is paired. See :func:`metrics.unpaired_trials`."""
    u = metrics.unpaired_trials(df, policies)
    if u.empty:
        return ""
    lines = [f"{len(u)} unpaired trial(s): a policy lacks the record (lost or left out as malformed); "
             "graspbench run --resume runs them again"]
    for r in u.head(limit).itertuples(index=False):
        lines.append(f"  {r.trial_id}: no record from {', '.join(r.lacks)} (has: {', '.join(r.has) or '-'})")
    if len(u) > limit:
        lines.append(f"  ... and {len(u) - limit} more")
    return "\n".join(lines)


# --------------------------------------------------------------------------- plots


#: the most policies whose summary panels stand side by side; with more they stand one above the other
_SIDE_BY_SIDE = 6


def plot_summary(df: pd.DataFrame, path: str | os.PathLike[str], confidence: float = 0.95) -> Path:
    """PNG with (a) success rate per policy with Wilson CI bars, (b) failure reasons stacked per
    policy, (c) cycle-time distribution per policy. Policies in results-table order; more than
    six put the three panels one above the other.

    Harness errors are in none of the rates or times: (a) adds their count below the k/n
    label over each bar, (b) stacks them last, grey and hatched, apart from the failed attempts."""
    s = metrics.summarize(df, confidence=confidence)
    policies = list(s["policy"])
    x = np.arange(len(policies))
    if len(policies) <= _SIDE_BY_SIDE:
        fig = new_figure(max(13.0, 1.4 * len(policies) * 3), 5.0)
        ax_a, ax_b, ax_c = fig.subplots(1, 3)
    else:  # one panel above the other, each as wide as its bars need
        fig = new_figure(max(13.0, 0.9 * len(policies)), 14.0)
        ax_a, ax_b, ax_c = fig.subplots(3, 1)

    rate = np.nan_to_num(100.0 * s["success_rate"].to_numpy())  # a policy with no attempt: no bar
    yerr = np.nan_to_num(np.vstack([rate - 100.0 * s["ci_lo"].to_numpy(), 100.0 * s["ci_hi"].to_numpy() - rate]))
    ax_a.bar(x, rate, color="tab:blue", alpha=0.8)
    ax_a.errorbar(x, rate, yerr=yerr, fmt="none", ecolor="black", capsize=4, lw=1.2)
    tops = np.where(np.isfinite(s["ci_hi"].to_numpy()), 100.0 * s["ci_hi"].to_numpy(), rate)
    for xi, top, label, errs in zip(x, tops, s["physical_grasp"], s["errors"]):
        text = label if not errs else f"{label}\n+{int(errs)} harness error{'s' if errs > 1 else ''}"
        ax_a.text(xi, top + 1.5, text, ha="center", va="bottom", fontsize=9)
    ax_a.set_ylim(0, 118 if s["errors"].any() else 110)
    ax_a.set_ylabel("success rate (%)")
    ax_a.set_title(f"(a) success with {round(100 * confidence)}% Wilson CI")

    bottom = np.zeros(len(policies))
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    drawn = 0
    for i, reason in enumerate(ATTEMPT_FAILURES):
        counts = s[f"fail_{reason}"].to_numpy(dtype=float)
        if counts.sum() == 0:
            continue
        ax_b.bar(x, counts, bottom=bottom, label=reason, color=cmap(_NOT_GREY[i % len(_NOT_GREY)]))
        bottom += counts
        drawn += 1
    errors = s["errors"].to_numpy(dtype=float)
    if errors.sum():
        ax_b.bar(x, errors, bottom=bottom, label=f"{Failure.ERROR.value} (harness; not an attempt)",
                 color="lightgrey", edgecolor="dimgrey", hatch="//")
        bottom += errors
        drawn += 1
    if drawn:
        ax_b.legend(fontsize=8, loc="upper right")
        ax_b.set_ylim(0, max(1.0, bottom.max()) * 1.35)
    else:
        ax_b.text(0.5, 0.5, "no failures", ha="center", va="center", transform=ax_b.transAxes)
    ax_b.set_ylabel("failed attempts (+ harness errors)" if errors.sum() else "failed attempts")
    ax_b.set_title("(b) failure reasons")

    timed = metrics.moved_mask(df) & metrics.attempt_mask(df)
    data = [df.loc[timed & (df["policy"].astype(str) == p), "cycle_s"].to_numpy(dtype=float) for p in policies]
    if any(d.size for d in data):
        ax_c.boxplot([d if d.size else np.array([np.nan]) for d in data], positions=x, widths=0.5,
                     showmeans=True, meanprops={"marker": "D", "markerfacecolor": "white", "markersize": 5})
    else:
        ax_c.text(0.5, 0.5, "no cycle times", ha="center", va="center", transform=ax_c.transAxes)
    ax_c.set_ylabel("cycle time home -> home (s)")
    ax_c.set_title("(c) cycle time of the attempts that left home")

    for ax in (ax_a, ax_b, ax_c):
        ax.set_xticks(x)
        ax.set_xticklabels(policies, rotation=20 if len(policies) > 3 else 0, ha="right" if len(policies) > 3 else "center")
        ax.set_xlim(-0.6, len(policies) - 0.4)
        ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def plot_calibration(df: pd.DataFrame, path: str | os.PathLike[str], bins: int = 10) -> Path:
    """Reliability diagram (empirical success vs mean predicted confidence per bin, with Wilson
    CI, ECE in the legend) over a histogram of confidences. Writes a note if nothing to plot."""
    table = metrics.calibration(df, bins=bins)
    fig = new_figure(6.5, 7.0)
    ax, ax_h = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    ax.plot([0, 1], [0, 1], ls="--", color="grey", lw=1, label="perfect calibration")
    if table.empty:
        ax.text(0.5, 0.5, "no confidence values in [0, 1]", ha="center", va="center", transform=ax.transAxes)
    else:
        ece = metrics.expected_calibration_error(table)
        policies = [p for p in metrics.summarize(df)["policy"] if p in set(table["policy"])]
        width = (1.0 / bins) / max(1, len(policies))
        for i, p in enumerate(policies):
            t = table[(table["policy"] == p) & (table["n"] > 0)]
            yerr = np.vstack([t["success_rate"] - t["ci_lo"], t["ci_hi"] - t["success_rate"]])
            colour = f"C{i % 10}"
            errs = int(table.loc[table["policy"] == p, "errors"].iloc[0])
            note = f", {errs} harness error{'s' if errs > 1 else ''} left out" if errs else ""
            ax.errorbar(t["mean_confidence"], t["success_rate"], yerr=yerr, marker="o", capsize=3,
                        color=colour, elinewidth=0.8, label=f"{p} (ECE {ece[p]:.3f}, n={int(t['n'].sum())}{note})")
            full = table[table["policy"] == p]
            ax_h.bar(full["bin_lo"] + (i + 0.5) * width, full["n"], width=width, color=colour, label=p)
    ax.set_xlim(-0.02, 1.02)  # a point at confidence 1 stays in view
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("empirical success rate")
    ax.set_title("Reliability diagram")
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="outside lower center")  # off the points
    ax.grid(alpha=0.3)
    ax_h.set_xlabel("predicted grasp confidence")
    ax_h.set_ylabel("attempts")
    ax_h.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


#: The latency stack of :func:`plot_latency`: (label, record columns summed, measured where).
LATENCY_PARTS = (
    ("perception (capture + predict)", ("capture_s", "predict_s"), "host"),
    ("candidate selection", ("select_s",), "host"),
    ("approach", ("approach_s",), "simulated"),
    ("close", ("close_s",), "simulated"),
    ("lift", ("lift_s",), "simulated"),
    ("hold", ("hold_s",), "simulated"),
    ("place", ("place_s",), "simulated"),
    ("return home", ("return_s",), "simulated"),
)


def latency_table(df: pd.DataFrame) -> pd.DataFrame:
    """Mean seconds per :data:`LATENCY_PARTS` part, one row per policy (results-table order),
    over the policy's attempts in which the arm left home (as the tables' mean cycle): the parts
    of a row add up to its ``mean_cycle_s``. Columns: policy, the part labels, mean_cycle_s."""
    order = list(metrics.summarize(df)["policy"])
    timed = metrics.moved_mask(df) & metrics.attempt_mask(df)
    rows = []
    for p in order:
        t = df[timed & (df["policy"].astype(str) == p)]
        row = {"policy": p}
        for label, cols, _ in LATENCY_PARTS:
            row[label] = float(sum(t[c].astype(float) for c in cols).mean()) if len(t) else math.nan
        row["mean_cycle_s"] = float(t["cycle_s"].mean()) if len(t) else math.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=["policy", *[p[0] for p in LATENCY_PARTS], "mean_cycle_s"])


def plot_latency(df: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """PNG of the mean cycle per policy split into its parts (:data:`LATENCY_PARTS`), stacked:
    (a) the whole cycle in seconds, (b) the host-measured parts alone in milliseconds (too short
    to see in (a)). Capture, predict and select are measured on the host; the stage durations
    are simulated time (``motion_s``)."""
    t = latency_table(df)
    policies = list(t["policy"])
    y = np.arange(len(policies))
    fig = new_figure(12.0, 2.6 + 0.55 * max(1, len(policies)))
    ax_a, ax_b = fig.subplots(1, 2, width_ratios=[3, 2])
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    for ax, parts, scale in ((ax_a, LATENCY_PARTS, 1.0),
                             (ax_b, [p for p in LATENCY_PARTS if p[2] == "host"], 1000.0)):
        left = np.zeros(len(policies))
        for label, _, where in parts:
            i = [p[0] for p in LATENCY_PARTS].index(label)
            w = np.nan_to_num(scale * t[label].to_numpy(dtype=float))
            ax.barh(y, w, left=left, color=cmap(i % 10), label=f"{label} ({where})",
                    hatch="//" if where == "host" else None, edgecolor="white", lw=0.5)
            left += w
        for yi, total in zip(y, left):
            ax.text(total, yi, f" {total:.2f}" if scale == 1.0 else f" {total:.1f}", va="center", fontsize=8)
        ax.set_yticks(y)
        ax.set_yticklabels(policies)
        ax.invert_yaxis()
        ax.set_xlim(0, max(1e-3, left.max()) * 1.18)
        ax.grid(axis="x", alpha=0.3)
    ax_a.set_xlabel("mean cycle home -> home (s)")
    ax_a.set_title("(a) cycle per stage (host-measured hatched, the stages simulated)")
    ax_a.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=4)
    ax_b.set_xlabel("host-measured time (ms)")
    ax_b.set_title("(b) perception and selection (host)")
    ax_b.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1)
    return save_figure(fig, path)


def _policy_colours(policies: Sequence[str]) -> dict[str, str]:
    """A policy's colour in every per-policy plot: its place in name order, as
    :func:`plot_calibration` colours them."""
    return {p: f"C{i % 10}" for i, p in enumerate(sorted(policies))}


def plot_categories(df: pd.DataFrame, path: str | os.PathLike[str], confidence: float = 0.95) -> Path:
    """PNG of the success rate per object category (grouped bars, one per policy, in
    results-table order) with Wilson intervals; n (attempts) under each category name.
    Records without a category are left out; writes a note when none has one."""
    pc = metrics.per_category(df, confidence=confidence)
    pc = pc[(pc["category"].astype(str) != "") & (pc["n"] > 0)]
    order = [p for p in metrics.summarize(df, confidence=confidence)["policy"] if p in set(pc["policy"])]
    cats = sorted(pc["category"].unique())
    fig = new_figure(min(14.0, max(7.0, 3.0 + len(cats) * (0.5 + 0.3 * len(order)))), 4.8)
    ax = fig.subplots()
    if not cats:
        ax.text(0.5, 0.5, "no record names an object category", ha="center", va="center", transform=ax.transAxes)
        return save_figure(fig, path)
    x = np.arange(len(cats))
    width = 0.8 / max(1, len(order))
    colour = _policy_colours(order)
    for i, p in enumerate(order):
        g = pc[pc["policy"] == p].set_index("category").reindex(cats)
        rate = 100.0 * g["success_rate"].to_numpy(dtype=float)
        lo = 100.0 * g["ci_lo"].to_numpy(dtype=float)
        hi = 100.0 * g["ci_hi"].to_numpy(dtype=float)
        xi = x - 0.4 + (i + 0.5) * width
        ax.bar(xi, np.nan_to_num(rate), width=width * 0.95, color=colour[p], label=p)
        ax.errorbar(xi, rate, yerr=np.nan_to_num(np.vstack([rate - lo, hi - rate])), fmt="none", ecolor="black",
                    capsize=2, lw=0.8)
    n = pc.groupby("category")["n"].max().reindex(cats)
    ax.set_xticks(x)
    ax.set_xticklabels([f"{c}\n(n={int(k)})" for c, k in zip(cats, n)], fontsize=9)
    ax.set_ylim(0, 110)
    ax.set_ylabel("success rate (%)")
    ax.set_title(f"Success per object category ({round(100 * confidence)}% Wilson CI; n: attempts per policy, at most)")
    ax.legend(fontsize=8, ncol=min(4, max(1, len(order))), loc="upper center", bbox_to_anchor=(0.5, -0.18))
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def clutter_points(df: pd.DataFrame, by: str = "suite", confidence: float = 0.95) -> pd.DataFrame:
    """One row per (policy, ``by`` group): the clutter level, success k/n with Wilson CI.

    The clutter level is the records' ``n_objects`` (the objects in the trial's scene): its
    mean over the group's attempts as ``level``, and ``level_min``/``level_max`` (a suite
    draws a range, e.g. 3-5). Harness errors are left out, as in every rate.
    """
    metrics.require_columns(df, ["policy", by, "n_objects", "success", "failure"])
    att = df[metrics.attempt_mask(df)]
    rows = []
    for (policy, group), g in att.groupby([att["policy"].astype(str), att[by].astype(str)], sort=True):
        n, k = len(g), int(g["success"].astype(bool).sum())
        lo, hi = metrics.wilson_interval(k, n, confidence)
        lv = g["n_objects"].astype(float)
        rows.append({"policy": policy, by: group, "level": float(lv.mean()), "level_min": int(lv.min()),
                     "level_max": int(lv.max()), "n": n, "successes": k, "success_rate": k / n, "ci_lo": lo,
                     "ci_hi": hi})
    return pd.DataFrame(rows, columns=["policy", by, "level", "level_min", "level_max", "n", "successes",
                                       "success_rate", "ci_lo", "ci_hi"])


def plot_clutter(df: pd.DataFrame, path: str | os.PathLike[str], by: str = "suite", confidence: float = 0.95) -> Path:
    """PNG of success rate against clutter level (:func:`clutter_points`): a point per policy
    and ``by`` group (a run's suite) with its Wilson interval, a policy's points joined in order
    of level; with a single level it is one column of points. Policies are offset a little
    sideways so that their intervals do not overlap."""
    pts = clutter_points(df, by=by, confidence=confidence)
    order = [p for p in metrics.summarize(df, confidence=confidence)["policy"] if p in set(pts["policy"])]
    fig = new_figure(7.5, 4.8)
    ax = fig.subplots()
    if pts.empty:
        ax.text(0.5, 0.5, "no attempts", ha="center", va="center", transform=ax.transAxes)
        return save_figure(fig, path)
    levels = sorted(pts["level"].unique())
    span = (max(levels) - min(levels)) or 1.0
    step = 0.012 * span * (len(levels) > 1) + 0.04 * (len(levels) == 1)
    colour = _policy_colours(order)
    for i, p in enumerate(order):
        g = pts[pts["policy"] == p].sort_values("level")
        x = g["level"].to_numpy() + (i - (len(order) - 1) / 2) * step
        rate = 100.0 * g["success_rate"].to_numpy()
        yerr = np.vstack([rate - 100.0 * g["ci_lo"].to_numpy(), 100.0 * g["ci_hi"].to_numpy() - rate])
        ax.errorbar(x, rate, yerr=yerr, marker="o", capsize=3, color=colour[p], label=p, lw=1.2)
    groups = pts.drop_duplicates(by).sort_values("level")
    ax.set_xticks(levels)
    ax.set_xticklabels([_level_label(groups[groups["level"] == lv]) for lv in levels], fontsize=8)
    pad = 0.15 * span if len(levels) > 1 else 0.5
    ax.set_xlim(min(levels) - pad, max(levels) + pad)
    ax.set_ylim(-2, 105)
    ax.set_xlabel("clutter level: objects in the scene (suite)")
    ax.set_ylabel("success rate (%)")
    ax.set_title(f"Success against clutter ({round(100 * confidence)}% Wilson CI)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def _level_label(groups: pd.DataFrame) -> str:
    """Tick text of one clutter level: its object count (a range when drawn) and the suites."""
    r = groups.iloc[0]
    count = f"{r['level_min']}" if r["level_min"] == r["level_max"] else f"{r['level_min']}-{r['level_max']}"
    return count + "\n" + "\n".join(str(s) for s in groups.iloc[:, 1])
