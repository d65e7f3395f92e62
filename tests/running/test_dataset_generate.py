"""`graspbench dataset generate`: candidates labelled by simulated arm grasps, written as a dataset;
deterministic, resumable, object-wise split, and labels that re-execute as labelled."""

import json

import mujoco
import numpy as np
import pytest

from graspbench.cli import main
from graspbench.learning.dataset import Dataset
from graspbench.objects.library import get_object_set
from graspbench.params import TrialParams
from graspbench.policies.api import ImageGrasp
from graspbench.running.dataset_generate import (GenerateError, default_split, generate, parse_split_objects,
                                                 scene_observation, scene_split, _suite)
from graspbench.running.runner import trial_seed
from graspbench.trial.grasp import execute_grasp
from graspbench.trial.targets import to_world
from tests.helpers import box_object, single_box_world
from tests.trial.test_grasp import truth_target

SUITE = "ur5-wrist-single"
K = 6  # candidates per object


def _labels(path) -> dict[int, np.ndarray]:
    return {sc.seed: sc.grasps for sc in Dataset(path).scenes(images=False)}


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / "ds"
    summary = generate(SUITE, 2, out, seed=0, workers=1, candidates_per_object=K, progress=False)
    return out, summary


def test_a_tiny_generation_has_positives_and_negatives(generated):
    out, summary = generated
    info = Dataset(out).info()
    assert info["total"]["scenes"] == 2 and info["total"]["images"] == 2
    assert info["total"]["positives"] > 0 and info["total"]["negatives"] > 0
    assert summary["written"] == 2 and summary["candidates"] == info["total"]["positives"] + info["total"]["negatives"]
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["suite"] == SUITE and meta["seeds"]["base"] == 0 and meta["metadata"]["base_seed"] == 0
    assert meta["split"] == default_split(get_object_set("builtin"))
    ds = Dataset(out)
    assert sorted(ds.seeds) == sorted(trial_seed(0, k) for k in range(2))
    for sc in ds:
        assert sc.rgb.shape == (sc.depth.shape[0], sc.depth.shape[1], 3) and np.all(np.isfinite(sc.K))
        g = sc.grasps
        h, w = sc.depth.shape
        assert np.all((g[:, 0] >= -0.5) & (g[:, 0] < w - 0.5) & (g[:, 1] >= -0.5) & (g[:, 1] < h - 0.5))
        assert np.all(g[:, 3] > 0) and np.all(g[:, 4] > 0)
        assert sc.split == scene_split(sc.objects, {o: s for s, ns in meta["split"].items() for o in ns})


def test_the_same_seeds_give_the_same_labels_with_two_workers(generated, tmp_path):
    out, _ = generated
    generate(SUITE, 2, tmp_path / "b", seed=0, workers=2, candidates_per_object=K, progress=False)
    a, b = _labels(out), _labels(tmp_path / "b")
    assert a.keys() == b.keys()
    for s in a:
        assert np.array_equal(a[s], b[s])


def test_a_stopped_generation_resumes_to_the_uninterrupted_result(generated, tmp_path):
    out, _ = generated
    first = generate(SUITE, 2, tmp_path / "r", seed=0, candidates_per_object=K, progress=False, max_scenes=1)
    assert first["written"] == 1 and len(Dataset(tmp_path / "r")) == 1
    with pytest.raises(GenerateError, match="--resume"):
        generate(SUITE, 2, tmp_path / "r", seed=0, candidates_per_object=K, progress=False)
    with pytest.raises(GenerateError, match="candidates per object"):
        generate(SUITE, 2, tmp_path / "r", seed=0, candidates_per_object=K + 1, resume=True, progress=False)
    second = generate(SUITE, 2, tmp_path / "r", seed=0, candidates_per_object=K, resume=True, progress=False)
    assert second["already"] == 1 and second["written"] == 1
    a, b = _labels(out), _labels(tmp_path / "r")
    assert a.keys() == b.keys() and all(np.array_equal(a[s], b[s]) for s in a)


def test_labels_re_execute_as_labelled_from_the_image_rectangle(generated):
    """A few positives and negatives, re-executed on the freshly built seeded scene through
    to_world + execute_grasp (full cycle), give their labels; the stored images are the capture."""
    out, _ = generated
    suite = _suite(SUITE)
    spec, params = suite.scene, suite.trial
    checked = {0: 0, 1: 0}
    for sc in Dataset(out):
        world, obs = scene_observation(suite.scene, sc.seed)
        assert np.array_equal(obs.depth, sc.depth) and np.array_equal(obs.rgb, sc.rgb)
        _re_execute(world, obs, sc, spec.gripper, params, checked, per_label=2)
    assert checked[1] >= 1 and checked[0] >= 1


def _re_execute(world, obs, sc, gripper, params, checked: dict[int, int], per_label: int) -> None:
    """Execute scene ``sc``'s labels (at most ``per_label`` of each outcome, counted in ``checked``)
    through ``obs`` from the settled state of ``world``, each asserting its label."""
    kind = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(world.model, kind))
    mujoco.mj_getState(world.model, world.data, state, kind)
    for g in sc.grasps:
        label = int(g[5])
        if checked[label] >= per_label:
            continue
        mujoco.mj_setState(world.model, world.data, state, kind)
        mujoco.mj_forward(world.model, world.data)
        target = to_world(ImageGrasp(*g[:4]), obs, grasp_depth_m=params.grasp_depth_m,
                          fingertip_below_tcp_m=gripper.fingertip_below_tcp_m, width_margin_m=params.width_margin_m)
        outcome = execute_grasp(world, target, params)
        assert outcome.success == bool(label), (sc.seed, g, outcome.failure, outcome.detail)
        checked[label] += 1


def test_stop_after_hold_decides_as_the_full_cycle():
    for dx in (0.0, 0.1):  # a success and a miss
        full_world = single_box_world(obj=box_object(size=(0.05, 0.10, 0.06), mass_kg=0.4))
        short_world = single_box_world(obj=box_object(size=(0.05, 0.10, 0.06), mass_kg=0.4))
        full = execute_grasp(full_world, truth_target(full_world, dx=dx), TrialParams())
        short = execute_grasp(short_world, truth_target(short_world, dx=dx), TrialParams(), stop_after="hold")
        assert (short.success, short.failure) == (full.success, full.failure)
        assert short.lift_m == full.lift_m or (np.isnan(short.lift_m) and np.isnan(full.lift_m))
        assert short.stage_s["place"] == 0.0 and short.stage_s["return"] == 0.0
        assert full.stage_s["return"] > 0.0  # the default still runs the whole cycle
    with pytest.raises(ValueError, match="stop_after"):
        execute_grasp(full_world, truth_target(full_world), TrialParams(), stop_after="lift")


def test_the_object_wise_split():
    lib = get_object_set("builtin")
    split = default_split(lib)
    assert split == default_split(lib)
    names = [n for s in split.values() for n in s]
    assert sorted(names) == sorted(lib) and len(set(names)) == len(names)
    assert split["test"] and split["val"] and len(split["train"]) > len(split["test"])
    given = parse_split_objects("test=mug,banana;val=apple", lib)
    assert given["test"] == ["banana", "mug"] and given["val"] == ["apple"] and len(given["train"]) == len(lib) - 3
    with pytest.raises(GenerateError, match="did you mean mug"):
        parse_split_objects("test=mugg", lib)
    with pytest.raises(GenerateError, match="both"):
        parse_split_objects("test=mug;val=mug", lib)
    assert scene_split(["mug", "apple"], {"mug": "train", "apple": "test"}) is None  # such a scene is skipped
    assert scene_split(["mug", "bowl"], {"apple": "test"}) == "train"


def test_the_held_out_suite_holds_exactly_the_default_test_objects():
    from graspbench.world.suite import load_suite

    split = default_split(get_object_set("builtin"))
    held, single = load_suite("heldout-single"), load_suite("ur5-wrist-single")
    assert sorted(held.scene.object_names) == sorted(split["test"])
    assert held.trial == single.trial and held.scene.arm == single.scene.arm and held.scene.camera == single.scene.camera


def test_the_command_line(tmp_path, capsys):
    assert main(["dataset", "generate", "--suite", SUITE, "--scenes", "1", "--out", str(tmp_path / "c"),
                 "--candidates-per-object", "2", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["written"] == 1
    assert main(["dataset", "generate", "--suite", SUITE, "--scenes", "1", "--out", str(tmp_path / "c")]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["dataset", "generate", "--suite", SUITE, "--scenes", "1", "--out", str(tmp_path / "d"),
                 "--split-objects", "test=nothing_like_it"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("graspbench dataset: --split-objects: unknown object") and err.count("\n") == 1


def test_a_scene_mixing_splits_is_skipped(tmp_path):
    lib = sorted(get_object_set("builtin"))
    held = ",".join(lib[::2])  # every other object to test: a 3-5 object scene nearly always mixes
    r = generate("ur5-wrist-multi", 2, tmp_path / "m", seed=0, candidates_per_object=1, split_objects=f"test={held}",
                 progress=False)
    meta = json.loads((tmp_path / "m" / "dataset.json").read_text())
    skipped = meta["metadata"].get("skipped", {})
    assert r["skipped"].get("mixed split", 0) == len(skipped) >= 1 and r["written"] + len(skipped) == 2
    assert set(skipped.values()) == {"mixed split"}
    assigned = {o: s for s, ns in meta["split"].items() for o in ns}
    for sc in Dataset(tmp_path / "m").scenes(images=False):
        assert {assigned[o] for o in sc.objects} == {sc.split}
    again = generate("ur5-wrist-multi", 2, tmp_path / "m", seed=0, candidates_per_object=1,
                     split_objects=f"test={held}", resume=True, progress=False)
    assert again["already"] == 2 and again["written"] == 0  # skipped seeds are not built again


@pytest.mark.parametrize("how", ["SIGINT to the group (Ctrl-C)", "SIGTERM to the command"])
def test_ctrl_c_keeps_the_finished_scenes_and_resume_continues(tmp_path, how):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "i"
    cmd = [sys.executable, "-m", "graspbench.cli", "dataset", "generate", "--suite", SUITE, "--scenes", "400",
           "--out", str(out), "--workers", "2", "--candidates-per-object", "2", "--no-progress"]
    p = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(3.5)
    if how.startswith("SIGINT"):
        os.killpg(p.pid, signal.SIGINT)
    else:
        os.kill(p.pid, signal.SIGTERM)
    try:
        _, err = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        raise
    if p.returncode == 0:
        pytest.skip("the generation ended before the interrupt")
    assert p.returncode == 130 and "--resume" in err, err[-2000:]
    done = len(Dataset(out))
    assert done < 400  # more than any machine labels before the interrupt
    r = generate(SUITE, 400, out, seed=0, candidates_per_object=2, resume=True, progress=False, max_scenes=2)
    assert r["already"] == done and r["written"] == 2 and len(Dataset(out)) == done + 2


def test_the_replay_command_re_runs_labels_as_full_trials(generated, capsys):
    out, _ = generated
    assert main(["dataset", "replay", str(out), "--n", "3", "--no-progress", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["n"] == 3 and res["outcome"] == 1 and res["succeeded"] == sum(r["success"] for r in res["records"])
    positives = {sc.seed for sc in Dataset(out).scenes(images=False) if len(sc.positives)}
    assert {r["seed"] for r in res["records"]} <= positives
    assert main(["dataset", "replay", str(out), "--n", "2", "--outcome", "negative", "--no-progress"]) == 0
    assert "of 2 negative labels" in capsys.readouterr().out


# ----------------------------------------------------------------------------- views and camera poses

def test_random_camera_poses_are_seeded_and_within_their_ranges():
    from graspbench.running.dataset_generate import (RANDOM_CAMERA_HEIGHT_M, RANDOM_CAMERA_TILT_DEG,
                                                     random_camera_offset)

    offsets = [random_camera_offset(s) for s in range(200)]
    assert random_camera_offset(7) == offsets[7] and len(set(offsets)) == 200
    for x, y, h in offsets:
        tilt = np.degrees(np.arctan2(np.hypot(x, y), h))
        assert RANDOM_CAMERA_HEIGHT_M[0] <= h <= RANDOM_CAMERA_HEIGHT_M[1]
        assert RANDOM_CAMERA_TILT_DEG[0] - 1e-3 <= tilt <= RANDOM_CAMERA_TILT_DEG[1] + 1e-3
    tilts = [np.degrees(np.arctan2(np.hypot(x, y), h)) for x, y, h in offsets]
    assert max(tilts) > 30 and min(tilts) < 8  # the range is used, not one corner of it
    az = [np.arctan2(y, x) for x, y, _ in offsets]
    assert min(az) < -2.5 and max(az) > 2.5  # from every side


@pytest.mark.slow
def test_a_topdown_dataset_of_random_cameras_stores_the_training_view(tmp_path):
    """--camera-pose random --view topdown: each scene is seen by a fixed camera at its own pose and
    stored re-projected into the virtual top-down view; its labels are rectangles of that view
    which, executed through it, give the labelled outcome."""
    from graspbench.learning.virtual_view import TRAINING_VIEW
    from graspbench.running.dataset_generate import random_camera_offset

    out = tmp_path / "td"
    summary = generate(SUITE, 2, out, seed=5, workers=1, candidates_per_object=K, progress=False,
                       view="topdown", camera_pose="random")
    assert summary["written"] == 2
    meta = json.loads((out / "dataset.json").read_text())["metadata"]
    assert meta["view"] == "topdown" and meta["camera_pose"]["tilt_deg"] == [3.0, 35.0]
    ds = Dataset(out)
    for sc in ds:
        assert sc.depth.shape == (TRAINING_VIEW.size_px,) * 2
        np.testing.assert_allclose(sc.K, TRAINING_VIEW.K())
        assert np.allclose(sc.T_world_camera[:3, 2], [0, 0, -1])  # looking straight down
        assert 0.0 < (sc.depth == 0).mean() < 0.5  # what the tilted camera did not see is a hole
        assert len(sc.grasps) > 0
    # a scene seen by the suite's own camera differs from the random camera's re-projection
    same = generate(SUITE, 1, tmp_path / "suite", seed=5, workers=1, candidates_per_object=K, progress=False,
                    view="topdown")
    assert same["written"] == 1
    a = next(iter(Dataset(tmp_path / "suite"))).depth
    b = next(iter(ds)).depth
    assert a.shape == b.shape and not np.array_equal(a, b)
    assert random_camera_offset(trial_seed(5, 0)) != random_camera_offset(trial_seed(5, 1))


@pytest.mark.slow
def test_a_topdown_label_executes_as_labelled_through_the_virtual_view(tmp_path):
    """A positive and a negative of a random-camera top-down scene, re-executed through the virtual
    view of the freshly built scene (the stored depth is that view's), give their labels."""
    from graspbench.learning.virtual_view import topdown_observation
    from graspbench.running.dataset_generate import scene_spec

    out = tmp_path / "td"
    generate(SUITE, 2, out, seed=5, workers=1, candidates_per_object=K, progress=False, view="topdown",
             camera_pose="random")
    suite = _suite(SUITE)
    params, grip = suite.trial, suite.scene.gripper
    checked = {0: 0, 1: 0}
    for sc in Dataset(out):
        spec = scene_spec(suite.scene, sc.seed, "random")
        assert spec.camera_name == "capture"
        world, obs = scene_observation(spec, sc.seed)
        view = topdown_observation(obs)
        np.testing.assert_array_equal(view.depth, sc.depth)
        _re_execute(world, view, sc, grip, params, checked, per_label=1)
    assert checked == {0: 1, 1: 1}


def test_resume_refuses_another_view(tmp_path):
    out = tmp_path / "ds"
    generate(SUITE, 1, out, seed=5, workers=1, candidates_per_object=K, progress=False, view="topdown")
    with pytest.raises(GenerateError, match="view 'topdown', not 'camera'"):
        generate(SUITE, 2, out, seed=5, workers=1, candidates_per_object=K, progress=False, resume=True)
    with pytest.raises(GenerateError, match="camera pose 'suite', not 'random'"):
        generate(SUITE, 2, out, seed=5, workers=1, candidates_per_object=K, progress=False, resume=True,
                 view="topdown", camera_pose="random")
    with pytest.raises(GenerateError, match="view must be one of camera, topdown"):
        generate(SUITE, 1, tmp_path / "x", view="sideways")


def test_a_random_camera_keeps_the_suites_hand_and_home_and_replay_refuses_another_view(tmp_path):
    """--camera-pose random adds a capture-only camera: the arm, the wrist camera's housing and the
    home pose are the suite's, so the labels are executed as a trial of the suite executes them."""
    from graspbench.running.dataset_generate import random_camera_offset, replay_labels, scene_spec
    from graspbench.world.scene import build_world

    suite = _suite(SUITE)
    spec = scene_spec(suite.scene, 11, "random")
    assert spec.camera_mount == suite.scene.camera_mount and spec.camera_name == "capture"
    assert spec.capture_camera_offset == random_camera_offset(11)
    a, b = build_world(suite.scene, 11), build_world(spec, 11)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)  # the same settled scene and arm at home
    assert a.model.ngeom == b.model.ngeom and b.model.ncam == a.model.ncam + 1
    out = tmp_path / "td"
    generate(SUITE, 1, out, seed=5, workers=1, candidates_per_object=2, progress=False, view="topdown")
    with pytest.raises(GenerateError, match="generated with --view"):
        replay_labels(out, n=1, progress=False)
