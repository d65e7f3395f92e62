"""The grasp dataset format, its writer and reader, `graspbench dataset info`, and Cornell /
Jacquard import and export (on small folders written here)."""

import json
import math
import os

import cv2
import numpy as np
import pytest

from graspbench.cli import main
from graspbench.errors import GraspbenchError
from graspbench.learning.dataset import (DamagedShardError, Dataset, DatasetError, DatasetMeta, DatasetWriter,
                                         SplitError, wrap_angle)
from graspbench.learning.dataset_formats import (MalformedFileError, assign_splits, cornell_angle,
                                                 corners_from_rectangle, export_cornell, export_jacquard,
                                                 import_cornell, import_jacquard, jacquard_theta_deg,
                                                 read_cornell_rectangles, rectangle_from_corners)

H, W = 48, 64
K_TRUE = np.array([[50.0, 0, 31.5], [0, 52.0, 23.5], [0, 0, 1]])

# Cornell rectangles, corners p0..p3 ("x y" = column, row), with hand-computed graspbench values
# (centre u, v; angle from +u towards +v; opening |p1 - p0|; jaw |p2 - p1|).
R1 = [(20, 10), (35, 30), (27, 36), (12, 16)]  # closing edge (15, 20): down-right on screen
R1_GB = (23.5, 23.0, math.atan2(20, 15), 25.0, 10.0)
R2 = [(40, 20), (50, 20), (50, 26), (40, 26)]  # axis-aligned
R2_GB = (45.0, 23.0, 0.0, 10.0, 6.0)
R3 = [(30, 40), (30, 28), (34, 28), (34, 40)]  # closing edge straight up: a half turn of straight down
R3_GB = (32.0, 34.0, -math.pi / 2, 12.0, 4.0)
R4 = [(10, 30), (20, 20), (23, 23), (13, 33)]  # closing edge (10, -10): up-right on screen
R4_GB = (16.5, 26.5, -math.pi / 4, 10 * math.sqrt(2), 3 * math.sqrt(2))


def _rgb(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8)


def _depth(seed: int) -> np.ndarray:
    return (0.5 + np.random.default_rng(seed).random((H, W))).astype(np.float32)


def _write_rgb(path, rgb):
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def _rect_lines(*rects) -> str:
    return "".join(f"{x} {y}\n" for r in rects for x, y in r)


def _pcd_depth_mm(u, v):
    return 600.0 + 2 * u + 3 * v


def _write_point_cloud(path):
    lines = ["# .PCD v.7 - Point Cloud Data file format", "FIELDS x y z rgb index", "SIZE 4 4 4 4 4",
             "TYPE F F F F U", "COUNT 1 1 1 1 1", "WIDTH 0", "HEIGHT 1", "POINTS 0", "DATA ascii"]
    for v in range(H):
        for u in range(W):
            if (u + v) % 7 == 0:
                continue  # no reading here
            z = _pcd_depth_mm(u, v)
            x, y = (u - K_TRUE[0, 2]) * z / K_TRUE[0, 0], (v - K_TRUE[1, 2]) * z / K_TRUE[1, 1]
            lines.append(f"{x:.6f} {y:.6f} {z:.6f} 4.2e-39 {v * W + u}")
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def cornell(tmp_path):
    """pcd0100: depth TIFF, 2 positives + 1 negative; pcd0101: TIFF, 1 positive, no cneg file;
    pcd0102 (folder 02): point-cloud depth, 1 positive, 1 negative."""
    src = tmp_path / "cornell"
    (src / "01").mkdir(parents=True)
    (src / "02").mkdir()
    for i, stem in enumerate(("pcd0100", "pcd0101")):
        _write_rgb(src / "01" / f"{stem}r.png", _rgb(i))
        assert cv2.imwrite(str(src / "01" / f"{stem}d.tiff"), _depth(i))
    (src / "01" / "pcd0100cpos.txt").write_text(_rect_lines(R1, R2))
    (src / "01" / "pcd0100cneg.txt").write_text(_rect_lines(R3))
    (src / "01" / "pcd0101cpos.txt").write_text(_rect_lines(R4))
    _write_rgb(src / "02" / "pcd0200r.png", _rgb(2))
    _write_point_cloud(src / "02" / "pcd0200.txt")
    (src / "02" / "pcd0200cpos.txt").write_text(_rect_lines(R2))
    (src / "02" / "pcd0200cneg.txt").write_text(_rect_lines(R1))
    return src


# Jacquard lines "x;y;theta_deg;w;h" and their graspbench values (angle = +theta, wrapped).
J_A0 = ["32;24;30;20;8", "10.5;12.25;-90;15;5"]
J_A0_GB = [(32, 24, math.pi / 6, 20, 8), (10.5, 12.25, -math.pi / 2, 15, 5)]
J_A1 = ["40;30;135;12;6"]
J_A1_GB = [(40, 30, -math.pi / 4, 12, 6)]
J_B0 = ["5;6;0;7;3", "20;20;-45.5;30;10"]
J_B0_GB = [(5, 6, 0, 7, 3), (20, 20, math.radians(-45.5), 30, 10)]


@pytest.fixture
def jacquard(tmp_path):
    """objA: two images with perfect depth; objB: one image with stereo depth only."""
    src = tmp_path / "jacquard"
    for k, (obj, idx, lines, kind) in enumerate([("objA", 0, J_A0, "perfect"), ("objA", 1, J_A1, "perfect"),
                                                 ("objB", 0, J_B0, "stereo")]):
        d = src / obj
        d.mkdir(parents=True, exist_ok=True)
        _write_rgb(d / f"{idx}_{obj}_RGB.png", _rgb(10 + k))
        assert cv2.imwrite(str(d / f"{idx}_{obj}_{kind}_depth.tiff"), _depth(10 + k))
        (d / f"{idx}_{obj}_grasps.txt").write_text("\n".join(lines) + "\n")
    return src


def _same_grasp(a, b, tol=1e-9):
    """(u, v, angle, opening, jaw) equal, the angle modulo pi."""
    da = (a[2] - b[2] + math.pi / 2) % math.pi - math.pi / 2
    return np.allclose(a[:2], b[:2], atol=tol) and abs(da) < tol and np.allclose(a[3:5], b[3:5], atol=tol)


def _assert_grasps(rows, expected):
    rows = [tuple(r) for r in rows]
    assert len(rows) == len(expected)
    for e in expected:
        assert any(_same_grasp(r, e) for r in rows), f"{e} not among {rows}"


def _corner_sets(text):
    pts = np.array([[float(t) for t in ln.split()] for ln in text.splitlines() if ln.strip()]).reshape(-1, 4, 2)
    return [sorted(map(tuple, np.round(p, 6))) for p in pts]


def _scene_by_source(ds, source):
    return next(sc for sc in ds if sc.source == source)


def test_angle_wrap_and_corner_geometry():
    assert wrap_angle(math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(3 * math.pi / 4) == pytest.approx(-math.pi / 4)
    assert wrap_angle(np.array([math.pi, 0.1])) == pytest.approx([0.0, 0.1])
    # the reference's angles (counter-clockwise on screen) are graspbench's negated
    assert cornell_angle(R1_GB[2]) == pytest.approx(math.atan2(-20, 15))
    assert jacquard_theta_deg(math.pi / 6) == pytest.approx(30.0)
    for rect, want in ((R1, R1_GB), (R2, R2_GB), (R3, R3_GB), (R4, R4_GB)):
        got = rectangle_from_corners(np.array(rect, float))
        assert _same_grasp(got, want)
        back = corners_from_rectangle(*got)
        assert sorted(map(tuple, np.round(back, 9))) == sorted(map(tuple, np.round(np.array(rect, float), 9)))


def test_cornell_import_counts_and_rectangles(cornell, tmp_path):
    summary = import_cornell(cornell, tmp_path / "ds", split=(1, 0, 0))
    assert summary["scenes"] == 3 and summary["positives"] == 4 and summary["negatives"] == 2
    ds = Dataset(tmp_path / "ds")
    info = ds.info()
    assert info["total"] == {"scenes": 3, "images": 3, "positives": 4, "negatives": 2}
    assert info["splits"]["train"]["objects"] == 3
    s0 = _scene_by_source(ds, "pcd0100")
    _assert_grasps(s0.positives[:, :5], [R1_GB, R2_GB])
    _assert_grasps(s0.negatives[:, :5], [R3_GB])
    # the reference's Cornell angle, atan2(-dy, dx), is the negative of graspbench's
    assert -math.atan2(-20, 15) == pytest.approx(R1_GB[2])
    np.testing.assert_array_equal(s0.rgb, _rgb(0))
    np.testing.assert_array_equal(s0.depth, _depth(0))
    assert np.isnan(s0.K).all() and np.isnan(s0.T_world_camera).all()  # Cornell TIFFs do not say
    s1 = _scene_by_source(ds, "pcd0101")
    _assert_grasps(s1.positives[:, :5], [R4_GB])
    assert len(s1.negatives) == 0
    assert s0.objects == ["pcd0100"]


def test_cornell_point_cloud_depth_and_intrinsics(cornell, tmp_path):
    import_cornell(cornell, tmp_path / "ds")
    sc = _scene_by_source(Dataset(tmp_path / "ds"), "pcd0200")
    v, u = np.mgrid[0:H, 0:W]
    hole = (u + v) % 7 == 0
    np.testing.assert_allclose(sc.depth[~hole], _pcd_depth_mm(u, v)[~hole] / 1000, rtol=1e-6)
    assert np.all(sc.depth[hole] == 0)
    np.testing.assert_allclose(sc.K, K_TRUE, atol=1e-3)
    _assert_grasps(sc.positives[:, :5], [R2_GB])
    # and back out as a point cloud: the same depth and intrinsics come back
    export_cornell(tmp_path / "ds", tmp_path / "out", point_clouds=True)
    (tmp_path / "out" / "02" / "pcd0200d.tiff").unlink()
    (tmp_path / "out" / "graspbench-export.json").unlink()
    import_cornell(tmp_path / "out", tmp_path / "ds2")
    again = _scene_by_source(Dataset(tmp_path / "ds2"), "pcd0200")
    np.testing.assert_allclose(again.depth, sc.depth, rtol=1e-6)
    np.testing.assert_allclose(again.K, sc.K, atol=1e-3)


def test_cornell_export_round_trip(cornell, tmp_path):
    import_cornell(cornell, tmp_path / "ds", split=(0.5, 0, 0.5))
    summary = export_cornell(tmp_path / "ds", tmp_path / "out")
    assert summary == {"format": "cornell", "scenes": 3, "positives": 4, "negatives": 2, "point_clouds": 0}
    for folder, stem in (("01", "pcd0100"), ("01", "pcd0101"), ("02", "pcd0200")):
        for suffix in ("cpos", "cneg"):
            orig = cornell / folder / f"{stem}{suffix}.txt"
            out = tmp_path / "out" / folder / f"{stem}{suffix}.txt"
            want = _corner_sets(orig.read_text()) if orig.exists() else []
            assert sorted(_corner_sets(out.read_text())) == sorted(want), out
        r = cv2.imread(str(tmp_path / "out" / folder / f"{stem}r.png"))
        np.testing.assert_array_equal(r, cv2.imread(str(cornell / folder / f"{stem}r.png")))
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "out" / "01" / "pcd0100d.tiff"), cv2.IMREAD_UNCHANGED),
                                  _depth(0))
    # graspbench -> Cornell -> graspbench keeps the seeds, objects and the object-wise split
    import_cornell(tmp_path / "out", tmp_path / "ds2")
    a, b = Dataset(tmp_path / "ds"), Dataset(tmp_path / "ds2")
    assert a.meta.split == b.meta.split
    for sa in a:
        sb = next(s for s in b if s.seed == sa.seed)
        assert (sb.objects, sb.split) == (sa.objects, sa.split)
        np.testing.assert_allclose(sb.grasps, sa.grasps, atol=1e-9)


def test_jacquard_import_and_round_trip(jacquard, tmp_path):
    summary = import_jacquard(jacquard, tmp_path / "ds", split=(0.5, 0.5, 0))
    assert (summary["scenes"], summary["positives"], summary["negatives"]) == (3, 5, 0)
    ds = Dataset(tmp_path / "ds")
    _assert_grasps(_scene_by_source(ds, "0_objA").grasps[:, :5], J_A0_GB)
    _assert_grasps(_scene_by_source(ds, "1_objA").grasps[:, :5], J_A1_GB)
    b0 = _scene_by_source(ds, "0_objB")
    _assert_grasps(b0.grasps[:, :5], J_B0_GB)
    np.testing.assert_array_equal(b0.depth, _depth(12))  # the stereo depth, there being no perfect one
    # object-wise: both objA images in one split, objB in the other
    splits = {sc.source: sc.split for sc in ds}
    assert splits["0_objA"] == splits["1_objA"] != splits["0_objB"]
    export_jacquard(tmp_path / "ds", tmp_path / "out")
    for obj, idx in (("objA", 0), ("objA", 1), ("objB", 0)):
        def rows(p):
            return [tuple(float(t) for t in ln.split(";")) for ln in p.read_text().splitlines() if ln.strip()]
        orig = rows(jacquard / obj / f"{idx}_{obj}_grasps.txt")
        out = rows(tmp_path / "out" / obj / f"{idx}_{obj}_grasps.txt")
        assert len(orig) == len(out)
        for o, e in zip(orig, out):
            assert np.allclose([o[0], o[1], o[3], o[4]], [e[0], e[1], e[3], e[4]])
            assert (o[2] - e[2]) % 180 == pytest.approx(0) or (o[2] - e[2]) % 180 == pytest.approx(180)
        rgb = cv2.imread(str(tmp_path / "out" / obj / f"{idx}_{obj}_RGB.png"))
        np.testing.assert_array_equal(rgb, cv2.imread(str(jacquard / obj / f"{idx}_{obj}_RGB.png")))
    assert (tmp_path / "out" / "objB" / "0_objB_perfect_depth.tiff").is_file()


def test_cornell_to_jacquard_and_back_keeps_the_geometry(cornell, tmp_path):
    import_cornell(cornell, tmp_path / "ds")
    summary = export_jacquard(tmp_path / "ds", tmp_path / "jq")
    assert summary["positives"] == 4 and summary["dropped_negatives"] == 2
    lines = (tmp_path / "jq" / "pcd0100" / "0_pcd0100_grasps.txt").read_text().splitlines()
    got = [tuple(float(t) for t in ln.split(";")) for ln in lines]
    # by hand from R1, R2: x, y = centre; theta = -(Cornell angle atan2(-dy, dx)) in degrees; w, h = edges
    want = [(23.5, 23.0, -math.degrees(math.atan2(-20, 15)), 25.0, 10.0), (45.0, 23.0, 0.0, 10.0, 6.0)]
    for g in want:
        assert any(np.allclose(g, r) for r in got), (g, got)
    # Jacquard -> graspbench -> Cornell gives the original Cornell positives back
    import_jacquard(tmp_path / "jq", tmp_path / "ds2")
    export_cornell(tmp_path / "ds2", tmp_path / "cornell2")
    out = tmp_path / "cornell2" / "01" / "pcd0100cpos.txt"
    assert sorted(_corner_sets(out.read_text())) == sorted(_corner_sets(_rect_lines(R1, R2)))


def test_nan_rectangles_are_skipped_and_counted(tmp_path):
    p = tmp_path / "pcd0100cpos.txt"
    p.write_text(_rect_lines(R2) + "NaN NaN\n1 2\n3 4\n5 6\n")
    rects, skipped = read_cornell_rectangles(p)
    assert len(rects) == 1 and skipped == 1


@pytest.mark.parametrize("case, needle", [
    ("three_lines", r"pcd0100cpos\.txt: the rectangle from line 5 has 3 corner line"),
    ("not_a_number", r"pcd0100cneg\.txt line 2: expected 'x y'"),
    ("missing_image", r"missing image .*pcd0101r\.png"),
    ("missing_depth", r"missing depth .*pcd0101"),
])
def test_malformed_cornell_files_are_named(cornell, tmp_path, case, needle):
    d = cornell / "01"
    if case == "three_lines":
        (d / "pcd0100cpos.txt").write_text(_rect_lines(R1) + "1 2\n3 4\n5 6\n")
    elif case == "not_a_number":
        (d / "pcd0100cneg.txt").write_text("30 40\n30 abc\n34 28\n34 40\n")
    elif case == "missing_image":
        (d / "pcd0101r.png").unlink()
    else:
        (d / "pcd0101d.tiff").unlink()
    with pytest.raises(MalformedFileError, match=needle):
        import_cornell(cornell, tmp_path / "ds", scenes_per_shard=1)
    assert not (tmp_path / "ds").exists()  # a failed import leaves no half dataset


def test_malformed_jacquard_files_are_named_in_one_cli_line(jacquard, tmp_path, capsys):
    (jacquard / "objA" / "1_objA_grasps.txt").write_text("40;30;135;12\n")
    assert main(["dataset", "import", "--format", "jacquard", str(jacquard), str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "1_objA_grasps.txt line 1: expected 'x;y;theta_deg;w;h'" in err
    assert issubclass(MalformedFileError, GraspbenchError)
    assert not (tmp_path / "ds").exists()
    (jacquard / "objA" / "1_objA_grasps.txt").write_text("40;30;135;12;6\n")
    (jacquard / "objB" / "0_objB_RGB.png").unlink()
    with pytest.raises(MalformedFileError, match=r"missing image .*0_objB_RGB\.png"):
        import_jacquard(jacquard, tmp_path / "ds")


def _add(w, seed, objects, split=None, n_pos=2, n_neg=1):
    grasps = [[10 + i, 20, 0.1 * i, 15, 5, 1] for i in range(n_pos)] + [[30, 30, 3.0, 10, 4, 0] for _ in range(n_neg)]
    w.add_scene(_rgb(seed), _depth(seed), K_TRUE, np.eye(4), grasps, objects, seed=seed, split=split)


def test_writer_reader_round_trip_and_info(tmp_path):
    meta = DatasetMeta(name="toy", split={"train": ["a", "b"], "val": ["c"], "test": ["d"]}, suite="ur5-wrist-single",
                       seeds={"base": 0, "count": 4}, metadata={"note": "x"})
    with DatasetWriter(tmp_path / "ds", meta, scenes_per_shard=2) as w:
        _add(w, 0, ["a"])
        _add(w, 1, ["a", "b"], n_neg=0)
        _add(w, 2, ["c"], n_pos=1)
        _add(w, 3, ["d"], split="test", n_pos=0, n_neg=3)
    ds = Dataset(tmp_path / "ds")
    assert len(ds) == 4 and ds.seeds == [0, 1, 2, 3]
    info = ds.info()
    assert info["shards"] == 2
    assert info["splits"]["train"] == {"scenes": 2, "images": 2, "positives": 4, "negatives": 1, "objects": 2}
    assert info["splits"]["val"] == {"scenes": 1, "images": 1, "positives": 1, "negatives": 1, "objects": 1}
    assert info["splits"]["test"] == {"scenes": 1, "images": 1, "positives": 0, "negatives": 3, "objects": 1}
    sc = ds.split("val")[0]
    np.testing.assert_array_equal(sc.rgb, _rgb(2))
    np.testing.assert_array_equal(sc.depth, _depth(2))
    np.testing.assert_array_equal(sc.K, K_TRUE)
    assert sc.grasps[-1, 2] == pytest.approx(3.0 - math.pi)  # stored wrapped to [-pi/2, pi/2)
    raw = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert raw["suite"] == "ur5-wrist-single" and raw["counts"]["train"]["scenes"] == 2
    assert raw["metadata"] == {"note": "x"}


def test_a_ctrl_c_while_a_shard_is_written_comes_after_it(tmp_path, monkeypatch):
    """Ctrl-C between a shard's rename and the writer's bookkeeping used to make close() write it
    again into the renamed folder; now it is held until the shard is whole and counted."""
    import signal

    from graspbench.learning import dataset as dataset_module

    rename = os.rename

    def interrupted_rename(src, dst):
        rename(src, dst)
        os.kill(os.getpid(), signal.SIGINT)  # arrives just after the shard is renamed into place

    w = DatasetWriter(tmp_path / "ds", {"name": "toy"}, scenes_per_shard=2)
    _add(w, 0, ["a"], split="train")
    monkeypatch.setattr(dataset_module.os, "rename", interrupted_rename)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # Python's own Ctrl-C, whatever ran before
    try:
        with pytest.raises(KeyboardInterrupt):
            _add(w, 1, ["a"], split="train")  # the second scene completes the shard
    finally:
        signal.signal(signal.SIGINT, before)
    monkeypatch.setattr(dataset_module.os, "rename", rename)
    w.close()  # nothing left to write twice
    ds = Dataset(tmp_path / "ds")
    assert ds.seeds == [0, 1] and ds.info()["shards"] == 1


def test_writer_is_atomic_and_resumes(tmp_path):
    root = tmp_path / "ds"
    w = DatasetWriter(root, {"name": "toy"}, scenes_per_shard=2)
    for seed in range(3):
        _add(w, seed, [f"o{seed}"], split="train")
    w._lock.close()  # the writer dies: its third scene sits in an unfinished shard
    shards = root / "shards"
    assert sorted(p.name for p in shards.iterdir()) == [f".tmp-shard-00001-{os.getpid()}", "shard-00000"]
    junk = shards / ".tmp-shard-00007-1"
    (junk / "rgb").mkdir(parents=True)
    (junk / "rgb" / "9.png").write_bytes(b"half a png")
    ds = Dataset(root)
    assert len(ds) == 2 and ds.info()["total"]["scenes"] == 2  # only whole shards are seen
    with DatasetWriter(root, {"name": "toy"}, scenes_per_shard=2) as w2:
        assert 0 in w2 and 1 in w2 and 2 not in w2
        assert not junk.exists()
        with pytest.raises(DatasetError, match="seed 1 is already"):
            _add(w2, 1, ["o1"], split="train")
        _add(w2, 2, ["o2"], split="train")
    assert sorted(p.name for p in shards.iterdir()) == ["shard-00000", "shard-00001"]
    assert Dataset(root).seeds == [0, 1, 2]
    # killed after a shard was renamed into place but before dataset.json was rewritten
    raw = json.loads((root / "dataset.json").read_text())
    raw["split"]["train"] = ["o0"]
    (root / "dataset.json").write_text(json.dumps(raw))
    DatasetWriter(root).close()
    assert Dataset(root).meta.split["train"] == ["o0", "o1", "o2"]
    with pytest.raises(DatasetError, match="holds dataset 'toy', not 'other'"):
        DatasetWriter(root, {"name": "other"})


def test_object_wise_split_is_enforced(tmp_path):
    meta = {"name": "toy", "split": {"train": ["a"], "test": ["mug"]}}
    with DatasetWriter(tmp_path / "ds", meta) as w:
        with pytest.raises(SplitError, match="train scene but its object 'mug' is in the test split"):
            _add(w, 0, ["a", "mug"], split="train")
        _add(w, 1, ["mug"])  # the split follows the objects
        _add(w, 2, ["a", "new"])
        with pytest.raises(SplitError, match="give its split"):
            _add(w, 3, ["mug", "a"])
    ds = Dataset(tmp_path / "ds")
    assert [s.split for s in ds] == ["test", "train"] and "new" in ds.meta.split["train"]
    with pytest.raises(SplitError, match="both the train and the test split"):
        DatasetWriter(tmp_path / "ds2", {"split": {"train": ["x"], "test": ["x"]}})
    # a tampered description: the test object listed as train is caught by info
    raw = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    raw["split"] = {"train": ["a", "new", "mug"], "val": [], "test": []}
    (tmp_path / "ds" / "dataset.json").write_text(json.dumps(raw))
    with pytest.raises(SplitError, match="object 'mug' of test scene 1"):
        Dataset(tmp_path / "ds").info()


def test_assign_splits_is_object_wise_and_deterministic():
    names = [f"obj{i}" for i in range(20)]
    a = assign_splits(names, (0.8, 0.1, 0.1))
    assert [len(a[s]) for s in ("train", "val", "test")] == [16, 2, 2]
    assert a == assign_splits(list(reversed(names)) + names[:3], (0.8, 0.1, 0.1))
    assert [len(v) for v in assign_splits(["x", "y", "z"], (0.8, 0.1, 0.1)).values()] == [1, 1, 1]
    assert assign_splits(["x"], (0.8, 0.1, 0.1))["train"] == ["x"]


def test_cli_dataset_info_import_export(cornell, tmp_path, capsys):
    ds = tmp_path / "ds"
    assert main(["dataset", "import", "--format", "cornell", "--split", "1,0,0", str(cornell), str(ds)]) == 0
    assert json.loads(capsys.readouterr().out)["scenes"] == 3
    assert main(["dataset", "info", str(ds), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["total"] == {"scenes": 3, "images": 3, "positives": 4, "negatives": 2}
    assert main(["dataset", "info", str(ds)]) == 0
    text = capsys.readouterr().out
    assert "positives" in text and any(ln.split()[:1] == ["total"] and ln.split()[2:] == ["3", "3", "4", "2"]
                                       for ln in text.splitlines())
    assert main(["dataset", "export", "--format", "jacquard", str(ds), str(tmp_path / "jq")]) == 0
    assert json.loads(capsys.readouterr().out)["dropped_negatives"] == 2
    assert main(["dataset", "info", str(tmp_path / "jq")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not a graspbench dataset" in err
    assert main(["dataset", "import", "--format", "cornell", "--split", "1,x", str(cornell), str(tmp_path / "d3")]) == 2
    assert "--split takes three fractions" in capsys.readouterr().err
    (next((ds / "shards").iterdir()) / "grasps.parquet").write_bytes(b"not parquet")
    assert main(["dataset", "info", str(ds)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "damaged shard" in err and "shard-00000" in err
    with pytest.raises(DamagedShardError):
        Dataset(ds)


def test_jacquard_export_at_its_image_size(cornell, tmp_path, capsys):
    import_cornell(cornell, tmp_path / "ds")
    assert main(["dataset", "export", "--format", "jacquard", "--size", "128", str(tmp_path / "ds"),
                 str(tmp_path / "jq")]) == 0
    capsys.readouterr()
    d = tmp_path / "jq" / "pcd0200"
    rgb = cv2.imread(str(d / "0_pcd0200_RGB.png"))
    depth = cv2.imread(str(d / "0_pcd0200_perfect_depth.tiff"), cv2.IMREAD_UNCHANGED)
    assert rgb.shape == (128, 128, 3) and depth.shape == (128, 128)
    # 64x48 -> x2 -> 128x96, padded by 16 rows above and below; pixel centres: u' = 2 (u + 0.5) - 0.5
    src = _scene_by_source(Dataset(tmp_path / "ds"), "pcd0200")
    np.testing.assert_array_equal(depth[16:112:2, 0::2], src.depth)
    assert np.all(depth[:16] == 0) and np.all(depth[112:] == 0)
    got = [tuple(float(t) for t in ln.split(";")) for ln in (d / "0_pcd0200_grasps.txt").read_text().splitlines()]
    assert np.allclose(got, [(90.5, 62.5, 0.0, 20.0, 12.0)])  # R2: centre (45, 23), opening 10, jaw 6
    K = json.loads((tmp_path / "jq" / "graspbench-export.json").read_text())["scenes"]["0_pcd0200"]["K"]
    np.testing.assert_allclose(np.reshape(K, (3, 3)), [[100, 0, 63.5], [0, 104, 63.5], [0, 0, 1]], atol=2e-3)
    assert main(["dataset", "export", "--format", "cornell", "--size", "128", str(tmp_path / "ds"),
                 str(tmp_path / "c2")]) == 2
    assert "--size is for --format jacquard" in capsys.readouterr().err


def test_writer_checks_its_input(tmp_path):
    with DatasetWriter(tmp_path / "ds", {"name": "toy"}) as w:
        with pytest.raises(DatasetError, match="depth is"):
            w.add_scene(_rgb(0), np.zeros((H, W + 1)), K_TRUE, None, [], ["a"], seed=0, split="train")
        with pytest.raises(DatasetError, match="must be \\(N, 6\\)"):
            w.add_scene(_rgb(0), _depth(0), K_TRUE, None, [[1, 2, 3, 4, 5]], ["a"], seed=0, split="train")
        with pytest.raises(DatasetError, match="has no jaw"):
            w.add_scene(_rgb(0), _depth(0), K_TRUE, None, [{"u": 1, "v": 2, "angle": 0, "width_px": 9, "outcome": 1}],
                        ["a"], seed=0, split="train")
        labels = [{"u": 1, "v": 2, "angle": math.pi, "width_px": 9, "jaw": 4, "outcome": True}]
        w.add_scene(_rgb(0), _depth(0), K_TRUE, None, labels, ["a"], seed=0, split="train")
        assert w.seeds == {0}
    sc = Dataset(tmp_path / "ds")[0]
    np.testing.assert_allclose(sc.grasps, [[1, 2, 0, 9, 4, 1]], atol=1e-12)
    assert np.isnan(sc.T_world_camera).all()
    with pytest.raises(DatasetError, match="not empty and holds no dataset.json"):
        (tmp_path / "other").mkdir()
        (tmp_path / "other" / "x.txt").write_text("x")
        DatasetWriter(tmp_path / "other", {"name": "toy"})
    assert [p.name for p in (tmp_path / "other").iterdir()] == ["x.txt"]  # nothing written into it


def test_a_bad_point_cloud_line_is_named(cornell, tmp_path):
    pcd = cornell / "02" / "pcd0200.txt"
    lines = pcd.read_text().splitlines()
    lines[20] = "1.0 2.0 oops 4.2e-39 7"
    pcd.write_text("\n".join(lines) + "\n")
    with pytest.raises(MalformedFileError, match=r"pcd0200\.txt line 21: expected 5 numbers"):
        import_cornell(cornell, tmp_path / "ds")
    lines[20] = f"1.0 2.0 600 4.2e-39 {W * H}"
    pcd.write_text("\n".join(lines) + "\n")
    with pytest.raises(MalformedFileError, match=r"pcd0200\.txt line 21: index 3072 is not a pixel of the 64x48"):
        import_cornell(cornell, tmp_path / "ds")


def test_a_killed_writer_process_leaves_whole_shards(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = (
        "import os, sys, numpy as np\n"
        "from graspbench.learning.dataset import DatasetWriter\n"
        "w = DatasetWriter(sys.argv[1], {'name': 'toy'}, scenes_per_shard=2)\n"
        "for seed in range(3):\n"
        "    w.add_scene(np.zeros((8, 8, 3), np.uint8), np.ones((8, 8)), np.eye(3), None,\n"
        "                [[4, 4, 0, 3, 1, 1]], [f'o{seed}'], seed=seed, split='train')\n"
        "os._exit(9)  # killed with the third scene in an unfinished shard\n"
    )
    root = tmp_path / "ds"
    proc = subprocess.run([sys.executable, "-c", script, str(root)], cwd=Path(__file__).resolve().parents[2],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 9, proc.stderr
    assert Dataset(root).seeds == [0, 1]
    with DatasetWriter(root) as w:  # the lock died with the process; resume goes on
        assert 2 not in w
        _add(w, 2, ["o2"], split="train")
    assert Dataset(root).seeds == [0, 1, 2]
    assert not [p for p in (root / "shards").iterdir() if p.name.startswith(".tmp")]
