"""`table`, `compare`, `report` and `run --resume` on a run folder whose seal does not hold: refused
in one line naming the file and the line; an unsealed folder (written before graspbench sealed
records) is read, and `table` says it is unsealed."""

import json
import shutil

import pytest

from graspbench.cli import main
from graspbench.running.runner import run
from graspbench.running.seal import KEY_FILE
from tests.run_folders import unseal

SUITE = "ur5-wrist-single"


@pytest.fixture(scope="module")
def sealed_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sealed")
    run(SUITE, ["oracle", "random"], 2, seed=0, workers=1, out=out, progress=False)
    return out


def copy_of(run_dir, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(run_dir, out, ignore=shutil.ignore_patterns(".graspbench.lock"))
    return out


def argv(command: str, out, tmp_path) -> list[str]:
    return {"table": ["table", str(out)],
            "compare": ["compare", str(out), "oracle", "random"],
            "report": ["report", str(out), "--out", str(tmp_path / "rep"), "--gallery", "0", "--no-progress"],
            "resume": ["run", "--suite", SUITE, "--policy", "oracle", "--policy", "random", "--trials", "2",
                       "--workers", "1", "--out", str(out), "--resume", "--no-progress"]}[command]


def one_line(capsys) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize("command", ["table", "compare", "report", "resume"])
def test_a_changed_record_is_refused_in_one_line_naming_the_file_and_the_line(sealed_run, tmp_path, capsys, command):
    out = copy_of(sealed_run, tmp_path)
    path = out / "trials.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if not json.loads(ln)["success"])
    row = json.loads(lines[i])
    row.update(success=True, failure="")  # a miss turned into a success, its seal kept
    lines[i] = json.dumps(row) + "\n"
    path.write_text("".join(lines))
    old = path.read_bytes()
    assert main(argv(command, out, tmp_path)) == 2
    prog = "run" if command == "resume" else command
    assert one_line(capsys) == (f"graspbench {prog}: {path} line {i + 1}: the seal does not match (the record was "
                                f"changed, inserted or reordered after the run wrote it)")
    assert path.read_bytes() == old and not list(out.glob("trials.jsonl.bak-*"))  # nothing repaired


def test_a_forged_line_appended_is_refused_by_table(sealed_run, tmp_path, capsys):
    out = copy_of(sealed_run, tmp_path)
    path = out / "trials.jsonl"
    first = json.loads(path.read_text().splitlines()[0])
    forged = {k: v for k, v in first.items() if k != "seal"}
    forged["trial_id"] = f"{SUITE}-s0-0002"
    with open(path, "a") as f:
        f.write(json.dumps(forged) + "\n")
    assert main(["table", str(out)]) == 2
    assert one_line(capsys) == (f"graspbench table: {path} line 5: the record has no seal, but the folder is sealed "
                                f"({out / KEY_FILE}): it was added after the run wrote its records")


def test_a_rewritten_manifest_or_a_deleted_key_is_refused_by_table(sealed_run, tmp_path, capsys):
    out = copy_of(sealed_run, tmp_path)
    manifest = out / "manifest.json"
    m = json.loads(manifest.read_text())
    m["config"]["trials"] = 1
    manifest.write_text(json.dumps(m, indent=2))
    assert main(["table", str(out)]) == 2
    assert one_line(capsys) == (f"graspbench table: {manifest}: the seal does not match (the manifest was changed "
                                f"after the run wrote it)")
    shutil.copy(sealed_run / "manifest.json", manifest)
    assert main(["table", str(out)]) == 0
    capsys.readouterr()
    (out / KEY_FILE).unlink()
    assert main(["table", str(out)]) == 2
    assert "key file" in one_line(capsys)


def test_a_conflicting_duplicate_is_refused_by_table_in_one_line(tmp_path, capsys):
    from graspbench.record import TrialRecord
    from graspbench.running.store import ResultStore

    store = ResultStore(tmp_path)
    for failure in ("missed", "collision"):  # two outcomes of one trial, both sealed by the key's holder
        store.append(TrialRecord(trial_id="t-s0-0000", policy="random", suite="t", arm="ur5", seed=1, failure=failure))
    assert main(["table", str(tmp_path)]) == 2
    assert one_line(capsys).startswith(f"graspbench table: {tmp_path / 'trials.jsonl'} lines 1 and 2: two different "
                                       f"records of random on t-s0-0000 (attempt 0): failure is 'missed' in one, "
                                       f"'collision' in the other")


def test_table_notes_an_unsealed_folder_and_reads_it(sealed_run, tmp_path, capsys):
    assert main(["table", str(sealed_run)]) == 0
    assert "unsealed" not in capsys.readouterr().err
    out = unseal(copy_of(sealed_run, tmp_path))
    assert main(["table", str(out)]) == 0
    captured = capsys.readouterr()
    assert "| oracle |" in captured.out and "| random |" in captured.out
    notes = [ln for ln in captured.err.splitlines() if "unsealed" in ln]
    assert notes == [f"graspbench table: note: {out} is unsealed (written before graspbench sealed its records): "
                     f"nothing shows whether its records were changed since"]
