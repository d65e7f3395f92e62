"""Training and offline evaluation of the grasp networks on a tiny synthetic dataset (needs torch)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.analysis.offline import evaluate_offline  # noqa: E402
from graspbench.cli import main  # noqa: E402
from graspbench.errors import GraspbenchError  # noqa: E402
from graspbench.learning.dataset import Dataset, DatasetMeta, DatasetWriter  # noqa: E402
from graspbench.learning.grasp_maps import grasp_targets  # noqa: E402
from graspbench.learning.rectangles import GraspRectangle  # noqa: E402
from graspbench.learning.training import (  # noqa: E402
    angle_diagnostics, dataset_hash, load_checkpoint, make_sample, train, transform_rectangles)

H, W = 60, 80  # not square: the sample is a centred crop
SIZE = 48  # network input side in these tests (GG-CNN needs a multiple of 12)
SPLITS = {"train": ["a", "b", "c"], "val": ["d"], "test": ["e"]}


def _scene(rng):
    """Depth of a table at 0.7 m with one raised bar at 0.6 m; a positive grasp across the bar,
    a negative one along it."""
    depth = np.full((H, W), 0.7, np.float32)
    u, v = rng.uniform(30, 50), rng.uniform(20, 40)
    a = rng.uniform(-math.pi / 2, math.pi / 2)
    bar = GraspRectangle(u, v, a + math.pi / 2, 24, 8)  # the bar's long axis across the closing axis
    depth[bar.mask((H, W))] = 0.6
    depth[0, 0] = 0.0  # a hole
    rgb = (rng.uniform(0, 255, (H, W, 3))).astype(np.uint8)
    grasps = np.array([[u, v, a, 16, 8, 1], [u, v, a + math.pi / 2, 16, 8, 0]])
    return rgb, depth, grasps


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "tiny"
    rng = np.random.default_rng(0)
    nan_k = np.full((3, 3), np.nan)  # K-less, as an imported dataset
    with DatasetWriter(root, DatasetMeta(name="tiny", split=SPLITS), scenes_per_shard=4) as w:
        seed = 0
        for split, objs in SPLITS.items():
            for o in objs:
                for _ in range(2):
                    rgb, depth, grasps = _scene(rng)
                    w.add_scene(rgb, depth, nan_k, None, grasps, [o], seed=seed, split=split)
                    seed += 1
    return root


def _scene_arrays(seed=1):
    return _scene(np.random.default_rng(seed))


@pytest.mark.parametrize("rot", [1, 2, 3])
@pytest.mark.parametrize("zoom", [1.0, 0.7])
def test_rotated_sample_is_the_rotated_original(rot, zoom):
    rgb, depth, grasps = _scene_arrays()
    x0, y0, r0 = make_sample(depth, rgb, grasps, "rgbd", SIZE, zoom, 0)
    xk, yk, rk = make_sample(depth, rgb, grasps, "rgbd", SIZE, zoom, rot)
    assert len(r0) == len(rk) == 1  # the negative is not drawn
    np.testing.assert_array_equal(xk, np.rot90(x0, rot, axes=(1, 2)))
    turned = np.rot90(y0, rot, axes=(1, 2))
    sign = -1.0 if rot % 2 else 1.0  # a quarter turn adds pi/2 to theta: 2 theta changes by pi
    assert (yk[0] != turned[0]).sum() <= 2  # pixel-boundary rounding of the rasteriser at most
    inside = (yk[0] > 0) & (turned[0] > 0)
    np.testing.assert_allclose(yk[1][inside], sign * turned[1][inside], atol=1e-5)
    np.testing.assert_allclose(yk[2][inside], sign * turned[2][inside], atol=1e-5)
    np.testing.assert_allclose(yk[3][inside], turned[3][inside], atol=1e-6)


def test_targets_follow_the_zoom_and_crop():
    rgb, depth, grasps = _scene_arrays()
    zoom = 0.5
    _, y, rects = make_sample(depth, rgb, grasps, "depth", SIZE, zoom, 0)
    side = round(zoom * H)
    x0, y0 = (W - side) // 2, (H - side) // 2
    s = SIZE / side
    r = rects[0]
    u, v, a, op, jaw, _ = grasps[0]
    assert r.u == pytest.approx((u - x0 + 0.5) * s - 0.5) and r.v == pytest.approx((v - y0 + 0.5) * s - 0.5)
    assert r.length == pytest.approx(op * s) and r.jaw == pytest.approx(jaw * s)
    np.testing.assert_array_equal(y, grasp_targets(rects, (SIZE, SIZE)).stack())
    # a rectangle whose centre leaves the crop is dropped
    assert transform_rectangles([GraspRectangle(1, 1, 0, 10, 5)], (H, W), SIZE, 0.5) == []


def test_a_few_steps_lower_the_loss(tiny, tmp_path):
    out = tmp_path / "a.pt"
    # one batch of all six train scenes, unaugmented: each epoch's loss is that of one fixed batch
    s = train("ggcnn", tiny, out, epochs=5, batch_size=6, progress=False, input_size=SIZE, augment=False)
    losses = [h["loss"] for h in s["history"]]
    assert s["steps"] == 5 and losses[-1] < 0.8 * losses[0], losses


def test_checkpoint_contents(tiny, tmp_path):
    out = tmp_path / "b.pt"
    s = train("ggcnn2", tiny, out, epochs=2, progress=False, input_size=SIZE)
    assert s["epochs"] == 2 and s["train_scenes"] == 6 and s["val_scenes"] == 2
    ck = load_checkpoint(out)
    for key in ("net", "input_spec", "state_dict", "optimizer", "epoch", "step", "rng", "dataset", "git",
                "config", "history", "torch"):
        assert key in ck, key
    assert ck["net"] == "ggcnn2" and ck["epoch"] == 2 and ck["step"] == 2
    assert ck["input_spec"] == {"channels": "depth", "size": SIZE, "multiple": 4}
    assert ck["dataset"]["hash"] == dataset_hash(tiny) and len(ck["dataset"]["hash"]) == 64
    assert "commit" in ck["git"]
    assert [h["epoch"] for h in ck["history"]] == [1, 2]
    for h in ck["history"]:
        assert h["val"]["images"] == 2 and 0.0 <= h["val"]["accuracy"] <= 1.0
        assert h["val"]["iou_threshold"] == 0.25 and h["val"]["angle_threshold_deg"] == pytest.approx(30)
        assert 0 <= h["val"]["angle_magnitude"] and 0 <= h["val"]["angle_error_deg"] <= 90
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically


def test_resume_gives_the_uninterrupted_weights(tiny, tmp_path):
    kw = dict(batch_size=4, progress=False, input_size=SIZE, seed=3)
    full, part = tmp_path / "full.pt", tmp_path / "part.pt"
    train("grconvnet16", tiny, full, epochs=2, **kw)  # dropout and batch norm: RNG state must carry over
    train("grconvnet16", tiny, part, epochs=1, **kw)
    assert load_checkpoint(part)["epoch"] == 1
    train("grconvnet16", tiny, part, epochs=2, resume=True, **kw)
    a, b = load_checkpoint(full), load_checkpoint(part)
    assert b["epoch"] == 2 and b["step"] == a["step"]
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k  # bitwise
    assert [h["loss"] for h in a["history"]] == pytest.approx([h["loss"] for h in b["history"]], abs=1e-6)
    assert a["best"]["epoch"] == b["best"]["epoch"]  # the best epoch survives the stop
    assert all(torch.equal(v, b["best"]["state_dict"][k]) for k, v in a["best"]["state_dict"].items())


def test_resume_refuses_another_net(tiny, tmp_path):
    out = tmp_path / "c.pt"
    train("ggcnn", tiny, out, epochs=1, max_steps=1, progress=False, input_size=SIZE)
    with pytest.raises(GraspbenchError, match="checkpoint of 'ggcnn', not 'ggcnn2'"):
        train("ggcnn2", tiny, out, epochs=2, resume=True, progress=False, input_size=SIZE)
    with pytest.raises(GraspbenchError, match="seed 0, not 5: not resuming"):
        train("ggcnn", tiny, out, epochs=2, resume=True, progress=False, input_size=SIZE, max_steps=1, seed=5)


def test_the_region_map_loss_trains_is_recorded_and_must_match_on_resume(tiny, tmp_path):
    out, kw = tmp_path / "r.pt", dict(max_steps=1, progress=False, input_size=SIZE)
    train("ggcnn", tiny, out, epochs=1, map_loss="region", **kw)
    ck = load_checkpoint(out)
    assert ck["config"]["map_loss"] == "region" and math.isfinite(ck["history"][0]["loss"])
    with pytest.raises(GraspbenchError, match="map_loss 'region', not 'full': not resuming"):
        train("ggcnn", tiny, out, epochs=2, resume=True, **kw)
    train("ggcnn", tiny, out, epochs=2, resume=True, map_loss="region", **kw)
    assert load_checkpoint(out)["epoch"] == 2
    full = tmp_path / "full.pt"
    train("ggcnn", tiny, full, epochs=1, **kw)  # the same seed and batch: only the loss differs
    a, b = load_checkpoint(full), load_checkpoint(out)
    assert a["history"][0]["loss"] != b["history"][0]["loss"]
    ck = load_checkpoint(full)
    del ck["config"]["map_loss"]  # a checkpoint from before the option trained with the full loss
    torch.save(ck, full)
    with pytest.raises(GraspbenchError, match="map_loss 'full', not 'region'"):
        train("ggcnn", tiny, full, epochs=2, resume=True, map_loss="region", **kw)
    assert "map_loss" not in load_checkpoint(full)["config"]  # a refusal leaves it as it was
    train("ggcnn", tiny, full, epochs=2, resume=True, **kw)
    assert load_checkpoint(full)["epoch"] == 2
    with pytest.raises(GraspbenchError, match="rgbd-fusion has a loss of its own"):
        train("rgbd-fusion", tiny, tmp_path / "f.pt", epochs=1, map_loss="region", **kw)
    with pytest.raises(GraspbenchError, match="map loss must be one of full, region"):
        train("ggcnn", tiny, tmp_path / "g.pt", epochs=1, map_loss="masked", **kw)


def test_the_nearest_map_loss_trains_on_label_slots_and_is_recorded(tiny, tmp_path):
    from graspbench.learning.nets.base import NEAREST_SLOTS

    rgb, depth, grasps = _scene_arrays()
    two = np.concatenate([grasps, grasps[:1]])
    two[2, 2] += math.pi / 2  # a second positive at the first's centre, turned 90 deg
    _, y, rects = make_sample(depth, rgb, two, "depth", SIZE, slots=NEAREST_SLOTS)
    assert y.shape == (4 + 4 * NEAREST_SLOTS, SIZE, SIZE) and len(rects) == 2
    valid = y[4 + 3 * NEAREST_SLOTS:]
    assert valid[1].any() and not valid[2].any()  # two labels cover the shared centre, no third
    _, y0, _ = make_sample(depth, rgb, two, "depth", SIZE)
    assert np.array_equal(y[:4], y0)  # the drawn maps are those of every other loss
    out, kw = tmp_path / "n.pt", dict(max_steps=1, progress=False, input_size=SIZE)
    train("ggcnn", tiny, out, epochs=1, map_loss="nearest", **kw)
    ck = load_checkpoint(out)
    assert ck["config"]["map_loss"] == "nearest" and math.isfinite(ck["history"][0]["loss"])
    assert 0 <= ck["history"][0]["val"]["angle_error_nearest_deg"] <= ck["history"][0]["val"]["angle_error_deg"]
    with pytest.raises(GraspbenchError, match="map_loss 'nearest', not 'full': not resuming"):
        train("ggcnn", tiny, out, epochs=2, resume=True, **kw)
    with pytest.raises(GraspbenchError, match="rgbd-fusion has a loss of its own"):
        train("rgbd-fusion", tiny, tmp_path / "f.pt", epochs=1, map_loss="nearest", **kw)


def test_evaluate_offline(tiny, tmp_path):
    out = tmp_path / "d.pt"
    train("ggcnn", tiny, out, epochs=1, max_steps=1, progress=False, input_size=SIZE)
    res = evaluate_offline(out, tiny, split="test")
    assert res["images"] == 2 and 0.0 <= res["accuracy"] <= 1.0 and res["trained_on_this_dataset"]
    sw = res["sweep"]
    assert sw["iou_thresholds"] == [0.20, 0.25, 0.30, 0.35, 0.40]
    assert sw["angle_thresholds_deg"] == [10.0, 15.0, 20.0, 25.0, 30.0]
    assert len(sw["accuracy"]) == 5 and all(len(r) == 5 and all(0 <= x <= 1 for x in r) for r in sw["accuracy"])


def test_cli_train_and_evaluate(tiny, tmp_path, capsys):
    out = tmp_path / "e.pt"
    assert main(["train", "--net", "ggcnn", "--data", str(tiny), "--out", str(out), "--epochs", "1",
                 "--max-steps", "1", "--input-size", str(SIZE), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["epochs"] == 1
    assert main(["evaluate-offline", "--ckpt", str(out), "--data", str(tiny), "--json"]) == 0
    assert 0 <= json.loads(capsys.readouterr().out)["accuracy"] <= 1
    assert main(["evaluate-offline", "--ckpt", str(out), "--data", str(tiny)]) == 0
    assert "accuracy" in capsys.readouterr().out
    assert main(["train", "--net", "ggcnn2", "--data", str(tiny), "--out", str(out), "--resume",
                 "--input-size", str(SIZE), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not resuming" in err[0]
    assert main(["evaluate-offline", "--ckpt", str(tmp_path / "none.pt"), "--data", str(tiny)]) == 2


def test_angle_diagnostics_tell_collapsed_heads_from_right_and_wrong_ones():
    y = np.zeros((3, 8, 8), np.float32)
    y[0, 2:5, 2:5] = 1
    a = 0.4  # target grasp angle (rad): cos/sin of 2a inside the label
    y[1][y[0] > 0], y[2][y[0] > 0] = math.cos(2 * a), math.sin(2 * a)
    right = y[1:3].copy()
    d = angle_diagnostics([right], [y])
    assert d == {"angle_magnitude": pytest.approx(1.0), "angle_error_deg": pytest.approx(0.0, abs=1e-3)}
    perpendicular = -right  # doubled angle + pi: the grasp turned 90 deg
    assert angle_diagnostics([perpendicular], [y])["angle_error_deg"] == pytest.approx(90.0, abs=1e-3)
    collapsed = np.zeros_like(right)
    collapsed[0] = 0.01  # heads that say (almost) nothing: a bias-set angle everywhere
    d = angle_diagnostics([collapsed], [y])
    assert d["angle_magnitude"] == pytest.approx(0.01) and d["angle_error_deg"] == pytest.approx(math.degrees(a), abs=0.01)
    outside = np.ones_like(right) * 5  # only the pixels inside the labels count
    outside[:, 2:5, 2:5] = right[:, 2:5, 2:5]
    assert angle_diagnostics([outside], [y])["angle_magnitude"] == pytest.approx(1.0)
    assert angle_diagnostics([right], [np.zeros_like(y)]) == {"angle_magnitude": None, "angle_error_deg": None}


def test_the_nearest_label_angle_error_counts_any_label_at_a_pixel():
    from graspbench.learning.grasp_maps import label_slots

    # one centre, 90 deg apart, compact 5 x 3 px crosses: each covers pixels the other does not
    a, b = GraspRectangle(6, 6, 0.0, 15, 3), GraspRectangle(6, 6, math.pi / 2, 15, 3)
    y = grasp_targets([a, b], (12, 12)).stack()[:3]  # the drawn target: b's angle, drawn last
    slots = label_slots([a, b], (12, 12), 3)  # valid maps: slots[9:12]; slot 2 never used
    pred_a = np.stack([np.ones((12, 12)), np.zeros((12, 12))])  # a's grasp everywhere
    d = angle_diagnostics([pred_a], [y], [slots])
    inside = y[0] > 0
    b_only = inside & (slots[10] == 0) & (a.scaled(1 / 3).mask((12, 12)) == 0)  # b's pixels that a does not cover
    share = b_only.sum() / inside.sum()
    assert 0 < share < 1 and not slots[11].any()
    assert d["angle_error_deg"] > 45 and d["angle_error_nearest_deg"] == pytest.approx(90 * share, abs=0.01)
    pred_b = -pred_a  # b's grasp: right where b is, 90 deg off on a's own pixels; empty slots never count
    a_only = inside & (b.scaled(1 / 3).mask((12, 12)) == 0)
    assert a_only.any()
    near_b = angle_diagnostics([pred_b], [y], [slots])["angle_error_nearest_deg"]
    assert near_b == pytest.approx(90 * a_only.sum() / inside.sum(), abs=0.01)  # rounded to 0.01 deg
    assert "angle_error_nearest_deg" not in angle_diagnostics([pred_a], [y])


@pytest.mark.parametrize("map_loss", ["full", "bins"])
def test_overfitting_one_image_predicts_its_label(tmp_path, map_loss):
    side = 72
    u, v, a = 37.3, 34.6, 0.6
    depth = np.full((side, side), 0.7, np.float32)
    depth[GraspRectangle(u, v, a + math.pi / 2, 30, 10).mask((side, side))] = 0.6
    root = tmp_path / "one"
    with DatasetWriter(root, DatasetMeta(name="one", split={"train": ["a"], "val": [], "test": []})) as w:
        w.add_scene(np.zeros((side, side, 3), np.uint8), depth, np.full((3, 3), np.nan), None, [[u, v, a, 20, 10, 1]],
                    ["a"], seed=0, split="train")
    out = tmp_path / "one.pt"
    train("ggcnn", root, out, epochs=60, lr=2e-3, batch_size=1, progress=False, input_size=side, augment=False,
          val_split=None, map_loss=map_loss)
    from graspbench.learning.training import make_sample, net_from_checkpoint

    net = net_from_checkpoint(load_checkpoint(out))
    x, _, _ = make_sample(depth, None, np.array([[u, v, a, 20, 10, 1]]), "depth", side)
    g = net.predict_grasps(x)[0][0]
    assert abs(g.u - u) <= 3 and abs(g.v - v) <= 3
    assert math.degrees(abs((g.angle - a + math.pi / 2) % math.pi - math.pi / 2)) < 10
    assert abs(g.width_px - 20) < 4
    res = evaluate_offline(out, root, split="train")
    assert res["accuracy"] == 1.0
    assert res["angle_magnitude"] > 0.5 and res["angle_error_deg"] < 10


def test_training_on_two_folders_reads_them_as_one(tiny, tmp_path):
    import shutil

    other = tmp_path / "other"
    shutil.copytree(tiny, other)
    meta = json.loads((other / "dataset.json").read_text())
    meta["name"] = "tiny-copy"
    (other / "dataset.json").write_text(json.dumps(meta))
    one = train("ggcnn", tiny, tmp_path / "one.pt", epochs=1, batch_size=4, progress=False, input_size=SIZE)
    two = train("ggcnn", [tiny, other], tmp_path / "two.pt", epochs=1, batch_size=4, progress=False,
                input_size=SIZE)
    assert two["train_scenes"] == 2 * one["train_scenes"] and two["val_scenes"] == 2 * one["val_scenes"]
    ck = load_checkpoint(tmp_path / "two.pt")
    assert ck["dataset"]["name"] == "tiny+tiny-copy" and [p["hash"] for p in ck["dataset"]["parts"]] == [
        dataset_hash(tiny), dataset_hash(other)]
    assert ck["dataset"]["hash"] not in (dataset_hash(tiny), dataset_hash(other))
    with pytest.raises(GraspbenchError, match="trained on another dataset"):
        train("ggcnn", [other, tiny], tmp_path / "two.pt", epochs=2, batch_size=4, progress=False, resume=True,
              input_size=SIZE)
    with pytest.raises(GraspbenchError, match="given twice"):
        train("ggcnn", [tiny, tiny], tmp_path / "x.pt", epochs=1, progress=False, input_size=SIZE)


def test_several_folders_index_through_each_in_order(tiny, tmp_path):
    from graspbench.learning.training import _Datasets

    rng = np.random.default_rng(5)
    other = tmp_path / "other"
    with DatasetWriter(other, DatasetMeta(name="other", split=SPLITS), scenes_per_shard=2) as w:
        for k in range(3):
            rgb, depth, grasps = _scene(rng)
            w.add_scene(rgb, depth, np.full((3, 3), np.nan), None, grasps, ["a"], seed=100 + k, split="train")
    both = _Datasets([tiny, other])
    first = [sc.seed for sc in Dataset(tiny)]
    assert len(both) == len(first) + 3
    assert [both[k].seed for k in range(len(both))] == first + [100, 101, 102]
    assert [s.seed for s in both.scenes()] == first + [100, 101, 102]
    assert np.array_equal(both[len(first) + 1].depth, Dataset(other)[1].depth)


def test_init_starts_from_a_weights_file_and_records_it(tiny, tmp_path):
    import torch

    from graspbench.learning.weights import export_weights, load_weights

    first = tmp_path / "first.ckpt"
    train("ggcnn", tiny, first, epochs=1, max_steps=2, progress=False, input_size=SIZE)
    export_weights(first, tmp_path / "first.pt", pick="last")
    tuned = tmp_path / "tuned.ckpt"
    train("ggcnn", tiny, tuned, epochs=1, max_steps=1, lr=0.0, progress=False, input_size=SIZE,
          init=tmp_path / "first.pt")  # lr 0: the weights stay those it started from
    a, b = load_weights(tmp_path / "first.pt")["state_dict"], load_checkpoint(tuned)["state_dict"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    init = load_checkpoint(tuned)["config"]["init"]
    assert init["file"] == "first.pt" and init["net"] == "ggcnn" and len(init["sha256"]) == 64
    scratch = tmp_path / "scratch.ckpt"
    train("ggcnn", tiny, scratch, epochs=1, max_steps=1, lr=0.0, progress=False, input_size=SIZE)
    c = load_checkpoint(scratch)["state_dict"]
    assert not all(torch.equal(a[k], c[k]) for k in a)  # without init: the seed's random weights
    with pytest.raises(GraspbenchError, match="not resuming"):  # resumed from another start
        train("ggcnn", tiny, tuned, epochs=2, max_steps=1, progress=False, input_size=SIZE, resume=True)
    with pytest.raises(GraspbenchError, match="holds 'ggcnn' weights"):
        train("ggcnn2", tiny, tmp_path / "x.ckpt", epochs=1, max_steps=1, progress=False, input_size=SIZE,
              init=tmp_path / "first.pt")
    assert main(["train", "--net", "ggcnn", "--data", str(tiny), "--out", str(tmp_path / "y.ckpt"), "--epochs", "1",
                 "--input-size", str(SIZE), "--init", str(tmp_path / "none.pt"), "--no-progress"]) == 2


def test_the_native_frame_trains_on_the_crop_the_weights_then_declare(tiny, tmp_path):
    """--frame native: samples are the centred SIZE px crop (no resize), the checkpoint and the
    exported weights say so, a resume in the other frame is refused, and offline evaluation crops
    as the weights say."""
    from graspbench.learning.net_frame import NATIVE, frame_of
    from graspbench.learning.weights import export_weights, load_weights

    rgb, depth, grasps = _scene_arrays()
    x, _, rects = make_sample(depth, rgb, grasps, "depth", SIZE, frame=NATIVE)
    x0, y0 = (W - SIZE) // 2, (H - SIZE) // 2
    (r,) = rects
    assert (r.u, r.v, r.length) == pytest.approx((grasps[0, 0] - x0, grasps[0, 1] - y0, grasps[0, 3]))
    assert x.shape == (1, SIZE, SIZE)
    out, kw = tmp_path / "n.pt", dict(max_steps=1, progress=False, input_size=SIZE)
    train("ggcnn", tiny, out, epochs=1, frame="native", **kw)
    ck = load_checkpoint(out)
    assert ck["frame"] == {"kind": "native"} and ck["config"]["frame"] == "native"
    with pytest.raises(GraspbenchError, match="frame 'native', not 'square': not resuming"):
        train("ggcnn", tiny, out, epochs=2, resume=True, **kw)
    with pytest.raises(GraspbenchError, match="unknown network frame 'metric'"):
        train("ggcnn", tiny, tmp_path / "m.pt", epochs=1, frame="metric", **kw)
    w = tmp_path / "n-w.pt"
    export_weights(out, w, pick="last")
    assert frame_of(load_weights(w)) == NATIVE
    native = evaluate_offline(w, tiny, split="test")
    square_w = tmp_path / "s-w.pt"
    torch.save({**torch.load(w, weights_only=True), "frame": {"kind": "square"}}, square_w)
    square = evaluate_offline(square_w, tiny, split="test")
    assert native["images"] == square["images"]  # the same scenes, cropped otherwise: other predictions
    scored = [k for k in native if k not in ("checkpoint",)]
    assert [native[k] for k in scored] != [square[k] for k in scored]


@pytest.mark.parametrize("map_loss", ["agree", "bins"])
def test_the_agree_and_bins_map_losses_train_on_label_slots_and_are_recorded(tiny, tmp_path, map_loss):
    out, kw = tmp_path / "a.pt", dict(max_steps=1, progress=False, input_size=SIZE)
    train("ggcnn", tiny, out, epochs=1, map_loss=map_loss, **kw)
    ck = load_checkpoint(out)
    assert ck["config"]["map_loss"] == map_loss and math.isfinite(ck["history"][0]["loss"])
    assert "angle_error_nearest_deg" in ck["history"][0]["val"]


def test_loader_processes_give_the_inline_weights(tiny, tmp_path):
    kw = dict(batch_size=2, progress=False, input_size=SIZE, seed=2)
    inline, loaded = tmp_path / "inline.pt", tmp_path / "loaded.pt"
    train("ggcnn", tiny, inline, epochs=2, **kw)
    train("ggcnn", tiny, loaded, epochs=2, loader_workers=2, **kw)
    a, b = load_checkpoint(inline), load_checkpoint(loaded)
    assert a["step"] == b["step"] == 6
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k  # the same batches in the same order, bit for bit
    assert [h["loader_workers"] for h in b["history"]] == [2, 2]
    patches = dict(kw, input_size=None)  # a patch network's batches (its own rng per scene) too
    train("angle-net", tiny, tmp_path / "p0.pt", epochs=1, max_steps=2, **patches)
    train("angle-net", tiny, tmp_path / "p1.pt", epochs=1, max_steps=2, loader_workers=1, **patches)
    a, b = load_checkpoint(tmp_path / "p0.pt"), load_checkpoint(tmp_path / "p1.pt")
    assert all(torch.equal(v, b["state_dict"][k]) for k, v in a["state_dict"].items())


def test_bfloat16_and_channels_last_train_are_recorded_and_must_match_on_resume(tiny, tmp_path):
    kw = dict(batch_size=4, progress=False, input_size=SIZE, seed=1)
    f32, bf16 = tmp_path / "f32.pt", tmp_path / "bf16.pt"
    train("grconvnet16", tiny, f32, epochs=1, **kw)
    train("grconvnet16", tiny, bf16, epochs=1, precision="bfloat16", channels_last=True, **kw)
    a, b = load_checkpoint(f32), load_checkpoint(bf16)
    assert b["config"]["precision"] == "bfloat16" and b["config"]["channels_last"] is True
    assert a["config"]["precision"] == "float32" and a["config"]["channels_last"] is False
    la, lb = a["history"][0]["loss"], b["history"][0]["loss"]
    assert la != lb and lb == pytest.approx(la, rel=0.05)  # rounded, not another computation
    for k, v in b["state_dict"].items():
        assert v.dtype == a["state_dict"][k].dtype and v.is_contiguous(), k  # float32 weights, plain layout
    with pytest.raises(GraspbenchError, match="precision 'bfloat16', not 'float32': not resuming"):
        train("grconvnet16", tiny, bf16, epochs=2, resume=True, channels_last=True, **kw)
    with pytest.raises(GraspbenchError, match="channels_last True, not False: not resuming"):
        train("grconvnet16", tiny, bf16, epochs=2, resume=True, precision="bfloat16", **kw)
    with pytest.raises(GraspbenchError, match="precision must be one of float32, bfloat16, got 'float16'"):
        train("grconvnet16", tiny, tmp_path / "x.pt", epochs=1, precision="float16", **kw)
    train("grconvnet16", tiny, bf16, epochs=2, resume=True, precision="bfloat16", channels_last=True, **kw)
    assert load_checkpoint(bf16)["epoch"] == 2
    # bfloat16 alone, resumed, gives the uninterrupted run's weights bit for bit (with channels-last too
    # its convolutions' gradients are not bitwise repeatable on every CPU: docs/networks.md)
    full, part = tmp_path / "full.pt", tmp_path / "part.pt"
    train("grconvnet16", tiny, full, epochs=2, precision="bfloat16", **kw)
    train("grconvnet16", tiny, part, epochs=1, precision="bfloat16", **kw)
    train("grconvnet16", tiny, part, epochs=2, resume=True, precision="bfloat16", **kw)
    a, b = load_checkpoint(full), load_checkpoint(part)
    assert all(torch.equal(v, b["state_dict"][k]) for k, v in a["state_dict"].items())


def test_adamw_is_recorded_decays_the_weights_and_must_match_on_resume(tiny, tmp_path, monkeypatch):
    from graspbench import cli
    from graspbench.learning import training

    kw = dict(batch_size=4, progress=False, input_size=SIZE, seed=1, max_steps=2)
    adam, adamw = tmp_path / "adam.pt", tmp_path / "adamw.pt"
    train("ggcnn", tiny, adam, epochs=1, **kw)
    train("ggcnn", tiny, adamw, epochs=1, optimizer="adamw", **kw)
    a, b = load_checkpoint(adam), load_checkpoint(adamw)
    assert a["config"]["optimizer"] == "adam" and b["config"]["optimizer"] == "adamw"
    assert [g["weight_decay"] for g in b["optimizer"]["param_groups"]] == [0.01]
    assert [g["weight_decay"] for g in a["optimizer"]["param_groups"]] == [0.0]
    # the same seed and batches; the decoupled decay takes lr x 0.01 x w more off each weight every step
    assert any(not torch.equal(v, b["state_dict"][k]) for k, v in a["state_dict"].items())
    with pytest.raises(GraspbenchError, match="optimizer 'adamw', not 'adam': not resuming"):
        train("ggcnn", tiny, adamw, epochs=2, resume=True, **kw)
    with pytest.raises(GraspbenchError, match="optimizer must be one of adam, adamw, got 'sgd'"):
        train("ggcnn", tiny, tmp_path / "x.pt", epochs=1, optimizer="sgd", **kw)
    # a checkpoint from before the option is Adam's
    old = load_checkpoint(adam)
    del old["config"]["optimizer"]
    training.save_torch_file(old, adam)
    train("ggcnn", tiny, adam, epochs=2, resume=True, **kw)
    assert load_checkpoint(adam)["epoch"] == 2
    # the command line offers the optimisers train knows, and passes the choice through
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    action = next(a for a in sub.choices["train"]._actions if "--optimizer" in a.option_strings)
    assert tuple(action.choices) == training.OPTIMIZERS and action.default == "adam"
    seen = {}
    monkeypatch.setattr(training, "train", lambda *a, **k: seen.update(k) or {"history": []})
    assert cli.main(["train", "--net", "ggcnn", "--data", str(tiny), "--out", str(tmp_path / "c.pt"), "--epochs", "1",
                     "--optimizer", "adamw"]) == 0
    assert seen["optimizer"] == "adamw"


def test_a_batch_with_a_non_finite_loss_takes_no_step_and_an_epoch_of_them_stops_in_one_line(tiny, tmp_path,
                                                                                             monkeypatch):
    from graspbench.learning.nets.base import GraspNet

    real, calls = GraspNet.compute_loss, {"n": 0}

    def every_second_nan(self, x, y, map_loss="full"):
        loss, terms = real(self, x, y, map_loss)
        calls["n"] += 1
        return (loss * float("nan"), terms) if calls["n"] % 2 == 0 else (loss, terms)

    monkeypatch.setattr(GraspNet, "compute_loss", every_second_nan)
    out = tmp_path / "n.pt"
    s = train("ggcnn", tiny, out, epochs=1, batch_size=2, progress=False, input_size=SIZE)
    ck = load_checkpoint(out)
    assert ck["history"][0]["nonfinite_batches"] == 1 and s["steps"] == 2  # 3 batches, the second skipped
    assert all(torch.isfinite(v).all() for v in ck["state_dict"].values() if v.is_floating_point())
    assert math.isfinite(ck["history"][0]["loss"])
    monkeypatch.setattr(GraspNet, "compute_loss", lambda self, x, y, map_loss="full": (
        real(self, x, y, map_loss)[0] * float("inf"), {}))
    with pytest.raises(GraspbenchError, match=r"epoch 2: the loss or its gradient was not finite in every one of its "
                                              r"3 batches; .*n.pt holds epoch 1"):
        train("ggcnn", tiny, out, epochs=2, batch_size=2, progress=False, input_size=SIZE, resume=True)
    assert load_checkpoint(out)["epoch"] == 1


def test_python_m_graspbench_cli_trains_with_a_loader_process(tiny, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "m.pt"  # the command as `python -m` runs it, its loader a spawned process
    r = subprocess.run([sys.executable, "-m", "graspbench.cli", "train", "--net", "ggcnn", "--data", str(tiny),
                        "--input-size", str(SIZE), "--epochs", "1", "--loader-workers", "1", "--out", str(out),
                        "--no-progress"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout.strip().splitlines()[-1])["steps"] == 1 and load_checkpoint(out)["epoch"] == 1


def test_a_damaged_image_read_by_a_loader_process_is_the_inline_runs_one_line_error(tiny, tmp_path):
    import shutil

    data = tmp_path / "damaged"
    shutil.copytree(tiny, data)
    for png in sorted(data.glob("shards/*/rgb/*.png")):
        png.write_bytes(b"not a png")  # every image: whichever the first batch reads
    errors = []
    for workers in (0, 1):
        with pytest.raises(GraspbenchError) as e:
            train("ggcnn", data, tmp_path / f"d{workers}.pt", epochs=1, progress=False, input_size=SIZE,
                  loader_workers=workers)
        errors.append((type(e.value), str(e.value)))
    assert errors[0] == errors[1] and "damaged shard" in errors[0][1] and "\n" not in errors[0][1], errors
