"""``graspbench reproduce NAME``: a seed paper's table rerun in graspbench, beside the published figures.

A :class:`Reproduction` says how graspbench reruns one table of :mod:`graspbench.analysis.published`:
the suite each of its conditions runs on (a *part*: one run of the normal runner, in its own
folder ``OUT/<part>/``), which graspbench policy stands for each of the paper's rows (None where
graspbench has not built the method: the row shows the published figures and "not built in
graspbench yet", never a stand-in), the default number of trials, whether the hold is kept, and
the one line of what differs from the paper's protocol. Every table also runs the four baselines
(:data:`BASELINES`) as reference rows with no published column.

Protocol settings of each table live in suite files, not in overrides applied here:
``seed000-table4`` / ``seed000-table5`` (``scenes/``) are seed000-single's / seed000-multi's
scenes with ``hold_s`` = 0 (seed 000 times one grasp home -> home and judges grasp-and-place, so
no 2 s hold: the trial then holds for one physics step); the other tables run shipped suites
unchanged or, for seed 003's per-object rows, ``seed003-table3`` narrowed to one object per part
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
    policies: dict[str, str | None]  # the paper's row method -> graspbench policy, None: not built
    default_trials: int  # per policy and part
    trials_basis: str  # where the default comes from
    hold: str  # whether the trial's hold is kept, and why
    differs: str  # what differs from the paper's protocol, one line
    total: str | None = None  # a condition summed over every part (seed 003's "Total")
    baselines: tuple[str, ...] = field(default=BASELINES)

    @property
    def published(self) -> PublishedTable:
        return TABLES[self.table_id]

    def graspbench_policies(self) -> list[str]:
        """Every policy the table runs: the paper's rows that graspbench has built, then the baselines."""
        out = [p for p in self.policies.values() if p is not None]
        return list(dict.fromkeys(out + list(self.baselines)))


_SEED003_OBJECTS = (("Milk carton", "milk_carton"), ("Ballpoint pen", "ballpoint_pen"), ("Plate", "plate"),
                    ("Tape", "tape_roll"), ("Screwdriver", "screwdriver"), ("Pliers", "pliers"))
_SIM_UR5 = "simulated UR5 and 2F-85-class jaw in MuJoCo, wrist D435i-like camera with the VGN 'dex' depth noise"
_PERCEPTION = "perception time measured on this host"
_SEED000_NETS = ("grasp-dsc runs graspbench's own weights (trained on simulated scenes), not the authors'; ggcnn2, "
                 "the network Grasp-DSC is built on (the paper's Table 1 ablation), runs beside the baselines")
_SEED000_BASELINES = ("ggcnn2",) + BASELINES

REPRODUCTIONS: dict[str, Reproduction] = {r.table_id: r for r in (
    Reproduction(
        "seed000-table4", (Part("seed000-table4", "1 object", "seed000-table4"),),
        {"UPG": None, "Faster R-CNN + CBAM": None, "Grasp-DSC": "grasp-dsc"},
        100, "the paper's 100 attempts per algorithm",
        hold=("not kept (hold_s = 0 in scenes/seed000-table4.toml): seed 000 times one grasp home -> home and its "
              "success is grasp-and-place, with no hold; success is judged as the 12 cm lift ends"),
        differs=(f"{_SIM_UR5} (the paper: a real UR5 on an MR2000 mobile base, RealSense D435i); graspbench's 46 "
                 "procedural objects, one dropped in any pose (the paper's objects are not listed); a drop while "
                 f"carrying to the place site is not a failure; {_PERCEPTION}; {_SEED000_NETS}"),
        baselines=_SEED000_BASELINES),
    Reproduction(
        "seed000-table5", (Part("seed000-table5", "3-5 objects", "seed000-table5"),),
        {"UPG": None, "Faster R-CNN + CBAM": None, "Grasp-DSC": "grasp-dsc"},
        100, "the paper's 100 attempts per algorithm",
        hold=("not kept (hold_s = 0 in scenes/seed000-table5.toml): seed 000 times one grasp home -> home and its "
              "success is grasp-and-place, with no hold; success is judged as the 12 cm lift ends"),
        differs=(f"{_SIM_UR5}; 3-5 of graspbench's procedural objects scattered 3 cm apart, any one lifted counts "
                 "(the paper's scenes are not described); a drop while carrying to the place site is not a failure; "
                 f"{_PERCEPTION}; {_SEED000_NETS}"),
        baselines=_SEED000_BASELINES),
    Reproduction(
        "seed001-table6", (Part("seed001-rm65", "1 object", "seed001-rm65"),),
        {"GG-CNN": "ggcnn", "GR-ConvNet": "grconvnet", "TF-Grasp": "tf-grasp", "SE-ResUNet": "se-resunet",
         "Ours": "dcsfc-grasp"},
        200, "the 200 attempts of the paper's GG-CNN and GR-ConvNet rows",
        hold=("kept (2 s, the seed001-rm65 suite unchanged): seed 001 gives no success criterion and no time, so "
              "graspbench's own criterion (seed 004's lift and hold) applies"),
        differs=("simulated Realman RM65 with a fixed Azure-Kinect-like camera (Kinect depth noise) in MuJoCo; "
                 "graspbench's procedural objects, not the paper's unseen objects; ggcnn, grconvnet, tf-grasp, "
                 "se-resunet and dcsfc-grasp run graspbench's own weights (trained on simulated scenes; GG-CNN at 120 px "
                 "input, GR-ConvNet at 16 channels and 112 px, TF-Grasp 6, SE-ResUNet 2 and DCSFC-Grasp 5 epochs on "
                 "CPU), not the authors'")),
    Reproduction(
        "seed003-table3",
        tuple(Part(obj, f"{cat} ({obj})", "seed003-table3", condition=cat, object=obj) for cat, obj in _SEED003_OBJECTS),
        {"cascaded R-FCN + Angle-Net": "cascaded-angle"},
        20, "the paper's 20 grasps per object category",
        hold=("kept (2 s, scenes/seed003-table3.toml): seed 003 gives no success criterion and no time, so "
              "graspbench's own criterion (seed 004's lift and hold) applies"),
        differs=(f"the paper names no robot or camera: {_SIM_UR5}; graspbench's procedural milk_carton, "
                 "ballpoint_pen, plate, tape_roll, screwdriver and pliers stand for the paper's objects; "
                 "cascaded-angle runs graspbench's own weights (trained on simulated scenes) with a dense 4-class "
                 "grasp detector in the R-FCN's role; cascaded-angle[refine=false], the coarse stage alone (the "
                 "paper's Fig. 5 comparison), runs beside the baselines"),
        total="Total", baselines=("cascaded-angle:refine=false",) + BASELINES),
    Reproduction(
        "seed004-fig5",
        tuple(Part(f"clutter-{lvl}", f"{lvl} (clutter-{lvl})", f"clutter-{lvl}", condition=lvl)
              for lvl in ("low", "medium", "high")),
        {"proposed system": "fusion-004", "Baseline A": None, "Baseline B": None},
        100, "100 per clutter level: the paper does not say how many trials",
        hold=("kept (2 s, the clutter suites unchanged): seed 004's success is a lift held stably for several "
              "seconds"),
        differs=(f"{_SIM_UR5} (the paper: a UR5-class six-axis arm); graspbench's clutter levels (3 objects 6 cm "
                 "apart, 6 objects 2 cm apart, 10 packed) since the paper gives no object counts; its figures are "
                 "approximate fractions read from the text, with no attempt counts; fusion-004 runs graspbench's "
                 "own weights (trained on simulated scenes) with a one-class centre-point detector in the object "
                 "detector's role; fusion-004[refine=false], without the pose refinement (the paper's Fig. 8 "
                 "ablation step), runs beside the baselines; the paper's Baselines A and B are not described "
                 "enough to build"),
        baselines=("fusion-004:refine=false",) + BASELINES),
)}


def table_names() -> list[str]:
    return list(REPRODUCTIONS)


def get_reproduction(name: str) -> Reproduction:
    if name not in REPRODUCTIONS:
        raise ReproduceError(f"unknown table {name!r}; the tables graspbench reproduces: {', '.join(table_names())}")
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
            out.append({"Condition": label, **_paper_cells(row, table),
                        **_graspbench_cells(repro.policies.get(row.method), summary, table, ran)})
        for policy in _by_success(repro.baselines, summary):
            if policy in ran:
                out.append({"Condition": label, **_paper_cells(None, table),
                            **_graspbench_cells(policy, summary, table, ran)})
    return pd.DataFrame(out, columns=columns(table))


def table_notes(repro: Reproduction, frames: dict[str, pd.DataFrame], trials: int, seed: int, out: Path) -> list[str]:
    t = repro.published
    notes = [
        f"Paper: seed {t.paper.seed}, {t.paper.title}; {t.caption}",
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
    return notes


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
    head = f"{repro.table_id}: {t.caption} (seed {t.paper.seed}, {t.paper.short}) beside graspbench\n\n"
    return head + body + "\n" + "".join(f"{n}\n" for n in notes)
