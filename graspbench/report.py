"""Result tables (Markdown, CSV, LaTeX) and summary plots from a results frame.

Harness errors (``Failure.ERROR``: the harness could not run the trial) are no attempts of a
policy: the rates, times and Final Scores leave them out (see :mod:`graspbench.metrics`) and
each table shows them as a separate count, a "Harness errors" column (in the seed 000 and
per-category tables only when the results hold any, so a clean run keeps seed 000's columns).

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

from graspbench import metrics
from graspbench.record import ATTEMPT_FAILURES, Failure

FORMATS = ("md", "csv", "latex")
STYLES = ("seed000",)
NA = "n/a"
ERRORS = "Harness errors"  # the column that counts them, apart from the attempts
_NOT_GREY = (0, 1, 2, 3, 4, 5, 6, 8, 9)  # tab10 colours for failed attempts; grey marks harness errors


# --------------------------------------------------------------------------- formatting


def _fmt(x: float, digits: int) -> str:
    """Fixed-point text of a number, NA for NaN/None."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return NA
    return f"{x:.{digits}f}"


def _ranked(summary: pd.DataFrame) -> pd.DataFrame:
    """Summary rows by Final Score, best first (NaN last, ties by name)."""
    return summary.sort_values(
        ["final_score", "policy"], ascending=[False, True], na_position="last", kind="mergesort"
    ).reset_index(drop=True)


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


def _render(table: pd.DataFrame, fmt: str, text_cols: Sequence[str]) -> str:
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


def results_table(df: pd.DataFrame, style: str = "seed000", fmt: str = "md") -> str:
    """Seed 000's physical-trial table: Algorithm, Physical Grasp (k/n), Accuracy (%), Time (s),
    Final Score (physical convention), one row per policy, best Final Score first.

    n counts attempts; when any record is a harness error a last column, "Harness errors",
    counts them per policy (they are in none of the other columns).
    fmt: "md" (GitHub pipe table), "csv" or "latex" (tabular with booktabs rules).
    """
    if style not in STYLES:
        raise ValueError(f"unknown style {style!r}; use one of {STYLES}")
    s = _ranked(metrics.summarize(df))
    table = pd.DataFrame(
        {
            "Algorithm": s["policy"].astype(str),
            "Physical Grasp": s["physical_grasp"].astype(str),
            "Accuracy (%)": [_fmt(100.0 * r, 1) for r in s["success_rate"]],
            "Time (s)": [_fmt(t, 2) for t in s["mean_cycle_s"]],
            "Final Score": [_fmt(f, 1) for f in s["final_score"]],
        }
    )
    if s["errors"].any():
        table[ERRORS] = s["errors"].astype(int).astype(str)
    return _render(table, fmt, text_cols=["Algorithm"])


def detail_table(df: pd.DataFrame, fmt: str = "md", confidence: float = 0.95) -> str:
    """Per-policy detail: n (attempts), harness errors (apart from n), success % with Wilson CI,
    mean/median cycle (s), perception (ms), Final Score and the count of each failure reason of
    an attempt; same row order as :func:`results_table`."""
    s = _ranked(metrics.summarize(df, confidence=confidence))
    pct = f"{round(100 * confidence)}% CI (%)"
    table = pd.DataFrame(
        {
            "Algorithm": s["policy"].astype(str),
            "n": s["n"].astype(int).astype(str),
            ERRORS: s["errors"].astype(int).astype(str),
            "Success (%)": [_fmt(100.0 * r, 1) for r in s["success_rate"]],
            pct: [f"{_fmt(100.0 * lo, 1)}-{_fmt(100.0 * hi, 1)}" for lo, hi in zip(s["ci_lo"], s["ci_hi"])],
            "Mean cycle (s)": [_fmt(t, 2) for t in s["mean_cycle_s"]],
            "Median cycle (s)": [_fmt(t, 2) for t in s["median_cycle_s"]],
            "Motion (s)": [_fmt(t, 2) for t in s["mean_motion_s"]],
            "Perception (ms)": [_fmt(1000.0 * t, 1) for t in s["mean_perception_s"]],
            "Final Score": [_fmt(f, 1) for f in s["final_score"]],
            **{r: s[f"fail_{r}"].astype(int).astype(str) for r in ATTEMPT_FAILURES},
        }
    )
    return _render(table, fmt, text_cols=["Algorithm", pct])


def category_table(df: pd.DataFrame, fmt: str = "md") -> str:
    """Success per object category: one row per policy, "rate % (k/n)" per category (n counts
    attempts), and a "Harness errors" column per policy when the results hold any."""
    pc = metrics.per_category(df)
    errors = pc.groupby("policy", sort=True)["errors"].sum()
    pc = pc[pc["category"].astype(str) != ""]
    cats = sorted(pc["category"].unique())
    rows = []
    for policy in errors.index:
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
    return _render(table, fmt, text_cols=["Algorithm"])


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


def _new_figure(width_in: float, height_in: float):
    """A Figure bound to its own Agg canvas (no pyplot, no global backend change)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png", dpi=150)
    return out


def plot_summary(df: pd.DataFrame, path: str | os.PathLike[str], confidence: float = 0.95) -> Path:
    """PNG with (a) success rate per policy with Wilson CI bars, (b) failure reasons stacked per
    policy, (c) cycle-time distribution per policy. Policies in results-table order.

    Harness errors are in none of the rates or times: (a) adds their count below the k/n
    label over each bar, (b) stacks them last, grey and hatched, apart from the failed attempts."""
    s = _ranked(metrics.summarize(df, confidence=confidence))
    policies = list(s["policy"])
    x = np.arange(len(policies))
    fig = _new_figure(max(13.0, 1.4 * len(policies) * 3), 5.0)
    ax_a, ax_b, ax_c = fig.subplots(1, 3)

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

    timed = metrics.timed_mask(df) & metrics.attempt_mask(df)
    data = [df.loc[timed & (df["policy"].astype(str) == p), "cycle_s"].to_numpy(dtype=float) for p in policies]
    if any(d.size for d in data):
        ax_c.boxplot([d if d.size else np.array([np.nan]) for d in data], positions=x, widths=0.5,
                     showmeans=True, meanprops={"marker": "D", "markerfacecolor": "white", "markersize": 5})
    else:
        ax_c.text(0.5, 0.5, "no cycle times", ha="center", va="center", transform=ax_c.transAxes)
    ax_c.set_ylabel("cycle time home -> home (s)")
    ax_c.set_title("(c) cycle time (box: quartiles, diamond: mean)")

    for ax in (ax_a, ax_b, ax_c):
        ax.set_xticks(x)
        ax.set_xticklabels(policies, rotation=20 if len(policies) > 3 else 0, ha="right" if len(policies) > 3 else "center")
        ax.set_xlim(-0.6, len(policies) - 0.4)
        ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def plot_calibration(df: pd.DataFrame, path: str | os.PathLike[str], bins: int = 10) -> Path:
    """Reliability diagram (empirical success vs mean predicted confidence per bin, with Wilson
    CI, ECE in the legend) over a histogram of confidences. Writes a note if nothing to plot."""
    table = metrics.calibration(df, bins=bins)
    fig = _new_figure(6.5, 7.0)
    ax, ax_h = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    ax.plot([0, 1], [0, 1], ls="--", color="grey", lw=1, label="perfect calibration")
    if table.empty:
        ax.text(0.5, 0.5, "no confidence values in [0, 1]", ha="center", va="center", transform=ax.transAxes)
    else:
        ece = metrics.expected_calibration_error(table)
        policies = sorted(table["policy"].unique())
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
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("empirical success rate")
    ax.set_title("Reliability diagram")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    ax_h.set_xlabel("predicted grasp confidence")
    ax_h.set_ylabel("attempts")
    ax_h.grid(axis="y", alpha=0.3)
    return _save(fig, path)
