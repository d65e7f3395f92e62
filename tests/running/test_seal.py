"""The seal of a run folder: every record line and the manifest sealed under the run's own key,
checked on every read; a success the trial cannot have produced refused on append and on load."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest

from graspbench.record import InvalidRecordError, TrialRecord
from graspbench.running import seal
from graspbench.running import store as results
from graspbench.running.seal import KEY_FILE, SEAL_FIELD, SealError
from graspbench.running.store import ConflictingRecordsError, ResultStore, load, read_manifest, sealed
from tests.run_folders import SUCCESS_HOLD, SUCCESS_MOTION_S, SUCCESS_STAGES, unseal


def rec(i: int, policy: str = "p", success: bool = True, **kw) -> TrialRecord:
    """A valid record of trial i; a success with the figures and stage durations of a real one."""
    fields = dict(trial_id=f"t{i:04d}", policy=policy, suite="unit", arm="ur5", seed=i, success=success,
                  failure="" if success else "missed", motion_s=SUCCESS_MOTION_S if success else 3.9,
                  **(dict(SUCCESS_HOLD, **SUCCESS_STAGES) if success else {}))
    fields.update(kw)
    return TrialRecord(**fields)


def sealed_folder(path: Path, n: int = 3) -> ResultStore:
    """A sealed run folder of a manifest and ``n`` records (odd trials failed)."""
    store = ResultStore(path)
    store.write_manifest({"suite": "unit", "policies": ["p"], "trials": n, "seed": 0})
    for i in range(n):
        store.append(rec(i, success=i % 2 == 0))
    return store


def lines_of(path: Path) -> list[bytes]:
    return (path / results.TRIALS_FILE).read_bytes().split(b"\n")[:-1]


def write_lines_of(path: Path, lines: list[bytes]) -> None:
    (path / results.TRIALS_FILE).write_bytes(b"".join(line + b"\n" for line in lines))


def test_a_new_folder_gets_its_own_key_and_every_line_and_the_manifest_a_seal(tmp_path: Path) -> None:
    store = sealed_folder(tmp_path / "a")
    key_file = tmp_path / "a" / KEY_FILE
    assert store.sealed and sealed(tmp_path / "a") and key_file.is_file()
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    key = seal.read_key(tmp_path / "a")
    assert len(key) == seal.KEY_BYTES
    assert seal.read_key(sealed_folder(tmp_path / "b").out_dir) != key  # a key of its own per run folder
    rows = [json.loads(line) for line in lines_of(tmp_path / "a")]
    assert all(seal.is_seal(r[SEAL_FIELD]) for r in rows) and len({r[SEAL_FIELD] for r in rows}) == 3
    assert seal.is_seal(json.loads((tmp_path / "a" / results.MANIFEST_FILE).read_text())[SEAL_FIELD])
    # what is read back is the record alone: the seal is no column, and the manifest has none
    df = load(tmp_path / "a")
    assert list(df.columns) == TrialRecord.columns() and len(df) == 3
    assert SEAL_FIELD not in store.read_manifest() and SEAL_FIELD not in read_manifest(tmp_path / "a")
    assert [r["trial_id"] for r in store.rows()] == ["t0000", "t0001", "t0002"]


@pytest.mark.parametrize("how", ["no seal", "the last line's seal", "a made-up seal"])
def test_a_forged_success_appended_is_refused_naming_the_file_and_the_line(tmp_path: Path, how: str) -> None:
    store = sealed_folder(tmp_path)
    lines = lines_of(tmp_path)
    forged = {**rec(3).to_row(), "lift_m": 0.118}
    forged = {k: (None if isinstance(v, float) and v != v else v) for k, v in forged.items()}
    if how != "no seal":
        forged[SEAL_FIELD] = json.loads(lines[-1])[SEAL_FIELD] if how == "the last line's seal" else "ab" * 32
    write_lines_of(tmp_path, [*lines, json.dumps(forged).encode()])
    path = tmp_path / results.TRIALS_FILE
    why = "the record has no seal, but the folder is sealed" if how == "no seal" else "the seal does not match"
    for read in (lambda: load(tmp_path), store.rows, store.done_keys, store.repair, ResultStore(tmp_path).load):
        with pytest.raises(SealError, match=f"^{path} line 4: {why}"):
            read()
    assert lines_of(tmp_path)[:3] == lines  # repair refused: nothing rewritten


def test_an_edited_field_in_a_sealed_line_is_refused(tmp_path: Path) -> None:
    sealed_folder(tmp_path)
    lines = lines_of(tmp_path)
    row = json.loads(lines[1])  # t0001, a miss
    row.update(success=True, failure="", **SUCCESS_HOLD, **SUCCESS_STAGES, motion_s=SUCCESS_MOTION_S)
    write_lines_of(tmp_path, [lines[0], json.dumps(row).encode(), lines[2]])
    with pytest.raises(SealError, match=rf"^{tmp_path / results.TRIALS_FILE} line 2: the seal does not match \(the "
                                        r"record was changed, inserted or reordered after the run wrote it\)$"):
        load(tmp_path)
    # a change the JSON parser reads the same (spacing, key order) is no change to the record
    same = json.loads(lines[1])
    write_lines_of(tmp_path, [lines[0], json.dumps(dict(reversed(list(same.items()))), indent=None,
                                                   separators=(",", ":")).encode(), lines[2]])
    assert len(load(tmp_path)) == 3


def test_reordered_or_removed_lines_are_refused(tmp_path: Path) -> None:
    sealed_folder(tmp_path)
    lines = lines_of(tmp_path)
    path = tmp_path / results.TRIALS_FILE
    write_lines_of(tmp_path, [lines[1], lines[0], lines[2]])
    with pytest.raises(SealError, match=f"^{path} line 1: the seal does not match"):
        load(tmp_path)
    write_lines_of(tmp_path, [lines[0], lines[2]])  # the middle record removed
    with pytest.raises(SealError, match=f"^{path} line 2: the seal does not match"):
        load(tmp_path)
    write_lines_of(tmp_path, lines + [lines[1]])  # one copied to the end
    with pytest.raises(SealError, match=f"^{path} line 4: the seal does not match"):
        load(tmp_path)


def test_a_damaged_line_in_a_sealed_folder_is_refused(tmp_path: Path) -> None:
    sealed_folder(tmp_path)
    lines = lines_of(tmp_path)
    write_lines_of(tmp_path, [lines[0], b"garbage{", lines[1], lines[2]])
    with pytest.raises(SealError, match=f"^{tmp_path / results.TRIALS_FILE} line 2: unparsable line"):
        load(tmp_path)


def test_a_line_moved_from_another_run_is_refused(tmp_path: Path) -> None:
    sealed_folder(tmp_path / "a")
    sealed_folder(tmp_path / "b", n=4)
    write_lines_of(tmp_path / "a", [*lines_of(tmp_path / "a"), lines_of(tmp_path / "b")[3]])
    with pytest.raises(SealError, match="line 4: the seal does not match"):
        load(tmp_path / "a")


def test_a_rewritten_manifest_is_refused(tmp_path: Path) -> None:
    store = sealed_folder(tmp_path)
    path = tmp_path / results.MANIFEST_FILE
    m = json.loads(path.read_text())
    m["config"]["trials"] = 1  # fewer trials planned: no "Incomplete run" for a cut-short one
    path.write_text(json.dumps(m, indent=2))
    changed = rf"^{path}: the seal does not match \(the manifest was changed after the run wrote it\)$"
    for read in (lambda: load(tmp_path), lambda: read_manifest(tmp_path), store.read_manifest, store.rows,
                 lambda: store.record_extra("x", 1)):
        with pytest.raises(SealError, match=changed):
            read()
    del m[SEAL_FIELD]
    path.write_text(json.dumps(m, indent=2))
    with pytest.raises(SealError, match=f"^{path}: the manifest has no seal, but the folder is sealed"):
        load(tmp_path)
    path.write_text("{not json")
    with pytest.raises(SealError, match=f"^{path}: unparsable"):
        load(tmp_path)


def test_the_run_s_own_manifest_rewrites_keep_it_sealed(tmp_path: Path) -> None:
    store = sealed_folder(tmp_path)
    store.record_resume({"trials": 6})
    store.record_extra("reran", [{"trial_id": "t0001", "policy": "p"}])
    assert read_manifest(tmp_path)["resumes"][0]["trials"] == 6 and len(load(tmp_path)) == 3


def test_a_deleted_key_file_is_refused(tmp_path: Path) -> None:
    sealed_folder(tmp_path)
    (tmp_path / KEY_FILE).unlink()
    path = tmp_path / results.TRIALS_FILE
    with pytest.raises(SealError, match=f"{results.MANIFEST_FILE}: the manifest is sealed, but the folder's key "
                                        f"file {tmp_path / KEY_FILE} is missing"):
        load(tmp_path)
    (tmp_path / results.MANIFEST_FILE).unlink()  # the manifest gone too: the records still say they are sealed
    with pytest.raises(SealError, match=f"^{path} line 1: the record is sealed, but the folder's key file "
                                        f"{tmp_path / KEY_FILE} is missing"):
        load(tmp_path)
    assert not sealed(tmp_path)


def test_a_key_file_beside_unsealed_records_is_refused(tmp_path: Path) -> None:
    sealed_folder(tmp_path)
    unseal(tmp_path)
    assert len(load(tmp_path)) == 3  # a folder as written before graspbench sealed records
    seal.create_key(tmp_path)
    with pytest.raises(SealError, match="^" + str(tmp_path / results.MANIFEST_FILE) + ": the manifest has no seal"):
        load(tmp_path)
    (tmp_path / results.MANIFEST_FILE).unlink()
    with pytest.raises(SealError, match="line 1: the record has no seal, but the folder is sealed"):
        load(tmp_path)
    with pytest.raises(SealError, match="its last line has no seal"):
        ResultStore(tmp_path).append(rec(9))
    (tmp_path / KEY_FILE).write_text("not a key\n")
    with pytest.raises(SealError, match=f"^{tmp_path / KEY_FILE}: not a key"):
        load(tmp_path)


def test_an_unsealed_folder_loads_and_stays_unsealed(tmp_path: Path) -> None:
    store = sealed_folder(tmp_path)
    unseal(tmp_path)
    assert not sealed(tmp_path) and not store.sealed
    assert load(tmp_path)["trial_id"].tolist() == ["t0000", "t0001", "t0002"]
    store.append(rec(3, success=False))
    store.write_manifest({"suite": "unit"})
    assert not sealed(tmp_path) and SEAL_FIELD not in lines_of(tmp_path)[-1].decode()
    assert SEAL_FIELD not in json.loads((tmp_path / results.MANIFEST_FILE).read_text())
    assert len(load(tmp_path)) == 4


def test_a_torn_last_line_is_tolerated_and_the_next_append_keeps_the_chain(tmp_path: Path) -> None:
    store = sealed_folder(tmp_path)
    path = tmp_path / results.TRIALS_FILE
    with open(path, "ab") as f:  # a crash in the middle of the 4th write
        f.write(lines_of(tmp_path)[0][:40])
    assert len(load(tmp_path)) == 3 and len(store.rows()) == 3  # checked up to the last complete line
    store.append(rec(3, success=False))  # the open store cuts the torn line, then chains from line 3
    assert load(tmp_path)["trial_id"].tolist() == ["t0000", "t0001", "t0002", "t0003"]
    with open(path, "ab") as f:
        f.write(b'{"trial_id": "t00')
    with pytest.warns(UserWarning, match="torn"):
        reopened = ResultStore(tmp_path)
    reopened.append(rec(4))
    assert len(load(tmp_path)) == 5 and len(lines_of(tmp_path)) == 5


def test_repair_drops_duplicates_and_seals_the_rewritten_file(tmp_path: Path) -> None:
    store = sealed_folder(tmp_path)
    store.append({**rec(0).to_row(), "wall_s": 9.0})  # line 4: a re-run copy of line 1 (only host time differs)
    store.append(rec(3, success=False))
    with pytest.warns(UserWarning, match="repaired"):
        report = store.repair()
    assert (report.kept, report.duplicates) == (4, 1) and report.backup.exists()
    assert load(tmp_path)["trial_id"].tolist() == ["t0000", "t0001", "t0002", "t0003"]
    store.append(rec(4))  # the chain goes on from the resealed file
    assert len(load(tmp_path)) == 5


def test_two_sealed_records_of_one_trial_with_different_outcomes_are_refused(tmp_path: Path) -> None:
    store = sealed_folder(tmp_path)
    store.append(rec(1))  # line 4: a success of the trial line 2 recorded as missed, sealed by the key's holder
    with pytest.raises(ConflictingRecordsError, match=f"^{tmp_path / results.TRIALS_FILE} lines 2 and 4: two "
                                                      f"different records of p on t0001"):
        load(tmp_path)


# --------------------------------------------------------------------------- a success the trial cannot give


def test_append_refuses_a_success_without_the_lift_and_the_hold(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    with pytest.raises(InvalidRecordError, match=r"a success the trial cannot have produced: lift_s = 0.0000 s, "
                                                 r"shorter than the protocol's lift \(at least 0.9000 s\); hold_s = "
                                                 r"0.0000 s, not the protocol's hold of 2.0000 s") as err:
        store.append(rec(0, lift_s=0.0, hold_s=0.0, motion_s=SUCCESS_MOTION_S - 2.9))
    assert err.value.field == "lift_s"
    refused = [(dict(hold_pads=-1), "hold_pads"), (dict(hold_pads=1), "hold_pads"),
               (dict(hold_s=2.004, motion_s=SUCCESS_MOTION_S + 0.004), "hold_s"),  # two steps more
               (dict(lift_s=0.896, motion_s=SUCCESS_MOTION_S - 0.004), "lift_s"),
               (dict(motion_s=SUCCESS_MOTION_S + 1.0), "motion_s")]
    for change, field in refused:
        with pytest.raises(InvalidRecordError, match="cannot have produced") as err:
            store.append(rec(0, **change))
        assert err.value.field == field, change
    assert len(store) == 0 and not (tmp_path / results.TRIALS_FILE).exists()
    store.append(rec(0, lift_s=1.3, motion_s=SUCCESS_MOTION_S + 0.4))  # a lift slowed by the joint limits
    store.append(rec(1, success=False, lift_s=0.0, hold_s=0.0))  # a failure need not have lifted
    with pytest.raises(InvalidRecordError, match="carries a 'seal' field"):
        store.append({**rec(2).to_row(), SEAL_FIELD: "ab" * 32})
    assert len(load(tmp_path)) == 2


def test_the_trial_s_own_parameters_set_the_lift_and_hold_a_success_needs(tmp_path: Path) -> None:
    from graspbench.params import TrialParams

    short = ResultStore(tmp_path / "short", trial=TrialParams(lift_height_m=0.10, hold_s=0.0), timestep_s=0.002)
    short.append(rec(0, lift_s=0.75, hold_s=0.002, motion_s=SUCCESS_MOTION_S - 0.15 - 1.998))  # vgn-pile's
    with pytest.raises(InvalidRecordError, match="hold_s"):
        short.append(rec(1))
    # ... or the manifest's config["trial"] and config["scene"], as the runner writes them
    m = ResultStore(tmp_path / "m")
    m.write_manifest({"trial": {"lift_height_m": 0.10, "hold_s": 1.0}, "scene": {"timestep": 0.004}})
    assert (m.evidence.hold_s, m.evidence.min_lift_s, m.evidence.step_s) == pytest.approx((1.0, 0.752, 0.004))


def test_loading_a_sealed_folder_refuses_an_implausible_success_naming_the_file_and_the_line(tmp_path: Path) -> None:
    """What a policy that reads the key (one run in the run's own process) can write: a sealed line
    of a success without the lift and the hold."""
    store = sealed_folder(tmp_path)
    key, lines = seal.read_key(tmp_path), lines_of(tmp_path)
    forged = rec(3, lift_s=0.0, hold_s=0.0, hold_pads=-1, motion_s=SUCCESS_MOTION_S - 2.9).to_row()
    row = {k: (None if isinstance(v, float) and v != v else v) for k, v in forged.items()}
    row[SEAL_FIELD] = seal.record_seal(key, json.loads(lines[-1])[SEAL_FIELD], row)
    write_lines_of(tmp_path, [*lines, json.dumps(row).encode()])
    with pytest.raises(InvalidRecordError, match=rf"^{tmp_path / results.TRIALS_FILE} line 4: a success the trial "
                                                 r"cannot have produced: lift_s = 0.0000 s"):
        load(tmp_path)
    for read in (store.rows, store.problems):  # refused, not left out
        with pytest.raises(InvalidRecordError, match="line 4"):
            read()


def test_old_records_without_hold_pads_still_load(tmp_path: Path) -> None:
    row = {k: v for k, v in rec(0).to_row().items() if k != "hold_pads"}  # written before the field existed
    (tmp_path / results.TRIALS_FILE).write_text(json.dumps({k: (None if v != v else v) for k, v in row.items()}) + "\n")
    df = load(tmp_path)
    assert df["hold_pads"].tolist() == [-1] and bool(df["success"].iloc[0])


def test_a_resumed_run_continues_the_chain(tmp_path: Path) -> None:
    from graspbench.running.runner import ResumeChanged, run

    out = run("ur5-wrist-single", ["oracle"], 3, seed=0, workers=1, out=tmp_path, progress=False)
    key, first = seal.read_key(out), lines_of(out)
    with pytest.warns(ResumeChanged, match="adds trials 3-5"):
        run("ur5-wrist-single", ["oracle"], 6, seed=0, workers=1, out=out, resume=True, progress=False)
    df = load(out)  # every seal checked
    assert df["trial_id"].tolist() == [f"ur5-wrist-single-s0-{k:04d}" for k in range(6)]
    assert seal.read_key(out) == key and lines_of(out)[:3] == first  # the same chain, appended to
    assert read_manifest(out)["resumes"][0]["trials"] == 6
    assert df["success"].any() and (df.loc[df["success"], "hold_pads"] == 2).all()
