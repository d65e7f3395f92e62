"""``graspbench reproduce``: the published figures against the papers' texts' own table lines, the
Final Score recomputed to the printed digit, and a 2-trial run of duan2025-table4 through the CLI."""

import contextlib
import csv
import dataclasses
import io
import json
import re
import shutil
from decimal import Decimal
from pathlib import Path

import pytest

from graspbench.analysis.metrics import final_score, summarize
from graspbench.analysis.published import TABLES, PublishedTable, printed_digits, round_half_up
from graspbench.analysis.reproduce import BASELINES, NOT_BUILT, REPRODUCTIONS, _suite_for, columns
from graspbench.cli import main

REPO = Path(__file__).resolve().parents[2]
EXCERPTS = REPO / "tests" / "data" / "paper_tables"
SEEDS = REPO.parent / "shared" / "seeds"  # the papers' texts, where the checkout sits beside them
TABLE_IDS = ["duan2025-table4", "duan2025-table5", "dcsfc2023-table6", "weng-cascade-table3", "rgbd-fusion-fig5"]


# --------------------------------------------------------------------------- parsing the excerpts


def parse_duan2025(text: str) -> list[dict]:
    """Duan et al.'s Tables 4/5 as the text extraction prints them, every column run together:
    ``UPG [44]91/100914.838.8`` = UPG, [44], 91/100, 91 %, 4.83 s, 8.8. Where the digits of n and
    the accuracy touch, the split kept is the one whose accuracy is round(100 k / n) (exactly one)."""
    rows = []
    for line in text.splitlines():
        m = re.fullmatch(r"(?P<method>.+?)(?: (?P<cite>\[\d+\]))?(?P<k>\d+)/(?P<tail>[\d.]+)", line.strip())
        if not m or line.startswith("Table"):
            continue
        k, tail, found = int(m["k"]), m["tail"], []
        for i in range(1, len(tail)):
            rest = re.fullmatch(r"(\d+)(\d\.\d\d)(\d+\.\d)", tail[i:])
            n = int(tail[:i]) if tail[:i].isdigit() else 0
            if rest and n and int(rest[1]) == round(100 * k / n):
                found.append(dict(method=m["method"], cite=m["cite"] or "", successes=k, attempts=n,
                                  success_pct=rest[1], time_s=rest[2], final_score=rest[3], condition=None))
        assert len(found) == 1, f"cannot split {line!r} into its columns: {found}"
        rows += found
    return rows


def parse_dcsfc2023(text: str) -> list[dict]:
    rows = []
    for line in text.splitlines():
        cells = line.split("\t")
        if len(cells) != 3 or "/" not in cells[1]:
            continue
        m = re.fullmatch(r"(.+?)(?: (\[\d+\]))?", cells[0].strip())
        k, n = (int(x) for x in cells[1].split("/"))
        rows.append(dict(method=m[1], cite=m[2] or "", successes=k, attempts=n, success_pct=cells[2].strip(),
                         condition=None))
    return rows


def parse_weng_cascade(text: str) -> list[dict]:
    """Weng et al.'s Table 3, whose "Grasp times" column the extraction moved: the first category's
    line holds its grasp times only, the lone numbers after it are the other categories' grasp
    times and the total's, and the first two-number lone line is the first category's successes
    and rate; every other category line reads name, successes, rate."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    body = lines[lines.index(next(ln for ln in lines if ln.startswith("Category"))) + 1:]
    named, lone = [], []
    for ln in body:
        m = re.fullmatch(r"([A-Za-z][A-Za-z ]*?) ([\d. ]+)", ln)
        if m:
            named.append((m[1], m[2].split()))
        else:
            lone.append(ln.split())
    first_name, first_nums = named[0]
    assert len(first_nums) == 1
    grasp_times = [int(first_nums[0])] + [int(x[0]) for x in lone if len(x) == 1]
    first_succ = next(x for x in lone if len(x) == 2)
    assert len(grasp_times) == len(named), (grasp_times, named)
    rows = []
    for (name, nums), attempts in zip(named, grasp_times):
        succ, pct = first_succ if name == first_name else nums
        rows.append(dict(method="cascaded R-FCN + Angle-Net", condition=name, successes=int(succ),
                         attempts=attempts, success_pct=pct))
    return rows


_LEVEL_WORDS = {"low": "low", "simple": "low", "sparse": "low", "medium": "medium", "high": "high",
                "most challenging": "high", "clutter level increases": "high"}


def parse_rgbd_fusion(text: str) -> list[dict]:
    """The RGB-D fusion paper's Fig. 5 values as its text gives them: in each sentence naming a system, every
    "<qualifier> 0.xx <words>" with the clutter level the words name."""
    rows = []
    for sentence in re.split(r"(?<=\.)\s+(?=[A-Z])", text):
        system = next((s for s in ("proposed system", "Baseline A", "Baseline B") if s in sentence), None)
        if system is None:
            continue
        for m in re.finditer(r"(approximately|nearly|around|close to) (0\.\d\d)\b((?:(?!approximately|nearly|around|close to)[^,.])*)",
                             sentence):
            level = next((v for w, v in _LEVEL_WORDS.items() if w in m[3]), None)
            assert level is not None, f"no clutter level in {m[0]!r}"
            rows.append(dict(method=system, condition=level, success_fraction=m[2], qualifier=m[1]))
    return rows


FIGURES = ("successes", "attempts", "success_pct", "success_fraction", "time_s", "final_score")
PARSERS = {"duan2025-table4": parse_duan2025, "duan2025-table5": parse_duan2025, "dcsfc2023-table6": parse_dcsfc2023,
           "weng-cascade-table3": parse_weng_cascade, "rgbd-fusion-fig5": parse_rgbd_fusion}


def mismatches(table: PublishedTable, parsed: list[dict]) -> list[str]:
    """Every difference between the data's rows and the rows parsed from the excerpt."""
    out = []
    data = [dataclasses.asdict(r) for r in table.rows]
    if len(data) != len(parsed):
        out.append(f"{table.id}: {len(data)} rows in the data, {len(parsed)} in the excerpt")
    for d, p in zip(data, parsed):
        for key, value in p.items():
            if d[key] != value:
                out.append(f"{table.id} {d['method']} {d['condition']}: {key} = {d[key]!r}, the paper prints {value!r}")
        for key in FIGURES:  # a figure the excerpt does not print is none in the data either
            if key not in p and d[key] is not None:
                out.append(f"{table.id} {d['method']} {d['condition']}: {key} = {d[key]!r}, the paper prints none")
    return out


def _excerpt(table_id: str) -> str:
    return (EXCERPTS / f"{table_id}.txt").read_text()


# --------------------------------------------------------------------------- the published data


def test_every_table_is_published_and_reproducible():
    assert list(TABLES) == TABLE_IDS and list(REPRODUCTIONS) == TABLE_IDS
    for tid in TABLE_IDS:
        t = TABLES[tid]
        assert t.caption.split(".")[0] in _excerpt(tid)  # "Table 4", "Fig. 5": the excerpt is this table's
        assert t.paper.key and t.paper.file.endswith(".txt") and t.paper.title


@pytest.mark.parametrize("table_id", TABLE_IDS)
def test_published_figures_are_the_seed_texts(table_id):
    parsed = PARSERS[table_id](_excerpt(table_id))
    assert parsed, f"nothing parsed from {table_id}.txt"
    assert mismatches(TABLES[table_id], parsed) == []


def test_a_typo_in_the_data_fails_the_check():
    t = TABLES["duan2025-table4"]
    parsed = parse_duan2025(_excerpt("duan2025-table4"))
    for field, value in (("time_s", "4.09"), ("final_score", "10.3"), ("successes", 97), ("method", "Grasp-DCS")):
        bad = dataclasses.replace(t, rows=t.rows[:2] + (dataclasses.replace(t.rows[2], **{field: value}),))
        assert any(field in m for m in mismatches(bad, parsed)), field
    t3 = TABLES["weng-cascade-table3"]
    bad = dataclasses.replace(t3, rows=(dataclasses.replace(t3.rows[0], successes=19),) + t3.rows[1:])
    assert mismatches(bad, parse_weng_cascade(_excerpt("weng-cascade-table3")))
    t6 = TABLES["dcsfc2023-table6"]
    bad = dataclasses.replace(t6, rows=(dataclasses.replace(t6.rows[0], time_s="4.1"),) + t6.rows[1:])
    assert mismatches(bad, parse_dcsfc2023(_excerpt("dcsfc2023-table6")))
    t5 = TABLES["rgbd-fusion-fig5"]
    bad = dataclasses.replace(t5, rows=(dataclasses.replace(t5.rows[0], condition="medium"),) + t5.rows[1:])
    assert mismatches(bad, parse_rgbd_fusion(_excerpt("rgbd-fusion-fig5")))


@pytest.mark.skipif(not SEEDS.is_dir(), reason="the papers' texts are not beside this checkout")
@pytest.mark.parametrize("table_id", TABLE_IDS)
def test_the_excerpts_are_verbatim_lines_of_the_seed_texts(table_id):
    seed_lines = set((SEEDS / TABLES[table_id].paper.file).read_text().splitlines())
    for line in _excerpt(table_id).splitlines():
        if line:
            assert line in seed_lines, f"{table_id}.txt: {line[:60]!r} is not a line of {TABLES[table_id].paper.file}"


def test_printed_final_scores_recompute_to_the_printed_digit():
    checked = 0
    for t in TABLES.values():
        for r in t.rows:
            if r.final_score is None:
                continue
            fs = final_score(r.successes / r.attempts, r.time, "physical")  # 0.6 x fraction + 40 / cycle_s
            assert round_half_up(fs, printed_digits(r.final_score)) == r.final_score, (t.id, r.method, fs)
            checked += 1
    assert checked == 6
    assert round_half_up(final_score(0.98, 4.0, "physical"), 1) != "10.4"  # the check tells a time apart


def test_printed_rates_are_k_over_n_rounded_as_printed():
    for t in TABLES.values():
        for r in t.rows:
            if r.successes is not None:
                exact = Decimal(100 * r.successes) / Decimal(r.attempts)
                assert round_half_up(exact, printed_digits(r.success_pct)) == r.success_pct, (t.id, r.method)
    assert round_half_up(Decimal(369 * 100) / 400, 1) == "92.3"  # half up, as the paper rounds (half-even: 92.2)
    total = [r for r in TABLES["weng-cascade-table3"].rows if r.condition == "Total"][0]
    parts = [r for r in TABLES["weng-cascade-table3"].rows if r.condition != "Total"]
    assert (sum(r.successes for r in parts), sum(r.attempts for r in parts)) == (total.successes, total.attempts)


# --------------------------------------------------------------------------- the table definitions


def test_each_table_maps_every_paper_row_and_runs_loadable_suites(tmp_path):
    from graspbench.policies.registry import known_policies
    from graspbench.world.suite import load_suite

    for tid, repro in REPRODUCTIONS.items():
        methods = {r.method for r in repro.published.rows}
        assert set(repro.policies) == methods, tid
        assert {p.split(":")[0] for p in repro.graspbench_policies()} <= set(known_policies())
        assert repro.graspbench_policies()[-4:] == list(BASELINES) and list(repro.baselines[-4:]) == list(BASELINES)
        conditions = {p.condition for p in repro.parts} | ({repro.total} if repro.total else set())
        assert conditions == set(repro.published.conditions()), tid
        for part in repro.parts:
            suite = load_suite(_suite_for(part, tmp_path))
            if part.object:
                assert suite.scene.object_names == (part.object,)
    # the networks the DCSFC-Grasp paper compared: with their authors' published weights, then graspbench's
    assert REPRODUCTIONS["dcsfc2023-table6"].row_policies("GG-CNN") == ("ggcnn-cornell", "ggcnn")
    assert REPRODUCTIONS["dcsfc2023-table6"].row_policies("GR-ConvNet") == ("grconvnet-cornell", "grconvnet")
    assert REPRODUCTIONS["dcsfc2023-table6"].row_policies("TF-Grasp") == ("tf-grasp",)
    for t in ("duan2025-table4", "duan2025-table5"):
        assert REPRODUCTIONS[t].policies["Grasp-DSC"] == "grasp-dsc"
        assert REPRODUCTIONS[t].graspbench_policies() == ["grasp-dsc", "ggcnn2", "ggcnn2-cornell", *BASELINES]
    assert REPRODUCTIONS["weng-cascade-table3"].graspbench_policies() == ["cascaded-angle", "cascaded-angle:refine=false",
                                                                     *BASELINES]
    assert REPRODUCTIONS["rgbd-fusion-fig5"].graspbench_policies() == ["rgbd-fusion", "rgbd-fusion:refine=false", *BASELINES]
    assert REPRODUCTIONS["rgbd-fusion-fig5"].policies["Baseline A"] is None
    assert REPRODUCTIONS["dcsfc2023-table6"].policies["Ours"] == "dcsfc-grasp"
    assert REPRODUCTIONS["dcsfc2023-table6"].policies["SE-ResUNet"] == "se-resunet"
    assert REPRODUCTIONS["dcsfc2023-table6"].graspbench_policies() == ["ggcnn-cornell", "ggcnn", "grconvnet-cornell",
                                                                     "grconvnet", "tf-grasp", "se-resunet",
                                                                     "dcsfc-grasp", *BASELINES]
    assert [REPRODUCTIONS[t].default_trials for t in TABLE_IDS] == [100, 100, 200, 20, 100]


def test_duan2025_tables_are_the_shipped_scenes_without_the_hold():
    from graspbench.world.suite import load_suite

    for table, shipped in (("duan2025-table4", "ur5-wrist-single"), ("duan2025-table5", "ur5-wrist-multi")):
        mine, theirs = load_suite(table), load_suite(shipped)
        assert mine.scene == theirs.scene  # the same scene for every seed as docs/suites.md's suites
        assert mine.trial.hold_s == 0 and theirs.trial.hold_s == 2.0
        assert dataclasses.replace(mine.trial, hold_s=theirs.trial.hold_s) == theirs.trial
    for shipped in ("rm65-kinect-single", "clutter-low", "clutter-medium", "clutter-high", "weng-cascade-table3"):
        assert load_suite(shipped).trial.hold_s == 2.0  # these tables keep the hold


# --------------------------------------------------------------------------- the command


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _md_rows(text: str) -> list[list[str]]:
    return [[c.strip() for c in ln.strip().strip("|").split(" | ")] for ln in text.splitlines()
            if ln.startswith("| ") and not ln.startswith("|:")]


@pytest.fixture(scope="module")
def table4(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "t4"
    rc, stdout, stderr = _cli(["reproduce", "duan2025-table4", "--trials", "2", "--workers", "1", "--out", str(out),
                               "--no-progress"])
    assert rc == 0, stderr
    return out, stdout


def test_reproduce_prints_the_paper_beside_graspbench(table4):
    from graspbench.running.store import load

    out, stdout = table4
    header, *rows = _md_rows(stdout)
    assert header == columns(TABLES["duan2025-table4"])
    cell = [dict(zip(header, r)) for r in rows]
    dsc = next(r for r in cell if r["Method (paper)"] == "Grasp-DSC")
    assert (dsc["Paper k/n"], dsc["Paper %"], dsc["Paper time (s)"], dsc["Paper FS"]) == ("98/100", "98", "4.08", "10.4")
    assert dsc["graspbench policy"] == "grasp-dsc" and dsc["graspbench k/n"].endswith("/2")
    upg = next(r for r in cell if r["Method (paper)"] == "UPG")
    assert upg["graspbench policy"] == NOT_BUILT and upg["graspbench k/n"] == upg["graspbench FS"] == ""
    assert [r["Method (paper)"] for r in cell[:3]] == ["UPG", "Faster R-CNN + CBAM", "Grasp-DSC"]
    df = load(out / "duan2025-table4")
    assert len(df) == 14 and set(df["suite"]) == {"duan2025-table4"}
    for r in [dsc] + cell[3:]:  # the built row and the baselines: graspbench's numbers
        if r is not dsc:
            assert r["Paper k/n"] == r["Method (paper)"] == ""
        mine = df[df["policy"] == r["graspbench policy"]]
        k = int(mine["success"].sum())
        assert r["graspbench k/n"] == f"{k}/2" and r["graspbench %"] == f"{50.0 * k:.1f}"
        moved = mine[mine["motion_s"] > 0]  # the time counts only the attempts that left home
        fs = final_score(k / 2, moved["cycle_s"].mean(), "physical")
        assert r["graspbench FS"] == f"{fs:.1f}" and r["graspbench cycle (s)"] == f"{moved['cycle_s'].mean():.2f}"
        assert r["graspbench FS terms"] == f"{0.6 * k / 2:.2f} + {40 / moved['cycle_s'].mean():.2f}"
    ranked = [p for p in summarize(df)["policy"] if p in ("ggcnn2", "ggcnn2-cornell", *BASELINES)]
    assert [r["graspbench policy"] for r in cell[3:]] == ranked  # the reference rows by success
    assert "Final Score: the paper's formula" in stdout
    manifest = json.loads((out / "duan2025-table4" / "manifest.json").read_text())
    assert manifest["config"]["trial"]["hold_s"] == 0
    assert "Protocol differs: simulated UR5" in stdout and "Hold: not kept" in stdout
    assert (out / "table.md").read_text() == stdout


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".graspbench.lock"))
    return dst


def test_csv_format_is_one_csv_table(table4, tmp_path):
    out = _copy(table4[0], tmp_path / "t4")
    rc, stdout, stderr = _cli(["reproduce", "duan2025-table4", "--trials", "2", "--workers", "1", "--out", str(out),
                               "--no-progress", "--resume", "--format", "csv"])
    assert rc == 0, stderr
    rows = list(csv.reader(io.StringIO(stdout)))
    assert rows[0] == ["Condition", "Method (paper)", "Paper k/n", "Paper %", "Paper 95% CI", "Paper time (s)",
                       "Paper FS", "graspbench policy", "graspbench k/n", "graspbench %", "graspbench 95% CI",
                       "graspbench cycle (s)", "graspbench FS", "graspbench FS terms"]
    assert len(rows) == 1 + 3 + 6 and all(len(r) == len(rows[0]) for r in rows)
    assert rows[3][:8] == ["1 object", "Grasp-DSC", "98/100", "98", "93.0-99.4", "4.08", "10.4", "grasp-dsc"]
    assert rows[1][7] == NOT_BUILT
    assert "Protocol differs" in stderr and (out / "table.csv").read_text() == stdout


def test_unknown_table_is_one_line_naming_the_tables(tmp_path):
    rc, stdout, stderr = _cli(["reproduce", "seed009-table1", "--out", str(tmp_path / "x")])
    assert rc == 2 and stdout == ""
    assert len(stderr.strip().splitlines()) == 1 and "seed009-table1" in stderr
    assert all(t in stderr for t in TABLE_IDS)
    rc, _, stderr = _cli(["reproduce", "duan2025-table4", "--policy", "ggcnn", "--out", str(tmp_path / "y")])
    assert rc == 2 and "oracle" in stderr and len(stderr.strip().splitlines()) == 1


def test_resume_continues_a_run(table4, tmp_path):
    from graspbench.running.store import load

    out = _copy(table4[0], tmp_path / "t4")
    argv = ["reproduce", "duan2025-table4", "--trials", "3", "--workers", "1", "--out", str(out), "--no-progress",
            "--policy", "oracle", "--policy", "random"]
    rc, _, stderr = _cli(argv)
    assert rc == 2 and "--resume" in stderr  # the folder holds a run: refused without --resume
    before = load(out / "duan2025-table4")
    rc, stdout, stderr = _cli(argv + ["--resume"])
    assert rc == 0, stderr
    after = load(out / "duan2025-table4")
    assert len(after) == len(before) + 2  # only trial 2 of the two policies ran
    assert after.iloc[: len(before)]["trial_id"].tolist() == before["trial_id"].tolist()
    manifest = json.loads((out / "duan2025-table4" / "manifest.json").read_text())
    assert manifest["resumes"][-1]["tasks_left"] == 2
    cell = {r[7]: r for r in _md_rows(stdout)[1:]}
    assert cell["oracle"][8].endswith("/3") and cell["random"][8].endswith("/3")
    assert "centroid-pca" not in cell  # filtered out by --policy


def test_a_reference_row_with_options_finds_its_records_by_their_label():
    """``cascaded-angle:refine=false`` runs as the records' ``cascaded-angle[refine=false]``."""
    import pandas as pd

    from graspbench.analysis.reproduce import _graspbench_cells

    summary = pd.DataFrame([{"policy": "cascaded-angle[refine=false]", "successes": 7, "n": 20, "success_rate": 0.35,
                             "ci_lo": 0.18, "ci_hi": 0.57, "mean_cycle_s": 7.1, "final_score": 6.0}])
    table = TABLES["weng-cascade-table3"]
    cells = _graspbench_cells("cascaded-angle:refine=false", summary, table, ["cascaded-angle:refine=false"])
    assert cells["graspbench policy"] == "cascaded-angle[refine=false]" and cells["graspbench k/n"] == "7/20"
    assert cells["graspbench %"] == "35.0"


def test_table6_sets_the_authors_weights_beside_the_real_robot_and_pairs_them_with_graspbench_s(tmp_path):
    """dcsfc2023-table6's GG-CNN row: the authors' Cornell weights (ggcnn-cornell) and graspbench's
    (ggcnn) each beside the paper's 167/200, and the sim-to-real note computed from the records."""
    pytest.importorskip("torch")
    from scipy.stats import fisher_exact

    from graspbench.analysis.metrics import paired_comparison, wilson_interval
    from graspbench.running.store import load

    rc, stdout, stderr = _cli(["reproduce", "dcsfc2023-table6", "--trials", "4", "--workers", "1", "--out",
                               str(tmp_path), "--no-progress", "--policy", "ggcnn-cornell", "--policy", "ggcnn"])
    assert rc == 0, stderr
    gg = [dict(zip(_md_rows(stdout)[0], r)) for r in _md_rows(stdout)[1:] if r[1] == "GG-CNN"]
    assert [r["graspbench policy"] for r in gg] == ["ggcnn-cornell", "ggcnn"]
    assert all(r["Paper k/n"] == "167/200" for r in gg)
    df = load(tmp_path / "rm65-kinect-single")
    k = int(df[df["policy"] == "ggcnn-cornell"]["success"].sum())
    assert gg[0]["graspbench k/n"] == f"{k}/4"
    (line,) = [ln for ln in stdout.splitlines() if ln.startswith("Sim to real, GG-CNN:")]
    lo, hi = wilson_interval(k, 4)
    assert f"graspbench ggcnn-cornell {k}/4 ({100 * k / 4:.1f}%, {100 * lo:.1f}-{100 * hi:.1f})" in line
    assert f"Fisher's exact p = {fisher_exact([[k, 4 - k], [167, 33]])[1]:.3g}" in line
    c = paired_comparison(df, "ggcnn-cornell", "ggcnn")
    assert f"{c['b10']} won by ggcnn-cornell only, {c['b01']} by ggcnn only" in line
    assert not [ln for ln in stdout.splitlines() if ln.startswith("Sim to real, GR-ConvNet")]  # not run
