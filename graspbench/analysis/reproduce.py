"""``graspbench reproduce NAME``: a source paper's table rerun in graspbench, beside the published figures.

A :class:`Reproduction` says how graspbench reruns one table of :mod:`graspbench.analysis.published`:
the suite each of its conditions runs on (a *part*: one run of the normal runner, in its own
folder ``OUT/<part>/``), which graspbench policy stands for each of the paper's rows (None where
graspbench has not built the method: the row shows the published figures and "not built in
graspbench yet", never a stand-in), the default number of trials, whether the hold is kept, and
the one line of what differs from the paper's protocol. Every table also runs the four baselines
(:data:`BASELINES`) as reference rows with no published column.

Protocol settings of each table live in suite files, not in overrides applied here:
``duan2025-table4`` / ``duan2025-table5`` (``scenes/``) are ur5-wrist-single's / ur5-wrist-multi's
scenes with ``hold_s`` = 0 (Duan et al. time one grasp home -> home and judges grasp-and-place, so
no 2 s hold: the trial then holds for one physics step); the other tables run shipped suites
unchanged or, for Weng et al.'s per-object rows, ``weng-cascade-table3`` narrowed to one object per part
(written to ``OUT/suites/``). The existing suites are never changed.

The printed table (``--format md|csv|latex``, also written to ``OUT/table.md``/``.csv``/``.tex``)
has, per row: the paper's method, k/n, success %, its Wilson 95% interval, time and Final Score
where the paper prints them; then graspbench's policy, k/n, success %, Wilson 95% interval, mean
cycle time (s) and Final Score (physical convention) where the paper has one.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import pandas as pd

from graspbench.renamed import renamed_hint
from graspbench.analysis.published import TABLES, PublishedRow, PublishedTable
from graspbench.errors import GraspbenchError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The reference rows every reproduced table runs (no published column).
BASELINES = ("oracle", "centroid-pca", "antipodal-depth", "random")
FORMATS = {"md": "table.md", "csv": "table.csv", "latex": "table.tex"}
NOT_BUILT = "not built in graspbench yet"


class ReproduceError(GraspbenchError, ValueError):
    """A reproduce command that names something no table holds; the message is one line."""


@dataclass(frozen=True)
class Part:
    """One condition of a table and the graspbench run that answers it."""

    key: str  # the part's folder under OUT
    label: str  # the Condition column
    suite: str  # a suite of scenes/
    condition: str | None = None  # the published rows' condition it answers (None: the table's only one)
    object: str | None = None  # run only this object of the suite (a one-object suite in OUT/suites/)


@dataclass(frozen=True)
class Reproduction:
    table_id: str
    parts: tuple[Part, ...]
    policies: dict[str, str | tuple[str, ...] | None]  # the paper's row method -> graspbench policies, None: not built
    default_trials: int  # per policy and part
    trials_basis: str  # where the default comes from
    hold: str  # whether the trial's hold is kept, and why
    differs: str  # what differs from the paper's protocol, one line
    total: str | None = None  # a condition summed over every part (Weng et al.'s "Total")
    baselines: tuple[str, ...] = field(default=BASELINES)

    @property
    def published(self) -> PublishedTable:
        return TABLES[self.table_id]

    def row_policies(self, method: str) -> tuple[str | None, ...]:
        """The graspbench policies that answer the paper's row ``method`` ((None,): not built)."""
        p = self.policies.get(method)
        return (p,) if p is None or isinstance(p, str) else tuple(p)

    def graspbench_policies(self) -> list[str]:
        """Every policy the table runs: the paper's rows that graspbench has built, then the baselines."""
        out = [p for m in self.policies for p in self.row_policies(m) if p is not None]
        return list(dict.fromkeys(out + list(self.baselines)))


_WENG_CASCADE_OBJECTS = (("Milk carton", "milk_carton"), ("Ballpoint pen", "ballpoint_pen"), ("Plate", "plate"),
                    ("Tape", "tape_roll"), ("Screwdriver", "screwdriver"), ("Pliers", "pliers"))
_SIM_UR5 = "simulated UR5 and 2F-85-class jaw in MuJoCo, wrist D435i-like camera with the VGN 'dex' depth noise"
_PERCEPTION = "perception time measured on this host"
_DUAN2025_NETS = ("grasp-dsc runs graspbench's own weights (trained on simulated scenes), not the authors'; GG-CNN2, "
                 "the network Grasp-DSC is built on (the paper's Table 1 ablation), runs beside the baselines with "
                 "graspbench's weights (ggcnn2) and with its authors' Cornell weights (ggcnn2-cornell)")
_DUAN2025_BASELINES = ("ggcnn2", "ggcnn2-cornell") + BASELINES

REPRODUCTIONS: dict[str, Reproduction] = {r.table_id: r for r in (
    Reproduction(
        "duan2025-table4", (Part("duan2025-table4", "1 object", "duan2025-table4"),),
        {"UPG": None, "Faster R-CNN + CBAM": None, "Grasp-DSC": "grasp-dsc"},
        100, "the paper's 100 attempts per algorithm",
        hold=("not kept (hold_s = 0 in scenes/duan2025-table4.toml): Duan et al. time one grasp home -> home and its "
              "success is grasp-and-place, with no hold; success is judged as the 12 cm lift ends"),
        differs=(f"{_SIM_UR5} (the paper: a real UR5 on an MR2000 mobile base, RealSense D435i); graspbench's 46 "
                 "procedural objects, one dropped in any pose (the paper's objects are not listed); a drop while "
                 f"carrying to the place site is not a failure; {_PERCEPTION}; {_DUAN2025_NETS}"),
        baselines=_DUAN2025_BASELINES),
    Reproduction(
        "duan2025-table5", (Part("duan2025-table5", "3-5 objects", "duan2025-table5"),),
        {"UPG": None, "Faster R-CNN + CBAM": None, "Grasp-DSC": "grasp-dsc"},
        100, "the paper's 100 attempts per algorithm",
        hold=("not kept (hold_s = 0 in scenes/duan2025-table5.toml): Duan et al. time one grasp home -> home and its "
              "success is grasp-and-place, with no hold; success is judged as the 12 cm lift ends"),
        differs=(f"{_SIM_UR5}; 3-5 of graspbench's procedural objects scattered 3 cm apart, any one lifted counts "
                 "(the paper's scenes are not described); a drop while carrying to the place site is not a failure; "
                 f"{_PERCEPTION}; {_DUAN2025_NETS}"),
        baselines=_DUAN2025_BASELINES),
    Reproduction(
        "dcsfc2023-table6", (Part("rm65-kinect-single", "1 object", "rm65-kinect-single"),),
        {"GG-CNN": ("ggcnn-cornell", "ggcnn"), "GR-ConvNet": ("grconvnet-cornell", "grconvnet"), "TF-Grasp": "tf-grasp",
         "SE-ResUNet": "se-resunet", "Ours": "dcsfc-grasp"},
        200, "the 200 attempts of the paper's GG-CNN and GR-ConvNet rows",
        hold=("kept (2 s, the rm65-kinect-single suite unchanged): the DCSFC-Grasp paper gives no success criterion and no time, so "
              "graspbench's own criterion (the RGB-D fusion paper's lift and hold) applies"),
        differs=("simulated Realman RM65 with a fixed Azure-Kinect-like camera (Kinect depth noise) in MuJoCo; "
                 "graspbench's procedural objects, not the paper's unseen objects; ggcnn-cornell and "
                 "grconvnet-cornell run the GG-CNN and GR-ConvNet authors' own Cornell weights (imported: the networks "
                 "the paper compared, as published), cropped at native resolution as their authors crop; ggcnn, "
                 "grconvnet, tf-grasp, se-resunet and dcsfc-grasp run graspbench's own weights (trained on simulated "
                 "wrist-camera scenes, GR-ConvNet's also on the Kinect's and random cameras' views of them seen top-down; "
                 "GG-CNN at 120 px input, GR-ConvNet at 16 channels and 112 px, DCSFC-Grasp at 112 px for 15 epochs, "
                 "SE-ResUNet at 112 px for 20, TF-Grasp at 128 px for 60 with AdamW, on CPU), which see the Kinect's "
                 "image re-projected into a virtual top-down camera at their training view (docs/cameras.md)")),
    Reproduction(
        "weng-cascade-table3",
        tuple(Part(obj, f"{cat} ({obj})", "weng-cascade-table3", condition=cat, object=obj) for cat, obj in _WENG_CASCADE_OBJECTS),
        {"cascaded R-FCN + Angle-Net": "cascaded-angle"},
        20, "the paper's 20 grasps per object category",
        hold=("kept (2 s, scenes/weng-cascade-table3.toml): Weng et al. give no success criterion and no time, so "
              "graspbench's own criterion (the RGB-D fusion paper's lift and hold) applies"),
        differs=(f"the paper names no robot or camera: {_SIM_UR5}; graspbench's procedural milk_carton, "
                 "ballpoint_pen, plate, tape_roll, screwdriver and pliers stand for the paper's objects; "
                 "cascaded-angle runs graspbench's own weights (trained on simulated scenes) with a dense 4-class "
                 "grasp detector in the R-FCN's role; cascaded-angle[refine=false], the coarse stage alone (the "
                 "paper's Fig. 5 comparison), runs beside the baselines"),
        total="Total", baselines=("cascaded-angle:refine=false",) + BASELINES),
    Reproduction(
        "rgbd-fusion-fig5",
        tuple(Part(f"clutter-{lvl}", f"{lvl} (clutter-{lvl})", f"clutter-{lvl}", condition=lvl)
              for lvl in ("low", "medium", "high")),
        {"proposed system": "rgbd-fusion", "Baseline A": None, "Baseline B": None},
        100, "100 per clutter level: the paper does not say how many trials",
        hold=("kept (2 s, the clutter suites unchanged): the RGB-D fusion paper's success is a lift held stably for several "
              "seconds"),
        differs=(f"{_SIM_UR5} (the paper: a UR5-class six-axis arm); graspbench's clutter levels (3 objects 6 cm "
                 "apart, 6 objects 2 cm apart, 10 packed) since the paper gives no object counts; its figures are "
                 "approximate fractions read from the text, with no attempt counts; rgbd-fusion runs graspbench's "
                 "own weights (trained on simulated scenes) with a one-class centre-point detector in the object "
                 "detector's role; rgbd-fusion[refine=false], without the pose refinement (the paper's Fig. 8 "
                 "ablation step), runs beside the baselines; the paper's Baselines A and B are not described "
                 "enough to build"),
        baselines=("rgbd-fusion:refine=false",) + BASELINES),
)}


def table_names() -> list[str]:
    return list(REPRODUCTIONS)


def get_reproduction(name: str) -> Reproduction:
    if name not in REPRODUCTIONS:
        raise ReproduceError(f"unknown table {name!r}{renamed_hint(name)}; the tables graspbench reproduces: {', '.join(table_names())}")
    return REPRODUCTIONS[name]


@dataclass
class Reproduced:
    """What :func:`reproduce` returns: the rendered table, where it was written, the notes."""

    text: str  # the table as printed (csv: the table alone)
    notes: list[str]
    path: Path  # OUT/table.md | .csv | .tex
    out: Path
    rows: pd.DataFrame  # the table's cells, as text


def reproduce(name: str, trials: int | None = None, workers: int | None = None, out: str | Path | None = None,
              seed: int = 0, fmt: str = "md", resume: bool = False, progress: bool = True,
              policies: Sequence[str] | None = None, backend: str | None = None) -> Reproduced:
    """Run table ``name``'s trials through :func:`graspbench.running.runner.run` and render it beside the paper's figures.

    ``trials`` per policy and part (default: the table's). ``policies``: run only these of the
    table's graspbench policies (default all). ``out`` (default ``runs/reproduce/NAME``) holds one
    run folder per part and the table file; ``resume`` completes the parts' runs.
    """
    from graspbench.running.runner import run

    repro = get_reproduction(name)
    if fmt not in FORMATS:
        raise ReproduceError(f"unknown format {fmt!r}; use one of {', '.join(FORMATS)}")
    chosen = repro.graspbench_policies()
    if policies:
        bad = [p for p in policies if p not in chosen]
        if bad:
            raise ReproduceError(f"--policy {bad[0]!r} is not run by {name}; its policies: {', '.join(chosen)}")
        chosen = [p for p in chosen if p in policies]
    n = repro.default_trials if trials is None else trials
    out = Path(out) if out is not None else Path("runs") / "reproduce" / name
    frames: dict[str, pd.DataFrame] = {}
    for part in repro.parts:
        where = run(_suite_for(part, out), chosen, n, seed=seed, workers=workers, out=out / part.key, resume=resume,
                    progress=progress, backend=backend)
        frames[part.key] = _records(where, chosen, n)
    rows = table_rows(repro, frames, chosen)
    notes = table_notes(repro, frames, n, seed, out)
    text = render(repro, rows, notes, fmt)
    path = out / FORMATS[fmt]
    path.write_text(text)
    return Reproduced(text=text, notes=notes, path=path, out=out, rows=rows)


# --------------------------------------------------------------------------- the parts' suites


def _suite_for(part: Part, out: Path) -> str:
    """The suite a part runs: its name, or a one-object copy of it written to ``OUT/suites/``."""
    if part.object is None:
        return part.suite
    from graspbench.world.suite import suite_path

    data = tomllib.loads(suite_path(part.suite).read_text())
    data["suite"]["name"] = f"{part.suite}-{part.object}"
    data["suite"]["description"] = f"{part.suite} with one object, {part.object}: " + data["suite"].get("description", "")
    data.setdefault("scene", {})["objects"] = [part.object]
    path = (out / "suites" / f"{part.suite}-{part.object}.toml").resolve()
    text = dumps_toml(data)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return str(path)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to a suite file")


def dumps_toml(data: dict) -> str:
    """A suite's tables (``{table: {key: scalar or list}}``) as TOML text."""
    lines = []
    for table, body in data.items():
        lines.append(f"[{table}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
        lines.append("")
    return "\n".join(lines)


def _records(out: Path, policies: Sequence[str], trials: int) -> pd.DataFrame:
    """The part's records of these policies, trials 0..trials-1 (a resumed run may hold more)."""
    from graspbench.running.runner import parse_trial_id
    from graspbench.running.store import load

    from graspbench.policies.registry import policy_label

    df = load(out)
    index = df["trial_id"].map(lambda t: (parse_trial_id(t) or (None, None, trials))[2])  # unparseable: left out
    labels = [policy_label(p) for p in policies]  # records name a policy with options by its label
    return df[df["policy"].astype(str).isin(labels) & (index < trials)].reset_index(drop=True)


# --------------------------------------------------------------------------- the table


def _pct(x: float) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100.0 * x:.1f}"


def _ci(lo: float, hi: float) -> str:
    return "n/a" if math.isnan(lo) else f"{100.0 * lo:.1f}-{100.0 * hi:.1f}"


def columns(table: PublishedTable) -> list[str]:
    cols = ["Condition", "Method (paper)", "Paper k/n", "Paper %", "Paper 95% CI"]
    if table.has_time:
        cols.append("Paper time (s)")
    if table.has_final_score:
        cols.append("Paper FS")
    cols += ["graspbench policy", "graspbench k/n", "graspbench %", "graspbench 95% CI", "graspbench cycle (s)"]
    if table.has_final_score:
        cols += ["graspbench FS", "graspbench FS terms"]
    return cols


def _paper_cells(row: PublishedRow | None, table: PublishedTable) -> dict[str, str]:
    from graspbench.analysis.metrics import wilson_interval

    cells = {"Method (paper)": "", "Paper k/n": "", "Paper %": "", "Paper 95% CI": ""}
    if table.has_time:
        cells["Paper time (s)"] = ""
    if table.has_final_score:
        cells["Paper FS"] = ""
    if row is None:
        return cells
    cells["Method (paper)"] = row.name
    if row.successes is not None:
        cells["Paper k/n"] = f"{row.successes}/{row.attempts}"
        cells["Paper 95% CI"] = _ci(*wilson_interval(row.successes, row.attempts))
    if row.success_pct is not None:
        cells["Paper %"] = row.success_pct
    elif row.success_fraction is not None:
        cells["Paper %"] = f"~{float(row.success_fraction) * 100:g}"
    if table.has_time:
        cells["Paper time (s)"] = row.time_s or ""
    if table.has_final_score:
        cells["Paper FS"] = row.final_score or ""
    return cells


def _graspbench_cells(policy: str | None, summary: pd.DataFrame, table: PublishedTable, ran: Sequence[str]) -> dict:
    cells = {"graspbench policy": "", "graspbench k/n": "", "graspbench %": "", "graspbench 95% CI": "",
             "graspbench cycle (s)": ""}
    if table.has_final_score:
        cells["graspbench FS"] = cells["graspbench FS terms"] = ""
    if policy is None:
        cells["graspbench policy"] = NOT_BUILT
        return cells
    from graspbench.policies.registry import policy_label

    label = policy_label(policy)  # "cascaded-angle:refine=false" is recorded as "cascaded-angle[refine=false]"
    cells["graspbench policy"] = label
    if policy not in ran:
        cells["graspbench k/n"] = "not run"
        return cells
    got = summary[summary["policy"] == label]
    if not len(got):
        cells["graspbench k/n"] = "0/0"
        return cells
    s = got.iloc[0]
    cells["graspbench k/n"] = f"{int(s['successes'])}/{int(s['n'])}"
    cells["graspbench %"] = _pct(float(s["success_rate"]))
    cells["graspbench 95% CI"] = _ci(float(s["ci_lo"]), float(s["ci_hi"]))
    cells["graspbench cycle (s)"] = "n/a" if math.isnan(s["mean_cycle_s"]) else f"{s['mean_cycle_s']:.2f}"
    if table.has_final_score:
        cells["graspbench FS"] = "n/a" if math.isnan(s["final_score"]) else f"{s['final_score']:.1f}"
        cells["graspbench FS terms"] = ("n/a" if math.isnan(s["final_score"]) else  # 0.6 x success + 40 / cycle
                                        f"{s['fs_success_term']:.2f} + {s['fs_time_term']:.2f}")
    return cells


def _summary(df: pd.DataFrame) -> pd.DataFrame:
    from graspbench.analysis.metrics import summarize

    if not len(df):
        return pd.DataFrame({"policy": []})
    return summarize(df)


def _by_success(policies: Sequence[str], summary: pd.DataFrame) -> list[str]:
    """``policies`` in the summary's order (ranked by success), those without records last."""
    from graspbench.policies.registry import policy_label

    order = {p: i for i, p in enumerate(summary["policy"])} if "policy" in summary else {}
    return sorted(policies, key=lambda p: order.get(policy_label(p), len(order)))


def table_rows(repro: Reproduction, frames: dict[str, pd.DataFrame], ran: Sequence[str]) -> pd.DataFrame:
    """The table's cells (text): per condition the paper's rows, then the baselines that ran."""
    table = repro.published
    groups = [(p.label, p.condition, frames.get(p.key, pd.DataFrame())) for p in repro.parts]
    if repro.total is not None:
        allf = [f for f in frames.values() if len(f)]
        groups.append((f"{repro.total} ({len(repro.parts)} objects)", repro.total,
                       pd.concat(allf, ignore_index=True) if allf else pd.DataFrame()))
    out = []
    for label, condition, df in groups:
        summary = _summary(df)
        for row in table.rows:
            if row.condition != condition:
                continue
            for policy in repro.row_policies(row.method):
                out.append({"Condition": label, **_paper_cells(row, table),
                            **_graspbench_cells(policy, summary, table, ran)})
        for policy in _by_success(repro.baselines, summary):
            if policy in ran:
                out.append({"Condition": label, **_paper_cells(None, table),
                            **_graspbench_cells(policy, summary, table, ran)})
    return pd.DataFrame(out, columns=columns(table))


def table_notes(repro: Reproduction, frames: dict[str, pd.DataFrame], trials: int, seed: int, out: Path) -> list[str]:
    t = repro.published
    notes = [
        f"Paper: {t.paper.key}, {t.paper.title}; {t.caption}",
        f"Protocol differs: {repro.differs}.",
        f"Hold: {repro.hold}.",
        f"Trials: graspbench {trials} per policy and condition, seed {seed} (default {repro.default_trials}: "
        f"{repro.trials_basis}); the paper: {t.trials}.",
        f"Records: {out / repro.parts[0].key if len(repro.parts) == 1 else f'{out}/<' + '|'.join(p.key for p in repro.parts) + '>'}"
        f"/trials.jsonl (`graspbench table DIR --detail` for more).",
    ]
    errors = []
    for p in repro.parts:
        df = frames.get(p.key)
        if df is not None and len(df):
            err = df[df["failure"].astype(str) == "error"]
            if len(err):
                errors.append(f"{p.key}: {len(err)}")
    if errors:
        notes.append(f"Harness errors, left out of every figure: {', '.join(errors)}.")
    if t.has_final_score:
        stayed = sum(int(_summary(df)["stayed_home"].sum()) for df in frames.values() if df is not None and len(df))
        notes.append(f"Final Score: the paper's formula, 0.6 x success fraction + 40 / cycle (s), whose time term "
                     f"outweighs its success term (at most 0.6): it measures speed, and ranks nothing here. "
                     f"graspbench's cycle counts only the attempts in which the arm left home ({stayed} did not).")
    if any(r.success_fraction is not None for r in t.rows):
        notes.append("~: the paper's text gives the figure approximately, as a fraction, with no attempt count.")
    return notes + sim_to_real(repro, frames)


def published_weights_policies() -> set[str]:
    """The learned policies that run their networks' authors' own published weights."""
    from graspbench.policies.learned_table import LEARNED_POLICIES

    return {r.name for r in LEARNED_POLICIES if r.weights_file.startswith("published/")}


def sim_to_real(repro: Reproduction, frames: dict[str, pd.DataFrame]) -> list[str]:
    """One line per paper row answered by a network with its authors' published weights: the
    real robot's k/n with its Wilson interval beside the simulated one, Fisher's exact test of the
    two (independent samples), and the paired McNemar test of the published weights against
    each other policy of the same row (the same scenes)."""
    from scipy.stats import fisher_exact

    from graspbench.analysis.metrics import paired_comparison, wilson_interval
    from graspbench.policies.registry import policy_label

    published = published_weights_policies()
    lines = []
    for part in repro.parts:
        df = frames.get(part.key)
        if df is None or not len(df):
            continue
        summary = _summary(df)
        for row in repro.published.rows:
            if row.condition != part.condition or row.successes is None:
                continue
            policies = [p for p in repro.row_policies(row.method) if p is not None]
            for pub in (p for p in policies if p in published):
                got = summary[summary["policy"] == policy_label(pub)]
                if not len(got):
                    continue
                k, n = int(got.iloc[0]["successes"]), int(got.iloc[0]["n"])
                lo, hi = wilson_interval(k, n)
                rlo, rhi = wilson_interval(row.successes, row.attempts)
                p_fisher = fisher_exact([[k, n - k], [row.successes, row.attempts - row.successes]])[1]
                line = (f"Sim to real, {row.method}: real robot {row.successes}/{row.attempts} "
                        f"({_pct(row.successes / row.attempts)}%, {_ci(rlo, rhi)}), graspbench {pub} {k}/{n} "
                        f"({_pct(k / n)}%, {_ci(lo, hi)}); Fisher's exact p = {p_fisher:.3g}")
                for other in (p for p in policies if p != pub):
                    try:
                        c = paired_comparison(df, policy_label(pub), policy_label(other))
                    except ValueError:
                        continue
                    line += (f"; paired against {policy_label(other)} on {c['n']} scenes: {c['b10']} won by {pub} only, "
                             f"{c['b01']} by {policy_label(other)} only, McNemar p = {c['p_value']:.3g}")
                lines.append(line + ".")
    return lines


def render(repro: Reproduction, rows: pd.DataFrame, notes: list[str], fmt: str) -> str:
    """The table in ``fmt``: md (a heading, the table, the notes), csv (the table alone), latex
    (the tabular, the notes as comments)."""
    from graspbench.analysis.report import render_table

    body = render_table(rows.astype(str), fmt, text_cols=["Condition", "Method (paper)", "graspbench policy"])
    t = repro.published
    if fmt == "csv":
        return body
    if fmt == "latex":
        return body + "".join(f"% {n}\n" for n in notes)
    head = f"{repro.table_id}: {t.caption} ({t.paper.key}, {t.paper.short}) beside graspbench\n\n"
    return head + body + "\n" + "".join(f"{n}\n" for n in notes)
