"""ResultStore: durability, torn-line repair, resume keys, manifest, load dtypes (the seal and the
success checks: tests/running/test_seal.py)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from graspbench.record import TrialRecord
from graspbench.running import store as results
from graspbench.running.store import NoResultsError, ResultStore, load
from tests.run_folders import SUCCESS_HOLD, SUCCESS_MOTION_S, SUCCESS_STAGES, unseal

REPO = Path(__file__).resolve().parents[2]


# a success's figures: inside the default tolerances, with the protocol's lift and hold
HOLD = dict(**SUCCESS_HOLD, **SUCCESS_STAGES)


def rec(i: int, policy: str = "p", success: bool = True, **kw) -> TrialRecord:
    """A minimal valid record for trial i (a success carries its hold figures)."""
    fields = dict(
        trial_id=f"t{i:04d}",
        policy=policy,
        suite="unit",
        arm="ur5",
        seed=i,
        success=success,
        failure="" if success else "missed",
        cycle_s=4.0 + i * 0.01,
        motion_s=SUCCESS_MOTION_S if success else 3.9,
        perception_s=0.1 + i * 0.01,
        **(HOLD if success else {}),
    )
    fields.update(kw)
    return TrialRecord(**fields)


def strict_json_lines(path: Path) -> list[dict]:
    """Parse every newline-terminated line, refusing NaN/Infinity tokens."""
    def no_constants(tok: str):
        raise AssertionError(f"non-standard JSON token {tok}")

    data = path.read_bytes()
    complete = data.split(b"\n")[:-1]
    return [json.loads(line, parse_constant=no_constants) for line in complete]


def test_append_load_round_trip(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    records = [rec(0), rec(1, success=False), rec(2, confidence=0.75, grasp_x=0.1)]
    for r in records:
        store.append(r)
    store.append({"trial_id": "t0003", "policy": "p", "suite": "unit", "arm": "rm65", "seed": 3,
                  "success": np.bool_(True), "cycle_s": np.float64(5.5), "n_objects": np.int64(2),
                  "lift_m": np.float64(0.115), "slip_m": 0.001, "turn_deg": np.float32(2.0),
                  **{k: np.float64(v) for k, v in SUCCESS_STAGES.items()}, "motion_s": SUCCESS_MOTION_S,
                  "hold_pads": np.int64(2)})
    df = load(tmp_path)
    assert list(df.columns) == TrialRecord.columns()
    assert len(df) == 4
    assert df["success"].dtype == bool
    for c in ("cycle_s", "motion_s", "perception_s", "confidence", "grasp_x"):
        assert df[c].dtype == np.float64, c
    assert df["seed"].dtype == np.int64 and df["n_objects"].dtype == np.int64
    assert df["success"].tolist() == [True, False, True, True]
    assert df["failure"].tolist() == ["", "missed", "", ""]
    assert df.loc[1, "cycle_s"] == pytest.approx(4.01)
    assert df.loc[2, "confidence"] == 0.75 and df.loc[2, "grasp_x"] == 0.1
    assert math.isnan(df.loc[0, "confidence"])  # NaN survives as null -> NaN
    assert df.loc[3, "arm"] == "rm65" and df.loc[3, "n_objects"] == 2
    # The file itself is strict JSON, one object per line.
    lines = strict_json_lines(tmp_path / results.TRIALS_FILE)
    assert len(lines) == 4 and lines[0]["confidence"] is None


def test_store_len_and_rows(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    assert len(store) == 0 and store.rows() == []
    store.append(rec(0))
    store.append(rec(1))
    assert len(store) == 2
    assert [r["trial_id"] for r in store.rows()] == ["t0000", "t0001"]


def test_torn_last_line_ignored_and_later_append_ok(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    for i in range(3):
        store.append(rec(i))
    path = tmp_path / results.TRIALS_FILE
    with open(path, "ab") as f:  # a crash in the middle of the 4th write
        f.write(b'{"trial_id": "t0003", "policy": "p", "su')
    df = load(tmp_path)
    assert df["trial_id"].tolist() == ["t0000", "t0001", "t0002"]

    # A store object that was already open repairs the tail before its next write.
    store.append(rec(4))
    df = load(tmp_path)
    assert df["trial_id"].tolist() == ["t0000", "t0001", "t0002", "t0004"]
    assert len(strict_json_lines(path)) == 4
    assert path.read_bytes().endswith(b"\n")

    # Reopening after a new tear truncates it at open, with a warning.
    with open(path, "ab") as f:
        f.write(b'{"trial_id": "t00')
    with pytest.warns(UserWarning, match="torn"):
        reopened = ResultStore(tmp_path)
    assert path.read_bytes().endswith(b"\n")
    reopened.append(rec(5))
    assert load(tmp_path)["trial_id"].tolist()[-1] == "t0005"
    assert len(strict_json_lines(path)) == 5


def test_file_of_only_a_torn_line_is_no_results(tmp_path: Path) -> None:
    (tmp_path / results.TRIALS_FILE).write_bytes(b'{"trial_id": "t0')
    with pytest.raises(NoResultsError, match="no complete record"):
        load(tmp_path)
    with pytest.warns(UserWarning, match="torn"):
        store = ResultStore(tmp_path)  # repairs to an empty file
    assert (tmp_path / results.TRIALS_FILE).read_bytes() == b""
    store.append(rec(0))
    assert len(load(tmp_path)) == 1


def test_corrupt_middle_line_of_an_unsealed_folder_warns_and_is_skipped(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    store.append(rec(0))
    unseal(tmp_path)  # as written before graspbench sealed its records (a sealed folder refuses the line)
    with open(tmp_path / results.TRIALS_FILE, "ab") as f:
        f.write(b"garbage{\n")
    store.append(rec(1))
    assert not store.sealed  # appending to an unsealed folder keeps it so
    with pytest.warns(UserWarning, match="unparsable"):
        df = load(tmp_path)
    assert df["trial_id"].tolist() == ["t0000", "t0001"]


def write_lines(path: Path, rows: list) -> None:
    """trials.jsonl from raw lines: dicts as JSON, bytes as they are."""
    with open(path / results.TRIALS_FILE, "wb") as f:
        for r in rows:
            f.write(r if isinstance(r, bytes) else (json.dumps(r) + "\n").encode())


def test_corrupt_middle_line_is_named_by_path_and_line(tmp_path: Path) -> None:
    path = tmp_path / results.TRIALS_FILE
    write_lines(tmp_path, [rec(0).to_row(), rec(1).to_row(), b'{"trial_id": "t0002", "pol\n', rec(3).to_row()])
    with pytest.warns(UserWarning) as seen:
        df = load(tmp_path)
    assert df["trial_id"].tolist() == ["t0000", "t0001", "t0003"]
    messages = [str(w.message) for w in seen]
    assert len(messages) == 1 and messages[0].startswith(f"{path}:3: unparsable line")
    (problem,) = ResultStore(tmp_path).problems()
    assert (problem.path, problem.line) == (path, 3)
    with pytest.raises(results.InvalidRecordError, match=f"{path}:3: unparsable"):
        load(tmp_path, strict=True)


def test_string_success_does_not_load_as_a_success(tmp_path: Path) -> None:
    path = tmp_path / results.TRIALS_FILE
    lying = {**rec(1, success=False).to_row(), "success": "false", "failure": ""}
    write_lines(tmp_path, [rec(0).to_row(), lying, rec(2).to_row()])
    with pytest.warns(UserWarning, match=rf"{path}:2: field 'success' must be a bool, got str 'false'"):
        df = load(tmp_path)
    assert df["trial_id"].tolist() == ["t0000", "t0002"]  # left out, not read as True
    (problem,) = ResultStore(tmp_path).problems()
    assert (problem.line, problem.field, problem.trial_id, problem.policy) == (2, "success", "t0001", "p")
    with pytest.raises(results.InvalidRecordError, match="success"):
        ResultStore(tmp_path).append({**rec(5).to_row(), "success": "true"})
    with pytest.raises(results.InvalidRecordError, match="success"):
        ResultStore(tmp_path).append({**rec(5).to_row(), "success": 1})


@pytest.mark.parametrize("field,value,kind", [
    ("seed", "3", "an integer"), ("seed", 3.0, "an integer"), ("attempt", True, "an integer"),
    ("cycle_s", "4.0", "a number or null"), ("lift_m", [0.1], "a number or null"),
    ("policy", 7, "a string"), ("failure", None, "a string"), ("success", None, "a bool"),
])
def test_field_types_checked_against_the_schema(tmp_path: Path, field: str, value, kind) -> None:
    bad = {**rec(1).to_row(), field: value}
    write_lines(tmp_path, [rec(0).to_row(), bad])
    with pytest.warns(UserWarning, match=rf":2: field '{field}' must be {kind}"):
        assert load(tmp_path)["trial_id"].tolist() == ["t0000"]
    with pytest.raises(results.InvalidRecordError, match=field) as err:
        ResultStore(tmp_path / "new").append(bad)
    assert err.value.field == field


@pytest.mark.parametrize("missing", ["lift_m", "slip_m", "turn_deg"])
def test_success_without_hold_figures_refused(tmp_path: Path, missing: str) -> None:
    store = ResultStore(tmp_path)
    with pytest.raises(results.InvalidRecordError, match=rf"lacks its hold figure\(s\) \['{missing}'\]"):
        store.append(rec(0, **{missing: float("nan")}))
    row = rec(0).to_row()
    del row[missing]
    with pytest.raises(results.InvalidRecordError, match=missing):
        store.append(row)
    assert store.rows() == [] and len(store) == 0
    store.append(rec(1, success=False, **{missing: float("nan")}))  # a failure needs no figures
    # On load of an unsealed folder, a success line without its figures is left out and named.
    old = tmp_path / "old"
    old.mkdir()
    write_lines(old, [rec(2).to_row(), {**rec(3).to_row(), missing: None}])
    with pytest.warns(UserWarning, match=rf":2: a successful trial lacks its hold figure\(s\) \['{missing}'\]"):
        assert load(old)["trial_id"].tolist() == ["t0002"]


def test_success_outside_the_trials_tolerances_refused(tmp_path: Path) -> None:
    from graspbench.trial.run import TrialParams

    p = TrialParams()
    store = ResultStore(tmp_path)  # no manifest, no trial given: the protocol's defaults
    assert store.tolerances == results.Tolerances(p.lift_height_m - p.lift_tol_m, p.slip_tol_m, p.turn_tol_deg)
    lowest = p.lift_height_m - p.lift_tol_m
    for bad, field in [(dict(lift_m=lowest - 1e-4), "lift_m"), (dict(slip_m=p.slip_tol_m), "slip_m"),
                       (dict(turn_deg=p.turn_tol_deg), "turn_deg"), (dict(lift_m=0.01, turn_deg=40.0), "lift_m")]:
        with pytest.raises(results.InvalidRecordError, match="outside the trial's tolerances") as err:
            store.append(rec(0, **bad))
        assert err.value.field == field
    assert len(store) == 0
    store.append(rec(0, lift_m=lowest, slip_m=p.slip_tol_m * 0.999, turn_deg=p.turn_tol_deg - 0.01))  # edges
    # The tolerances come from the trial parameters given ...
    low = ResultStore(tmp_path / "low", trial=TrialParams(lift_height_m=0.05, lift_tol_m=0.01))
    low.append(rec(0, lift_m=0.045))
    with pytest.raises(results.InvalidRecordError, match="lift_m = 0.0350 m is below 0.0400 m"):
        low.append(rec(1, lift_m=0.035))
    # ... or from the manifest's config["trial"] (as the runner writes it).
    ResultStore(tmp_path / "m").write_manifest({"trial": {"lift_height_m": 0.05, "lift_tol_m": 0.01,
                                                          "slip_tol_m": 0.002, "turn_tol_deg": 5.0}})
    m = ResultStore(tmp_path / "m")
    assert m.tolerances == results.Tolerances(0.04, 0.002, 5.0)
    with pytest.raises(results.InvalidRecordError, match="slip_m"):
        m.append(rec(0, lift_m=0.045, slip_m=0.003))
    m.append(rec(0, lift_m=0.045, slip_m=0.001, turn_deg=1.0))
    # load holds each success to the manifest's tolerances too (an unsealed folder leaves it out)
    unseal(m.out_dir)
    with open(m.path, "a") as f:
        f.write(json.dumps(rec(1, lift_m=0.045, slip_m=0.001, turn_deg=6.0).to_row()) + "\n")
    with pytest.warns(UserWarning, match=r":2: a successful trial outside the trial's tolerances: turn_deg = 6.00"):
        assert load(m.out_dir)["trial_id"].tolist() == ["t0000"]


def test_repair_rewrites_valid_records_and_keeps_a_backup(tmp_path: Path) -> None:
    path = tmp_path / results.TRIALS_FILE
    lines = [rec(0, policy="a").to_row(), rec(0, policy="b").to_row(),
             b"\x00\x00garbage\n",  # line 3: a torn write inside the file
             {**rec(1, policy="a").to_row(), "success": "false"},  # line 4
             rec(1, policy="b").to_row(),
             {**rec(0, policy="a").to_row(), "wall_s": 9.0},  # line 6: line 1 re-run (only host time differs)
             {**rec(2, policy="a").to_row(), "lift_m": None},  # line 7
             rec(2, policy="b").to_row()]
    write_lines(tmp_path, lines)
    old = path.read_bytes()
    store = ResultStore(tmp_path)
    assert ("t0001", "a") not in store.done_keys() and ("t0002", "a") not in store.done_keys()
    with pytest.warns(UserWarning, match="repaired") as seen:
        report = store.repair()
    assert "3, 4, 7" in str(seen[0].message) and str(report.backup) in str(seen[0].message)
    assert [p.line for p in report.problems] == [3, 4, 7]
    assert (report.kept, report.duplicates, report.rewritten) == (4, 1, True)
    assert report.rerun_keys == {("t0001", "a"), ("t0002", "a")}
    assert report.backup.parent == tmp_path and report.backup.name.startswith("trials.jsonl.bak-")
    assert report.backup.read_bytes() == old  # the old file, whole
    rows = strict_json_lines(path)
    assert [(r["trial_id"], r["policy"]) for r in rows] == [
        ("t0000", "a"), ("t0000", "b"), ("t0001", "b"), ("t0002", "b")]
    assert rows[0]["success"] is True and rows[0]["wall_s"] != 9.0  # the first copy of the duplicated key
    assert store.problems() == []
    assert store.done_keys() == {("t0000", "a"), ("t0000", "b"), ("t0001", "b"), ("t0002", "b")}
    assert not list(tmp_path.glob(".*.tmp"))
    # a clean file is left alone: no rewrite, no new backup
    again = store.repair()
    assert not again.rewritten and again.kept == 4
    assert len(list(tmp_path.glob("trials.jsonl.bak-*"))) == 1
    store.append(rec(1, policy="a"))  # the store appends to the new file
    assert len(load(tmp_path)) == 5


def test_no_results_errors(tmp_path: Path) -> None:
    with pytest.raises(NoResultsError, match="does not exist"):
        load(tmp_path)
    (tmp_path / results.TRIALS_FILE).write_text("")
    with pytest.raises(NoResultsError):
        load(tmp_path)
    assert issubclass(NoResultsError, FileNotFoundError)


_WRITER = """
import itertools, sys
from graspbench.record import TrialRecord
from graspbench.running.store import ResultStore
from tests.run_folders import SUCCESS_HOLD, SUCCESS_MOTION_S, SUCCESS_STAGES
store = ResultStore(sys.argv[1])
for i in itertools.count():
    store.append(TrialRecord(trial_id=f"t{i:06d}", policy="p", suite="kill", arm="ur5", seed=i, success=True,
                             cycle_s=4.0, motion_s=SUCCESS_MOTION_S, **SUCCESS_STAGES, **SUCCESS_HOLD,
                             detail="x" * 4000))
"""


def test_sigkill_mid_run_loses_nothing_written(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    err_path = tmp_path.parent / f"{tmp_path.name}_writer_stderr.txt"
    err = open(err_path, "wb")
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path)], env=env, stderr=err)
    path = tmp_path / results.TRIALS_FILE
    deadline = time.monotonic() + 20.0
    try:
        while time.monotonic() < deadline:
            if path.exists() and path.read_bytes().count(b"\n") >= 25:
                break
            if proc.poll() is not None:
                pytest.fail(f"writer exited early: {err_path.read_text()}")
            time.sleep(0.01)
        else:
            pytest.fail("writer produced too few records in 20 s")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        err.close()
    assert proc.returncode == -signal.SIGKILL

    complete = strict_json_lines(path)  # every fully written line parses
    assert len(complete) >= 25
    df = load(tmp_path)
    assert len(df) == len(complete)
    # No record is lost or reordered between the first and the last complete one.
    assert df["trial_id"].tolist() == [f"t{i:06d}" for i in range(len(df))]
    ResultStore(tmp_path).append(rec(999_999))
    assert len(load(tmp_path)) == len(complete) + 1


def test_a_rerun_copy_is_kept_once_and_clutter_attempts_are_kept(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    store.append(rec(0, success=True))
    store.append({**rec(0, success=True).to_row(), "perception_s": 0.5,  # a re-run: host time and
                  "lift_m": rec(0).lift_m + 1e-9})  # the last digits of a figure may differ
    for a in range(3):
        store.append(rec(7, mode="clutter", attempt=a, n_objects=5))
    df = load(tmp_path)
    assert len(df) == 4
    assert bool(df.loc[df["trial_id"] == "t0000", "success"].item()) is True
    assert df.loc[df["trial_id"] == "t0007", "attempt"].tolist() == [0, 1, 2]


def test_two_different_records_of_one_trial_are_refused_naming_both_lines(tmp_path: Path, capsys) -> None:
    """A forged success appended for a trial the run recorded as failed (or the reverse): table,
    compare, report and --resume refuse the folder; nothing is first-wins."""
    from graspbench.cli import main

    store = ResultStore(tmp_path)
    store.append(rec(0, policy="a", success=False))
    store.append(rec(1, policy="a"))
    store.append(rec(0, policy="a"))  # line 3: a success for the trial line 1 recorded as missed
    with pytest.raises(results.ConflictingRecordsError, match=r"lines 1 and 3: two different records of a on t0000"):
        load(tmp_path)
    with pytest.raises(results.ConflictingRecordsError, match="success is False in one, True in the other"):
        store.repair()
    assert main(["table", str(tmp_path)]) == 2
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln]
    assert line.startswith(f"graspbench table: {tmp_path / results.TRIALS_FILE} lines 1 and 3: ")


def test_done_keys_for_resume(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    assert store.done_keys() == set()
    store.append(rec(0, policy="a"))
    store.append(rec(1, policy="a"))
    store.append(rec(0, policy="b"))
    assert store.done_keys() == {("t0000", "a"), ("t0001", "a"), ("t0000", "b")}
    assert ResultStore(tmp_path).done_keys() == store.done_keys()


def test_invalid_records_rejected(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    with pytest.raises(ValueError, match="failure reason"):
        store.append(rec(0, success=False, failure=""))
    with pytest.raises(ValueError, match="failure reason"):
        store.append(rec(0, success=False, failure="gremlins"))
    with pytest.raises(ValueError, match="successful"):
        store.append(rec(0, success=True, failure="missed"))
    with pytest.raises(ValueError, match="unknown"):
        store.append({**rec(0).to_row(), "colour": "red"})
    with pytest.raises(ValueError, match="required"):
        store.append({"trial_id": "t", "policy": "p"})
    with pytest.raises(ValueError, match="trial_id"):
        store.append(rec(0, trial_id=""))
    with pytest.raises(TypeError):
        store.append(["not", "a", "record"])  # type: ignore[arg-type]
    assert not (tmp_path / results.TRIALS_FILE).exists() or store.rows() == []


def test_manifest_has_versions_and_commit(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    config = {"suite": "ur5_wrist_single", "policies": ["a", "b"], "trials": 100, "dt_s": 0.002}
    written = store.write_manifest(config)
    m = store.read_manifest()
    assert m == written
    assert m["config"] == config
    assert set(results.MANIFEST_PACKAGES) <= set(m["versions"])
    assert m["versions"]["numpy"] == np.__version__
    assert m["versions"]["pandas"] == pd.__version__
    assert m["versions"]["graspbench"]  # installed metadata or the package's __version__
    for v in m["versions"].values():
        assert v is None or isinstance(v, str)
    assert m["python"] == ".".join(map(str, sys.version_info[:3]))
    assert m["platform"]
    assert set(m["git"]) == {"commit", "dirty"}
    if m["git"]["commit"] is not None:
        assert len(m["git"]["commit"]) == 40 and int(m["git"]["commit"], 16) >= 0
        assert isinstance(m["git"]["dirty"], bool)
    ts = datetime.fromisoformat(m["created_utc"])
    assert ts.utcoffset() is not None and ts.utcoffset().total_seconds() == 0
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temp file


def test_manifest_missing_package_is_null(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(results, "MANIFEST_PACKAGES", (*results.MANIFEST_PACKAGES, "no-such-dist-xyz"))
    m = ResultStore(tmp_path).write_manifest({})
    assert m["versions"]["no-such-dist-xyz"] is None


def test_export_parquet_matches_jsonl(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    for i in range(5):
        store.append(rec(i, success=i % 2 == 0, confidence=i / 10))
    out = store.export_parquet()
    assert out == tmp_path / results.PARQUET_FILE
    back = pd.read_parquet(out)
    pd.testing.assert_frame_equal(back, load(tmp_path), check_dtype=False)
    assert back["success"].dtype == bool and back["cycle_s"].dtype == np.float64


def test_resume_repairs_the_file_and_reruns_the_bad_trials(tmp_path: Path) -> None:
    from graspbench.running.runner import run

    cols = ["trial_id", "policy", "success", "failure", "motion_s", "lift_m", "slip_m", "turn_deg"]
    out = run("ur5-wrist-single", ["random", "centroid-pca"], 2, seed=1, workers=1, out=tmp_path, progress=False)
    ref = load(out)[cols].sort_values(["trial_id", "policy"]).reset_index(drop=True)
    unseal(out)  # a folder written before graspbench sealed records (a sealed one refuses a changed line)
    path = out / results.TRIALS_FILE
    lines = path.read_bytes().split(b"\n")[:-1]
    assert len(lines) == 4
    row = json.loads(lines[1])
    row["success"] = str(row["success"]).lower()  # "true"/"false" as text
    lines[1] = json.dumps(row).encode()
    lines[2] = lines[2][: len(lines[2]) // 2]  # cut in the middle, inside the file
    path.write_bytes(b"\n".join(lines) + b"\n")
    old = path.read_bytes()
    with pytest.warns(UserWarning) as seen:
        assert len(load(out)) == 2
    assert [str(w.message).split(": ")[0] for w in seen] == [f"{path}:2", f"{path}:3"]
    assert "field 'success' must be a bool" in str(seen[0].message)
    from graspbench.running.runner import Unsealed

    with pytest.warns(Unsealed, match="not sealed either"), pytest.warns(UserWarning, match="repaired"):
        run("ur5-wrist-single", ["random", "centroid-pca"], 2, seed=1, workers=1, out=out, resume=True, progress=False)
    (backup,) = out.glob("trials.jsonl.bak-*")
    assert backup.read_bytes() == old
    assert len(strict_json_lines(path)) == 4 and ResultStore(out).problems() == []
    again = load(out)[cols].sort_values(["trial_id", "policy"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(again, ref)
