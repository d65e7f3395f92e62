"""The command line as a user runs it: objects, scene, table, render-trial, render-grasps."""

import json
import shutil

import cv2
import numpy as np
import pytest

from graspbench.cli import main
from graspbench.running.runner import run


def test_objects_json(capsys):
    assert main(["objects", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) >= 30
    assert {"name", "category", "size_m", "mass_kg", "n_parts"} <= set(rows[0])


def test_scene_png_and_json(tmp_path, capsys):
    out = tmp_path / "scene.png"
    assert main(["scene", "--suite", "clutter-low", "--seed", "3", "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert len(info["objects"]) == 3
    for ob in info["objects"]:
        assert len(ob["position"]) == 3 and len(ob["quat_wxyz"]) == 4 and ob["category"]
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] > 2 * img.shape[0]  # RGB | depth | overview side by side
    # the same command twice prints the same poses
    main(["scene", "--suite", "clutter-low", "--seed", "3", "--json"])
    assert json.loads(capsys.readouterr().out)["objects"] == info["objects"]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    run("ur5-wrist-single", ["oracle", "random"], 4, seed=1, workers=1, out=out, progress=False)
    return out


@pytest.mark.parametrize("fmt,needle", [("md", "| Algorithm |"), ("csv", "Algorithm,"), ("latex", "\\toprule")])
def test_table_formats(small_run, capsys, fmt, needle):
    assert main(["table", str(small_run), "--format", fmt]) == 0
    text = capsys.readouterr().out
    assert needle in text and "oracle" in text and "random" in text
    assert "/4" in text  # Physical Grasp as k/n


def test_table_detail_and_plot(small_run, tmp_path, capsys):
    png, cal = tmp_path / "summary.png", tmp_path / "calibration.png"
    assert main(["table", str(small_run), "--detail", "--plot", str(png), "--calibration", str(cal)]) == 0
    assert "CI" in capsys.readouterr().out
    assert cv2.imread(str(png)) is not None and cv2.imread(str(cal)) is not None


def test_render_trial_writes_keyframes(tmp_path, capsys):
    assert main(["render-trial", "--suite", "ur5-wrist-single", "--policy", "oracle", "--index", "0",
                 "--out", str(tmp_path)]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["policy"] == "oracle"
    for name in ("observation", "approach", "close", "lift", "place", "keyframes"):
        assert cv2.imread(str(tmp_path / f"{name}.png")) is not None, name


def _video_frames(path) -> list:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), f"cv2 cannot open {path}"
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame.astype(float))
    cap.release()
    return frames


def test_render_trial_video_films_the_keyframes_trial(tmp_path, capsys):
    from graspbench.policies.registry import load_policy
    from graspbench.running.runner import trial_seed
    from graspbench.trial.run import run_trial
    from graspbench.world.suite import load_suite

    video, frames_dir = tmp_path / "trial.mp4", tmp_path / "frames"
    assert main(["render-trial", "--suite", "ur5-wrist-single", "--policy", "oracle", "--index", "1",
                 "--out", str(frames_dir), "--video", str(video), "--fps", "10", "--video-size", "320x240"]) == 0
    captured = capsys.readouterr()
    rec = json.loads(captured.out)
    assert rec["success"] and f"wrote {video} (" in captured.err
    frames = _video_frames(video)
    # one frame every 0.1 simulated seconds of the whole motion, home -> home
    assert len(frames) > 40 and abs(len(frames) - rec["motion_s"] * 10) <= 2
    assert all(f.shape == (240, 320, 3) for f in frames)
    steps = [np.abs(frames[i + 5] - frames[i]).mean() for i in range(0, len(frames) - 5, 5)]
    assert max(steps) > 3.0 and sum(s > 0.5 for s in steps) >= len(steps) // 2  # the arm moves
    # the video's last frame is the keyframes' "home" of the same trial: the object placed, the arm back
    home = cv2.resize(cv2.imread(str(frames_dir / "home.png")), (320, 240), interpolation=cv2.INTER_AREA).astype(float)
    moved = np.abs(frames[0] - home).max(axis=2) > 40  # where the object stood, and where it was placed
    assert moved.sum() > 50
    assert np.abs(frames[-1] - home).max(axis=2)[moved].mean() < 0.3 * np.abs(frames[0] - home).max(axis=2)[moved].mean()
    # filming changes nothing: the trial run without a camera gives the same record
    suite = load_suite("ur5-wrist-single")
    plain = run_trial(suite.scene, suite.name, trial_seed(0, 1), load_policy("oracle"), "oracle", rec["trial_id"],
                      suite.trial)[0]
    assert (plain.success, plain.object, plain.motion_s) == (rec["success"], rec["object"], rec["motion_s"])


def test_render_trial_needs_somewhere_to_write(tmp_path, capsys):
    assert main(["render-trial", "--suite", "ur5-wrist-single", "--policy", "oracle"]) == 2
    assert "--out FOLDER" in _one_line(capsys)
    assert main(["render-trial", "--suite", "ur5-wrist-single", "--policy", "oracle", "--video", str(tmp_path / "v.mp4"),
                 "--fps", "0"]) == 2
    assert "--fps" in _one_line(capsys)
    from graspbench.analysis.video import TrialVideo, VideoError

    with pytest.raises(VideoError, match="size"):
        TrialVideo(tmp_path / "v.mp4", size=(8, 8))


def test_render_grasps_is_a_row_per_trial_and_a_column_per_policy(tmp_path, capsys):
    from graspbench.running.runner import trial_seed
    from graspbench.trial.run import first_observation
    from graspbench.world.suite import load_suite

    out = tmp_path / "sheet.png"
    assert main(["render-grasps", "--suite", "ur5-wrist-single", "--policy", "oracle", "--policy", "random:n_grasps=1",
                 "--trials", "2", "--size", "100", "--out", str(out)]) == 0
    assert "2 trials x 2 policies" in capsys.readouterr().out
    img = cv2.imread(str(out))[:, :, ::-1]
    assert img.shape == (200, 200, 3)
    spec = load_suite("ur5-wrist-single").scene
    t0, t1 = (cv2.resize(first_observation(spec, trial_seed(0, k))[1].rgb, (100, 100), interpolation=cv2.INTER_AREA)
              .astype(float) for k in (0, 1))
    # where the two trials' captures differ (their objects), the second row is trial 1's capture
    differ = np.abs(t1 - t0).max(axis=2) > 40
    differ[:25] = False  # under the label box
    assert differ.sum() > 20
    row = img[100:, :100].astype(float)
    assert np.abs(row - t1)[differ].mean() < 0.5 * np.abs(row - t0)[differ].mean()
    # --first 1: the sheet starts at trial 1, the same row as the full sheet's second
    one = tmp_path / "one.png"
    assert main(["render-grasps", "--suite", "ur5-wrist-single", "--policy", "oracle", "--policy", "random:n_grasps=1",
                 "--first", "1", "--trials", "1", "--size", "100", "--out", str(one)]) == 0
    assert "1 trials from trial 1 x 2 policies" in capsys.readouterr().out
    assert np.array_equal(cv2.imread(str(one))[:, :, ::-1], img[100:])


def test_broken_user_mesh_is_one_clear_line(tmp_path, capsys):
    (tmp_path / "bad.stl").write_text("not a mesh")
    assert main(["objects", "--set", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "bad.stl" in err and "Traceback" not in err


def test_category_table_and_compare(small_run, capsys):
    assert main(["table", str(small_run), "--by-category"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("| Algorithm |") and "oracle" in text and "/" in text
    # single-object trials name their object and category on every record, failures included
    from graspbench.running.store import load

    df = load(small_run)
    assert (df["category"] != "").all()
    assert main(["compare", str(small_run), "oracle", "random"]) == 0
    out = capsys.readouterr().out
    assert "McNemar p =" in out and "4 paired trials" in out


# ----------------------------------------------------------------------------- bad input: one line, exit 2


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("flag,value", [("--seed", "-1"), ("--workers", "0"), ("--trials", "0"),
                                        ("--trial-timeout", "0")])
def test_run_rejects_bad_numbers_naming_the_flag(tmp_path, capsys, flag, value):
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", flag, value,
                 "--out", str(tmp_path / "run")]) == 2
    err = _one_line(capsys)
    assert err.startswith("graspbench run: ") and flag in err and repr(value) in err
    assert not (tmp_path / "run").exists()


def test_run_rejects_the_same_policy_twice(tmp_path, capsys):
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", "--policy", "random",
                 "--out", str(tmp_path / "run")]) == 2
    assert "'random' is given twice" in _one_line(capsys)


def test_run_rejects_an_out_that_is_not_a_writable_folder(tmp_path, capsys):
    import os

    (tmp_path / "file").write_text("")
    for out, needle in ((tmp_path / "file", "is not a folder"), (tmp_path / "file" / "sub", "Not a directory")):
        assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", "--out", str(out)]) == 2
        assert needle in _one_line(capsys)
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            assert main(["run", "--suite", "ur5-wrist-single", "--policy", "random", "--out", str(ro / "run")]) == 2
            assert "Permission denied" in _one_line(capsys)
        finally:
            ro.chmod(0o700)


def test_compare_names_the_policies_a_run_holds(tmp_path, capsys):
    from graspbench.record import TrialRecord
    from graspbench.running.store import ResultStore

    store = ResultStore(tmp_path)
    for policy in ("oracle", "random"):
        store.append(TrialRecord(trial_id="t-s0-0000", policy=policy, suite="t", arm="ur5", seed=1, failure="missed"))
    assert main(["compare", str(tmp_path), "oracle", "ggcnn"]) == 2
    err = _one_line(capsys)
    assert "'ggcnn'" in err and "oracle, random" in err
    assert main(["compare", str(tmp_path), "oracle", "oracle"]) == 2
    assert "two different policies" in _one_line(capsys)


def test_policies_lists_each_ones_options(capsys):
    assert main(["policies"]) == 0
    out = capsys.readouterr().out
    assert "random" in out and "n_grasps" in out and "top-surface" in out


@pytest.mark.parametrize("argv,needle", [
    (["objects", "--set", "/no/such/folder"], "unknown object set"),
    (["objects", "--set", ".", "--scale", "-1"], "scale must be a positive number"),
])
def test_objects_bad_set_is_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and err.startswith("graspbench objects:")


# --------------------------------------------------------------------------- the first table a user sees

BROKEN_PLUGIN = '''
from graspbench.policies.api import Policy


class Broken(Policy):
    name = "broken"

    def predict(self, obs):
        raise RuntimeError("my bug in predict")
'''


@pytest.fixture(scope="module")
def broken_run(tmp_path_factory):
    """3 trials of the oracle, random and a plugin whose predict raises every time, via the CLI."""
    root = tmp_path_factory.mktemp("broken")
    (root / "broken.py").write_text(BROKEN_PLUGIN)
    out = root / "run"
    argv = ["run", "--suite", "ur5-wrist-single", "--policy", "oracle", "--policy", "random",
            "--policy", f"{root / 'broken.py'}:Broken", "--trials", "3", "--workers", "1", "--out", str(out),
            "--no-progress"]
    return out, argv


def test_run_shows_each_policy_s_failures_and_warns_of_a_broken_one(broken_run, capsys):
    out, argv = broken_run
    assert main(argv) == 0
    cap = capsys.readouterr()
    rows = [ln.split("|")[1].strip() for ln in cap.out.splitlines() if ln.startswith("| ") and "Algorithm" not in ln]
    assert rows[0] == "oracle"  # ranked by success: the oracle first, whatever the Final Score says
    assert "- broken: policy_error x3 (policy raised RuntimeError: my bug in predict)" in cap.out
    assert "- random: missed x" in cap.out
    warning = [ln for ln in cap.err.splitlines() if "warning" in ln]
    assert len(warning) == 1 and "'broken'" in warning[0] and "my bug in predict" in warning[0]
    broken = next(ln for ln in cap.out.splitlines() if ln.startswith("| broken"))
    assert broken.split("|")[6].strip() == "3" and broken.split("|")[7].strip() == "n/a"  # stayed home, no FS


def test_table_detail_lists_the_failures(broken_run, capsys):
    out, argv = broken_run
    if not (out / "trials.jsonl").exists():
        main(argv)
    capsys.readouterr()
    assert main(["table", str(out), "--detail"]) == 0
    cap = capsys.readouterr()
    assert "Failures by policy (most frequent detail):" in cap.out
    assert "- broken: policy_error x3 (policy raised RuntimeError: my bug in predict)" in cap.out
    assert "'broken'" in cap.err
    assert main(["table", str(out), "--detail", "--format", "csv"]) == 0
    cap = capsys.readouterr()
    assert "Failures" not in cap.out and "broken: policy_error x3" in cap.err  # csv stays one table


def test_table_and_compare_take_the_policy_spelling_of_run(tmp_path, capsys):
    out = tmp_path / "opts"
    run("ur5-wrist-single", ["centroid-pca:max_grasps=1", "random"], 2, seed=2, workers=1, out=out, progress=False)
    for name in ("centroid-pca:max_grasps=1", "centroid-pca[max_grasps=1]"):
        assert main(["compare", str(out), name, "random"]) == 0
        assert "centroid-pca[max_grasps=1]:" in capsys.readouterr().out
        assert main(["table", str(out), "--policy", name, "--format", "csv"]) == 0
        text = capsys.readouterr().out
        assert "centroid-pca[max_grasps=1]" in text and "random" not in text
    assert main(["compare", str(out), "centroid-pca:max_grasps=2", "random"]) == 2
    err = capsys.readouterr().err
    assert "'centroid-pca[max_grasps=2]'" in err and "centroid-pca[max_grasps=1]" in err


@pytest.mark.parametrize("argv,needle", [
    (["run", "--polcy", "oracle", "--suite", "ur5-wrist-single"], "unknown option --polcy (did you mean --policy?)"),
    (["run", "--suite", "ur5-wrist-single", "--policy", "oracle", "--trails=3"], "unknown option --trails"),
    (["table", "some/dir", "--detial"], "unknown option --detial (did you mean --detail?)"),
    (["--verbose", "run"], "unknown option --verbose"),
])
def test_an_unknown_option_is_named(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_abbreviated_and_negative_values_still_parse(tmp_path, capsys):
    # an unambiguous prefix is argparse's own abbreviation; a value that starts with '-' is no option
    assert main(["table", str(tmp_path), "--det"]) == 2
    assert "unknown option" not in capsys.readouterr().err
    from graspbench.cli import build_parser

    args = build_parser().parse_args(["train", "--net", "ggcnn", "--data", str(tmp_path), "--out", "x", "--lr",
                                      "-0.001", "--epochs", "1"])
    assert args.lr == -0.001
    args = build_parser().parse_args(["dataset", "generate", "--suite", "s", "--scenes", "2", "--out", "o", "--res"])
    assert args.resume is True
    assert main(["dataset", "generate", "--suite", "s", "--scenes", "2", "--out", "o", "--sede", "1"]) == 2
    assert "unknown option --sede (did you mean --seed?)" in capsys.readouterr().err


def test_run_help_gives_every_flag_its_help_and_default(capsys):
    from graspbench.policies.registry import policy_class, policy_options

    with pytest.raises(SystemExit):
        from graspbench.cli import build_parser

        build_parser().parse_args(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for needle in ("(default 20)", "(default 0)", "(default runs/latest)", "ggcnn:weights=a.pt"):
        assert needle in text
    assert "weights" in policy_options(policy_class("ggcnn"))  # the example's option is a real one
    from graspbench.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    for action in sub.choices["run"]._actions:
        assert action.help, f"graspbench run {action.option_strings} has no help text"


def test_report_and_table_of_a_folder_of_runs(tmp_path, capsys, small_run):
    import shutil

    parent = tmp_path / "reproduce"
    for name in ("part-a", "part-b"):
        shutil.copytree(small_run, parent / name)
    assert main(["table", str(parent)]) == 2
    err = capsys.readouterr().err
    assert "holds 2 run folders (part-a, part-b)" in err and "graspbench report" in err
    assert main(["report", str(parent), "--out", str(tmp_path / "rep"), "--gallery", "0", "--no-progress"]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "part-a (ur5-wrist-single)" in md and "part-b (ur5-wrist-single)" in md


def test_table_marks_a_run_with_fewer_trials_than_planned(small_run, tmp_path, capsys):
    out = tmp_path / "cut"
    shutil.copytree(small_run, out, ignore=shutil.ignore_patterns(".graspbench.lock"))
    lines = (out / "trials.jsonl").read_text().splitlines(keepends=True)
    (out / "trials.jsonl").write_text("".join(lines[:-1]))  # as if the run stopped before its last trial
    assert main(["table", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Incomplete run:" in text and " 3 of 4 trials" in text
    assert main(["table", str(small_run)]) == 0
    assert "Incomplete run" not in capsys.readouterr().out


def test_table_refuses_an_unknown_suite_and_an_unwritable_output_in_one_line(small_run, tmp_path, capsys):
    assert main(["table", str(small_run), "--suite", "no-such-suite"]) == 2
    assert main(["table", str(small_run), "--out", "/dev/null/x.md"]) == 2
    assert main(["table", str(small_run), "--plot", "/dev/null/x.png"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("graspbench")]
    assert len(err) == 3, err
    assert "no records of it" in err[0] and "ur5-wrist-single" in err[0]
    assert all("cannot write it" in ln for ln in err[1:])


def test_a_reader_that_leaves_early_gets_no_traceback():
    """`graspbench suites | head -1`: the pipe closes before the command writes; it stops quietly."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)  # the reader is gone before anything is written
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # stdout buffered, as in a terminal's pipe
    p = subprocess.run([sys.executable, "-m", "graspbench.cli", "suites"], stdout=w, stderr=subprocess.PIPE,
                       text=True, env={**env, "MUJOCO_GL": "egl"}, timeout=120)
    os.close(w)
    assert "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr, p.stderr
    assert p.returncode == 141
