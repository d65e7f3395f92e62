"""The learned grasp-map policies (ggcnn, ggcnn2, grconvnet): options, the network frame end to end,
the shipped weights, and a run through ``graspbench run`` (needs torch)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.cli import main  # noqa: E402
from graspbench.learning.dataset import DatasetMeta, DatasetWriter  # noqa: E402
from graspbench.learning.nets import net_info  # noqa: E402
from graspbench.learning.rectangles import GraspRectangle  # noqa: E402
from graspbench.learning.training import train  # noqa: E402
from graspbench.learning.weights import TRAINED_DIR, export_weights, load_weights  # noqa: E402
from graspbench.observation import Observation  # noqa: E402
from graspbench.policies.api import ImageGrasp  # noqa: E402
from graspbench.policies.learned import GraspNetPolicy  # noqa: E402
from graspbench.policies.learned_table import LEARNED_POLICIES  # noqa: E402
from graspbench.policies.registry import LEARNED, PolicyLoadError, load_policy  # noqa: E402

H, W = 72, 96  # wider than high: the policy sees the centred 72 x 72 square, x0 = 12
U, V, A, OPENING = 49.3, 34.6, 0.6, 20.0  # the one label, in the image's pixels


def replace_obs(obs: Observation, rgb: np.ndarray) -> Observation:
    return replace(obs, rgb=rgb)


def _observation(depth: np.ndarray) -> Observation:
    return Observation(rgb=np.zeros((*depth.shape, 3), np.uint8), depth=depth, K=np.eye(3), T_world_camera=np.eye(4),
                       table_height=0.0, workspace_min=np.zeros(3), workspace_max=np.ones(3))


@pytest.fixture(scope="module")
def overfit(tmp_path_factory):
    """GG-CNN overfitted on one image, exported as a weights file; the image's depth."""
    root = tmp_path_factory.mktemp("learned")
    depth = np.full((H, W), 0.7, np.float32)
    depth[GraspRectangle(U, V, A + math.pi / 2, 30, 10).mask((H, W))] = 0.6
    with DatasetWriter(root / "one", DatasetMeta(name="one", split={"train": ["a"], "val": [], "test": []})) as w:
        w.add_scene(np.zeros((H, W, 3), np.uint8), depth, np.full((3, 3), np.nan), None,
                    [[U, V, A, OPENING, 10, 1]], ["a"], seed=0, split="train")
    # the network sees the 72 x 72 centre at 48 x 48: the policy must undo both the crop and the scale
    train("ggcnn", root / "one", root / "one.ckpt", epochs=60, lr=2e-3, batch_size=1, progress=False, input_size=48,
          augment=False, val_split=None)
    export_weights(root / "one.ckpt", root / "one.pt", pick="last")
    return root / "one.pt", depth


@pytest.mark.parametrize("optimise", [True, False])
def test_the_policy_predicts_the_label_in_the_image_pixels(overfit, optimise):
    weights, depth = overfit
    policy = load_policy(f"ggcnn:weights={weights},optimise={str(optimise).lower()}")
    grasps = policy.predict(_observation(depth))
    assert 1 <= len(grasps) <= 3
    g = grasps[0]
    assert abs(g.u - U) <= 3 and abs(g.v - V) <= 3  # in the 96-px-wide image, not the 72-px network frame
    assert math.degrees(abs((g.angle - A + math.pi / 2) % math.pi - math.pi / 2)) < 10
    assert abs(g.width_px - OPENING) < 4 and 0 <= g.quality <= 1
    assert [q.quality for q in grasps] == sorted((q.quality for q in grasps), reverse=True)


def test_options_and_their_errors(overfit, tmp_path):
    weights, depth = overfit
    assert len(load_policy(f"ggcnn:weights={weights},num_grasps=1").predict(_observation(depth))) == 1
    for opts, match in (("num_grasps=0", "num_grasps must be an integer >= 1"),
                        ("threads=0", "threads must be an integer >= 1"),
                        ("device=tpu", "device must be 'cpu', 'cuda' or 'cuda:N'"),
                        ("bfloat16=1", "bfloat16 must be true or false")):
        with pytest.raises(PolicyLoadError, match=match):
            load_policy(f"ggcnn:weights={weights},{opts}")
    if not torch.cuda.is_available():
        with pytest.raises(PolicyLoadError, match="torch sees no CUDA device"):
            load_policy(f"ggcnn:weights={weights},device=cuda")
    with pytest.raises(PolicyLoadError, match="holds 'ggcnn' weights; this policy runs grconvnet16, grconvnet"):
        load_policy(f"grconvnet:weights={weights}")
    with pytest.raises(PolicyLoadError, match="no weights at"):
        load_policy(f"ggcnn2:weights={tmp_path / 'none.pt'}")


#: (policy, its net) of every built-in learned policy but cascaded-angle (two nets:
#: test_the_shipped_cascade_loads_and_says_where_it_came_from)
ONE_NET = [("ggcnn", "ggcnn"), ("ggcnn2", "ggcnn2"), ("grconvnet", "grconvnet16"), ("grasp-dsc", "grasp-dsc"),
           ("tf-grasp", "tf-grasp"), ("se-resunet", "se-resunet"), ("dcsfc-grasp", "dcsfc-grasp"), ("sgnet", "sgnet"),
           ("rgbd-fusion", "rgbd-fusion")]


#: (policy, its net, its published source file) of the policies that run their authors' own weights
PUBLISHED = [("ggcnn-cornell", "ggcnn", "ggcnn_epoch_23_cornell_statedict.pt"),
             ("ggcnn2-cornell", "ggcnn2", "ggcnn2_epoch_50_cornell_statedict.pt"),
             ("grconvnet-cornell", "grconvnet16", "grconvnet3_cornell_rgbd_ch16_epoch_30_iou_0.97")]


def test_every_learned_policy_is_checked_here():
    assert {p for p, _ in ONE_NET} | {p for p, _, _ in PUBLISHED} | {"cascaded-angle"} == set(LEARNED)


@pytest.mark.parametrize("policy,net,source", PUBLISHED)
def test_the_imported_weights_say_where_they_came_from_and_their_licence_is_beside_them(policy, net, source):
    p = load_policy(policy)
    assert isinstance(p, GraspNetPolicy) and p.weights_path.parent == TRAINED_DIR / "published"
    assert p.meta["net"] == net and p.meta["provenance"]["source"] == source
    assert len(p.meta["provenance"]["sha256"]) == 64 and p.meta["pick"] == "published"
    assert p.frame.kind == "native" and p.maps.angle == "ccw" and p.size == net_info(net).input_size
    assert p.view == "camera"
    licence = "LICENSE-grconvnet.txt" if net.startswith("grconvnet") else "LICENSE-ggcnn.txt"
    assert "Redistribution" in (TRAINED_DIR / "published" / licence).read_text()


def test_the_authors_ggcnn_sees_the_fixed_kinect_view_in_its_own_frame_only(tmp_path):
    """The imported GG-CNN on the RM65's fixed Kinect view: cropped at native resolution (its
    weights' frame) it grasps; shrunk into graspbench's square frame it does not (the picture the
    network frame used to give every camera)."""
    from graspbench.running.runner import run
    from graspbench.running.store import load

    out = run("rm65-kinect-single", ["ggcnn-cornell", "ggcnn-cornell:frame=square"], 12, seed=5, workers=2,
              out=tmp_path / "run", progress=False)
    rates = load(out).groupby("policy")["success"].mean()
    assert rates["ggcnn-cornell"] >= 0.5 and rates["ggcnn-cornell[frame=square]"] <= 0.1, rates


@pytest.mark.parametrize("policy,net", ONE_NET)
def test_the_shipped_weights_load_and_say_where_they_came_from(policy, net):
    p = load_policy(policy)
    assert isinstance(p, GraspNetPolicy) and p.weights_path.parent == TRAINED_DIR
    # trained on the wrist camera's top-down view: the grasp-map policies re-project other cameras into it
    assert p.view == "topdown"
    w = load_weights(p.weights_path)
    # GG-CNN, GG-CNN2, GR-ConvNet-16 and SE-ResUNet ship the last epoch of a fine-tune (with clutter data) of
    # earlier weights of their own; rgbd-fusion the last epoch of its training with the clutter data
    fine_tuned = policy in ("ggcnn", "ggcnn2", "grconvnet", "se-resunet")
    last = fine_tuned or policy == "rgbd-fusion"
    assert w["net"] == net and w["pick"] == ("last" if last else "best") and w["val"]["images"] > 0
    init = w["trained"]["config"].get("init")
    assert (init is not None and init["net"] == net) if fine_tuned else init is None
    assert sum(v.numel() for v in w["state_dict"].values() if v.is_floating_point()) >= net_info(net).parameters
    t = w["trained"]
    # the suite's name when the dataset was made: files trained before the rename say seed000-single
    assert t["dataset"]["name"].startswith(("ur5-wrist-single", "seed000-single")) and len(t["dataset"]["hash"]) == 64
    assert t["epochs"] >= w["epoch"] >= 1 and t["git"]["commit"]
    # GG-CNN's and Grasp-DSC's weights run at 120 px, GR-ConvNet-16's, SGNet's, DCSFC-Grasp's and SE-ResUNet's at
    # 112, TF-Grasp's at 128: their angle heads learn (next to) nothing at the design sizes; all but GG-CNN's and
    # GR-ConvNet-16's trained in bfloat16
    sizes = {"ggcnn": 120, "grasp-dsc": 120, "grconvnet": 112, "sgnet": 112, "dcsfc-grasp": 112, "se-resunet": 112,
             "tf-grasp": 128}
    assert p.size == sizes.get(policy, net_info(net).input_size) == w["input_spec"]["size"]
    bf16 = ("grasp-dsc", "sgnet", "dcsfc-grasp", "se-resunet", "tf-grasp")
    assert t["config"].get("precision", "float32") == ("bfloat16" if policy in bf16 else "float32")
    assert p.inputs == ({"rgb", "depth"} if net_info(net).channels == "rgbd" else {"depth"})


# the planned epochs a shipped file's training recorded, where it is not its recipe's: Grasp-DSC's run was
# planned at 30 and stopped after 18 (its loss was not finite from epoch 16), so its recipe trains 15
_PLANNED = {"grasp-dsc": 30}


@pytest.mark.parametrize("row", [r for r in LEARNED_POLICIES if r.needs_data], ids=lambda r: r.name)
def test_the_shipped_file_records_the_training_its_recipe_runs(row):
    """A shipped weights file was made by its row's steps (``make weights``): the optimiser, learning
    rate, batch, precision, memory layout, planned epochs, input size, fine-tune start and datasets
    (in order) of the training it records are those of the step that trains its checkpoint, and its
    pick and number format those of the step that exports it."""
    import shlex

    from graspbench.cli import build_parser
    from graspbench.policies.learned_table import DATASETS, weights_steps

    parser = build_parser()
    made = {}  # dataset folder -> the name its dataset records: suite and base seed
    for step in DATASETS:
        a = parser.parse_args(shlex.split(step))
        made[a.out] = f"{a.suite}-s{a.seed}"
    args = [parser.parse_args(shlex.split(s)) for s in weights_steps([row.name])]
    export = next(a for a in args if a.command == "export-weights" and a.out == f"graspbench/trained/{row.weights_file}")
    trained = next(a for a in args if a.command == "train" and a.out == export.ckpt)
    w = load_weights(TRAINED_DIR / row.weights_file)
    t, c = w["trained"], w["trained"]["config"]
    assert (c["lr"], c["batch_size"], c.get("optimizer", "adam"), c.get("precision", "float32"),
            c.get("channels_last", False)) == (trained.lr, trained.batch_size, trained.optimizer, trained.precision,
                                               trained.channels_last)
    assert t["planned_epochs"] == _PLANNED.get(row.name, trained.epochs) and t["epochs"] >= w["epoch"]
    assert w["input_spec"]["size"] == (trained.input_size or net_info(w["net"]).input_size)
    assert (c["init"] is not None) == (trained.init is not None)
    # files trained before the suite's rename name its dataset seed000-single
    assert [x["name"].replace("seed000-single", "ur5-wrist-single") for x in t["dataset"]["parts"]] == [
        made[d] for d in trained.data]
    assert w["pick"] == export.pick
    assert (w.get("dtype") or "float32") == ("float16" if export.half else "int8" if export.int8 else "float32")


def test_shipped_weights_are_small():
    files = sorted(TRAINED_DIR.glob("*.pt"))
    assert [f.name for f in files] == ["angle-net.pt", "cascade-detector.pt", "dcsfc-grasp.pt", "ggcnn.pt",
                                       "ggcnn2.pt", "grasp-dsc.pt", "grconvnet16.pt", "rgbd-fusion.pt", "se-resunet.pt",
                                       "sgnet.pt", "tf-grasp.pt"]
    # TF-Grasp's 6.8 M parameters ship as float16 (13.6 MB), DCSFC-Grasp's 3.0 M (6.1 MB) and SGNet's 1.1 M
    # (2.2 MB) too; Angle-Net's 4096-neuron layer is most of its 8.8 MB
    for half in ("tf-grasp.pt", "dcsfc-grasp.pt", "sgnet.pt", "grasp-dsc.pt"):
        assert load_weights(TRAINED_DIR / half)["dtype"] == "float16"
    # SE-ResUNet's 16.3 M parameters ship as int8 (16.5 MB; 32.6 MB even as float16)
    assert load_weights(TRAINED_DIR / "se-resunet.pt")["dtype"] == "int8"
    assert sum(f.stat().st_size for f in files) < 53e6


def test_a_learned_policy_runs_through_graspbench_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--suite", "ur5-wrist-single", "--policy", "ggcnn", "--policy", "grconvnet:num_grasps=2",
                 "--trials", "2", "--seed", "0", "--workers", "1", "--out", str(out)]) == 0
    rows = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    assert sorted({r["policy"] for r in rows}) == ["ggcnn", "grconvnet[num_grasps=2]"] and len(rows) == 4
    assert all(r["failure"] not in ("policy_error", "error", "timeout") for r in rows)
    assert any(r["failure"] != "no_grasp" for r in rows)  # the trained nets find a grasp to try
    assert all(r["predict_s"] > 0 for r in rows)


def test_evaluate_offline_takes_a_learned_policy(overfit, tmp_path, capsys):
    weights, _ = overfit
    data = weights.parent / "one"
    assert main(["evaluate-offline", "--policy", f"ggcnn:weights={weights}", "--data", str(data), "--split", "train",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["net"] == "ggcnn" and res["accuracy"] == 1.0 and res["images"] == 1
    assert main(["evaluate-offline", "--policy", "centroid-pca", "--data", str(data)]) == 2
    assert "not a grasp-map network policy" in capsys.readouterr().err
    assert main(["evaluate-offline", "--policy", f"ggcnn:weights={weights},num_grasps=2", "--data", str(data)]) == 2
    assert "takes the options weights and device, not num_grasps" in capsys.readouterr().err


def _scale_spy(monkeypatch):
    """The ``scale`` of every ``maps_to_grasps`` call a network makes (recorded, then run)."""
    import graspbench.learning.grasp_maps as gm
    import graspbench.learning.nets.base as base

    seen, real = [], gm.maps_to_grasps

    def spy(*args, **kw):
        seen.append(kw.get("scale", 1.0))
        return real(*args, **kw)

    monkeypatch.setattr(base, "maps_to_grasps", spy)
    return seen


def test_offline_scoring_finds_peaks_at_the_size_the_net_runs_at(overfit, monkeypatch, capsys):
    """The overfit GG-CNN runs at 48 px (design 300 px): validation and ``evaluate-offline`` space
    its peaks 3 px apart (20 x 48 / 300), as its policy does."""
    weights, _ = overfit
    seen = _scale_spy(monkeypatch)
    assert main(["evaluate-offline", "--policy", f"ggcnn:weights={weights}", "--data", str(weights.parent / "one"),
                 "--split", "train", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["accuracy"] == 1.0
    assert seen == [pytest.approx(48 / 300)]


def test_graspbench_policies_lists_the_nets(capsys):
    assert main(["policies"]) == 0
    out = capsys.readouterr().out
    options = {"cascaded-angle ": "detector, angle_net, refine, device, num_grasps",
               "rgbd-fusion ": "weights, refine, max_tilt_deg, detect_threshold, device, num_grasps"}
    assert LEARNED == ("ggcnn", "ggcnn2", "grconvnet", "grasp-dsc", "tf-grasp", "se-resunet", "dcsfc-grasp", "sgnet",
                       "cascaded-angle", "rgbd-fusion", "ggcnn-cornell", "ggcnn2-cornell", "grconvnet-cornell")
    for name in (f"{n} " for n in LEARNED):
        line = next(ln for ln in out.splitlines() if ln.startswith(name))
        assert options.get(name, "weights, device, num_grasps") in line, line


@pytest.mark.parametrize("name", ["ggcnn2", "grconvnet"])
def test_predict_batch_equals_predict_one_by_one(name):
    from dataclasses import replace

    from graspbench.policies.api import batches
    from graspbench.running.runner import trial_seed
    from graspbench.trial.run import first_observation
    from graspbench.world.suite import load_suite

    suite = load_suite("ur5-wrist-single")
    obs = [first_observation(suite.scene, trial_seed(0, i))[1] for i in range(3)]
    obs.append(replace(obs[0], rgb=obs[0].rgb[10:-10, 20:], depth=obs[0].depth[10:-10, 20:]))  # another size
    policy = load_policy(f"{name}:view=camera")  # the network on each image as it is (one is cropped)
    assert batches(policy) and not batches(load_policy("centroid-pca"))
    together = policy.predict_batch(obs)
    from graspbench.learning.grasp_maps import maps_to_grasps
    from graspbench.learning.net_frame import grasp_to_image, image_to_net

    alone = []  # each image through the network and the reference post-processing on its own
    for o in obs:
        x = image_to_net(o.depth, o.rgb, policy.net.spec.channels, policy.size)
        m = policy.net.predict_maps(x)[0]
        alone.append([grasp_to_image(g, o.depth.shape, policy.size)
                      for g in maps_to_grasps(*m, num_grasps=policy.num_grasps,
                                              scale=policy.net.post_scale(policy.size))])
    assert len(together) == len(obs) and policy.predict_batch([]) == []
    for a, b in zip(together, alone):
        assert len(a) == len(b) >= 1
        for g, h in zip(a, b):
            assert (g.u, g.v) == (h.u, h.v)  # the same peaks
            assert g.angle == pytest.approx(h.angle, abs=1e-4) and g.width_px == pytest.approx(h.width_px, abs=1e-3)
            assert g.quality == pytest.approx(h.quality, abs=1e-5)


# ------------------------------------------------------------------ Weng et al.'s cascade (cascaded-angle)

BAR_SIDE = 64


def _bar_scene(angle: float):
    """(rgb, depth) of a bar through the centre of a BAR_SIDE-px top view along ``angle``."""
    s = BAR_SIDE
    depth = np.full((s, s), 0.7, np.float32)
    mask = GraspRectangle(s / 2, s / 2, angle, 44, 12).mask((s, s))
    depth[mask] = 0.62
    return np.where(mask[..., None], 200, 60).astype(np.uint8).repeat(3, axis=2), depth


@pytest.fixture(scope="module")
def bars(tmp_path_factory):
    """A dataset of 20 bars at random angles, each labelled with three grasps across it."""
    root = tmp_path_factory.mktemp("bars")
    rng = np.random.default_rng(0)
    names = [f"bar{i}" for i in range(20)]
    with DatasetWriter(root / "bars", DatasetMeta(name="bars", split={"train": names, "val": [], "test": []})) as w:
        for i, name in enumerate(names):
            a = float(rng.uniform(-math.pi / 2, math.pi / 2))
            rgb, depth = _bar_scene(a)
            c = BAR_SIDE / 2
            labels = [[c + t * math.cos(a), c + t * math.sin(a), a + math.pi / 2, 24, 8, 1] for t in (-10, 0, 10)]
            w.add_scene(rgb, depth, np.full((3, 3), np.nan), None, labels, [name], seed=i, split="train")
    return root / "bars"


@pytest.fixture(scope="module")
def cascade(bars):
    """A detector and an Angle-Net trained on the bars, as weights files."""
    root = bars.parent
    kw = dict(batch_size=4, progress=False, input_size=BAR_SIDE, val_split=None)
    train("cascade-detector", bars, root / "det.ckpt", epochs=20, lr=3e-3, **kw)
    train("angle-net", bars, root / "an.ckpt", epochs=15, lr=5e-4, **kw)
    export_weights(root / "det.ckpt", root / "det.pt", pick="last")
    export_weights(root / "an.ckpt", root / "an.pt", pick="last")
    return root / "det.pt", root / "an.pt"


def _axis_error_deg(a: float, b: float) -> float:
    return math.degrees(abs((a - b + math.pi / 2) % math.pi - math.pi / 2))


def test_the_cascade_refines_the_coarse_class_angle(cascade):
    det, an = cascade
    fine = load_policy(f"cascaded-angle:detector={det},angle_net={an}")
    coarse = load_policy(f"cascaded-angle:detector={det},angle_net={an},refine=false")
    errors = {"fine": [], "coarse": []}
    for a in np.radians([12.0, 33.0, -58.0, 77.0]):
        rgb, depth = _bar_scene(float(a))
        obs = replace_obs(_observation(depth), rgb)
        gf, gc = fine.predict(obs), coarse.predict(obs)
        assert len(gf) == len(gc) >= 1
        for f, c in zip(gf, gc):
            assert (f.u, f.v, f.width_px, f.quality) == (c.u, c.v, c.width_px, c.quality)  # the detector's
            assert abs(c.angle / (math.pi / 4) - round(c.angle / (math.pi / 4))) < 1e-9  # a coarse class
            assert _axis_error_deg(f.angle, c.angle) <= 45 + 1e-6  # refine_angle's bound
        assert abs(gf[0].u - BAR_SIDE / 2) < 8 and abs(gf[0].v - BAR_SIDE / 2) < 8
        errors["fine"].append(_axis_error_deg(gf[0].angle, a + math.pi / 2))
        errors["coarse"].append(_axis_error_deg(gc[0].angle, a + math.pi / 2))
    # Angle-Net corrects the coarse class where the class is within its 45 deg (the coarse angle
    # stands where it is not: refine_angle's fallback)
    assert np.mean(errors["fine"]) < np.mean(errors["coarse"]) and np.median(errors["fine"]) < 5, errors
    # one pass over a batch gives what one image at a time does (the server batches it)
    bars = [replace_obs(_observation(_bar_scene(float(a))[1]), _bar_scene(float(a))[0]) for a in (0.3, -1.1, 1.4)]
    for together, alone in zip(fine.predict_batch(bars), [fine.predict(o) for o in bars]):
        assert [(g.u, g.v) for g in together] == [(g.u, g.v) for g in alone]
        assert np.allclose([g.angle for g in together], [g.angle for g in alone], atol=1e-5)
    assert coarse.angle_net is None  # the coarse stage alone loads no Angle-Net


def test_cascade_options_and_their_errors(cascade, overfit, capsys):
    det, an = cascade
    with pytest.raises(PolicyLoadError, match="refine must be true or false"):
        load_policy(f"cascaded-angle:detector={det},angle_net={an},refine=2")
    with pytest.raises(PolicyLoadError, match="holds 'angle-net' weights; this policy runs cascade-detector"):
        load_policy(f"cascaded-angle:detector={an},angle_net={an}")
    with pytest.raises(PolicyLoadError, match="holds 'ggcnn' weights; this policy runs angle-net"):
        load_policy(f"cascaded-angle:detector={det},angle_net={overfit[0]}")
    with pytest.raises(PolicyLoadError, match="num_grasps must be an integer >= 1"):
        load_policy(f"cascaded-angle:detector={det},angle_net={an},num_grasps=0")
    assert main(["evaluate-offline", "--policy", f"cascaded-angle:detector={det},num_grasps=2", "--data",
                 str(det.parent / "bars")]) == 2
    assert "takes the options detector, angle_net and refine (true or false), not num_grasps" in capsys.readouterr().err


def test_the_shipped_cascade_loads_and_says_where_it_came_from():
    p = load_policy("cascaded-angle")
    assert p.weights_path == TRAINED_DIR / "cascade-detector.pt" and p.angle_path == TRAINED_DIR / "angle-net.pt"
    det, an = load_weights(p.weights_path), load_weights(p.angle_path)
    # the detector's last epoch ships (its validation has no clutter), Angle-Net's best-validation one
    assert (det["net"], det["pick"], an["net"], an["pick"]) == ("cascade-detector", "last", "angle-net", "best")
    for w in (det, an):
        # named as the suite was when the dataset was made (seed000-single before the rename)
        assert w["trained"]["dataset"]["name"].startswith(("ur5-wrist-single", "seed000-single"))
        assert w["trained"]["git"]["commit"]
        assert w["val"] is not None and w["input_spec"]["size"] == 300
    assert an["val"]["angle_error_deg"] < an["val"]["reference_error_deg"]  # it refines, on held-out objects


def test_evaluate_offline_scores_the_cascade_with_its_refined_or_coarse_angles(cascade, capsys):
    det, an = cascade
    data = det.parent / "bars"
    res = {}
    for refine in ("true", "false"):
        assert main(["evaluate-offline", "--policy", f"cascaded-angle:detector={det},angle_net={an},refine={refine}",
                     "--data", str(data), "--split", "train", "--json"]) == 0
        res[refine] = json.loads(capsys.readouterr().out)
    assert res["true"]["angles"] == "cascade, refined" and res["false"]["angles"] == "cascade, coarse"
    assert res["true"]["net"] == "cascade-detector" and res["true"]["images"] == res["false"]["images"] == 20
    # at the sweep's strictest angle (10 deg, IoU 0.20) the refined angles match more labels than
    # the coarse classes, which are up to 22.5 deg off when right
    sweeps = {k: r["sweep"] for k, r in res.items()}
    assert sweeps["true"]["angle_thresholds_deg"][0] == 10 and sweeps["true"]["iou_thresholds"][0] == 0.2
    assert sweeps["true"]["accuracy"][0][0] > sweeps["false"]["accuracy"][0][0], sweeps


# ------------------------------------------------------------------ the RGB-D fusion paper's system (rgbd-fusion)


@pytest.fixture(scope="module")
def fusion(bars):
    """rgbd-fusion trained on the bars (detector and grasp maps), as a weights file; on one torch
    thread, so that the weights do not depend on the machine's thread count."""
    root = bars.parent
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        train("rgbd-fusion", bars, root / "fusion.ckpt", epochs=25, lr=3e-3, batch_size=4, progress=False,
              input_size=BAR_SIDE, val_split=None)
    finally:
        torch.set_num_threads(before)
    export_weights(root / "fusion.ckpt", root / "fusion.pt", pick="last")
    return root / "fusion.pt"


def test_fusion_detects_the_bar_and_grasps_across_it_inside_its_box(fusion):
    from graspbench.learning.net_frame import image_to_net
    from graspbench.learning.object_boxes import decode_boxes

    # 25 short epochs leave the tiny detector's heat peaks at 0.1-0.4 (the background's near 0): a
    # threshold below the default 0.3
    policy = load_policy(f"rgbd-fusion:weights={fusion},refine=false,detect_threshold=0.05")
    errors = []
    for a in np.radians([12.0, 33.0, -58.0, 77.0]):
        rgb, depth = _bar_scene(float(a))
        obs = replace_obs(_observation(depth), rgb)
        maps = policy.net.predict_all(torch.from_numpy(image_to_net(depth, rgb, "rgbd", BAR_SIDE)[None]))
        heat = maps["heat"][0, 0]
        assert heat.max() > 0.05 and heat.max() > 10 * np.median(heat), heat.max()  # one hot spot
        boxes = decode_boxes(heat, maps["box"][0], threshold=0.05)
        b = boxes[0]  # the bar's box: centred on it, about its extent (44 x 12 px turned by a)
        assert abs(b.centre[0] - BAR_SIDE / 2) < 4 and abs(b.centre[1] - BAR_SIDE / 2) < 4, b
        extent = (44 * abs(math.cos(a)) + 12 * abs(math.sin(a)), 44 * abs(math.sin(a)) + 12 * abs(math.cos(a)))
        ratios = ((b.x1 - b.x0) / extent[0], (b.y1 - b.y0) / extent[1])
        # sizes learnt across zooms of 1-2x in 25 short epochs: roughly, the long side the bar's
        assert all(0.5 < r < 2 for r in ratios) and ((b.x1 - b.x0) > (b.y1 - b.y0)) == (extent[0] > extent[1]), (b, extent)
        grasps = policy.predict(obs)
        assert 1 <= len(grasps) <= 3 and all(isinstance(g, ImageGrasp) for g in grasps)
        assert b.contains(grasps[0].u, grasps[0].v)  # the best grasp in the detected region comes first
        errors.append(_axis_error_deg(grasps[0].angle, a + math.pi / 2))
    assert np.median(errors) < 15, errors  # its angle heads learnt the angle (the loss on the grasp region)
    bars_obs = [replace_obs(_observation(_bar_scene(float(a))[1]), _bar_scene(float(a))[0]) for a in (0.3, -1.1)]
    for together, alone in zip(policy.predict_batch(bars_obs), [policy.predict(o) for o in bars_obs]):
        assert [(g.u, g.v) for g in together] == [(g.u, g.v) for g in alone]


def test_fusion_finds_its_peaks_at_the_size_it_runs_at(fusion, monkeypatch):
    seen = _scale_spy(monkeypatch)
    rgb, depth = _bar_scene(0.4)
    assert load_policy(f"rgbd-fusion:weights={fusion},refine=false").predict(replace_obs(_observation(depth), rgb))
    assert seen == [pytest.approx(BAR_SIDE / 224)]


def test_fusion_refines_its_grasps_onto_the_surface_normal(fusion):
    from graspbench.policies.api import PoseGrasp
    from graspbench.trial.surface_normal import MIN_TILT_RAD, surface_normal, tilt_angle
    from graspbench.trial.targets import to_world
    from tests import synthetic as syn

    obs = syn.make_observation((syn.Box(0.5, 0.0, 0.30, 0.08, 0.08, yaw=0.3),))  # the bars' size in the 64 px frame
    top = obs.depth < 0.5
    u = np.arange(obs.width)[None, :].repeat(obs.height, 0)
    depth = np.where(top, obs.depth + 5e-4 * (u - 150), obs.depth).astype(np.float32)  # a top 20 deg from flat
    obs = replace_obs(replace(obs, depth=depth), np.where(top[..., None], 200, 60).astype(np.uint8).repeat(3, axis=2))
    plain = load_policy(f"rgbd-fusion:weights={fusion},refine=false").predict(obs)
    refined = load_policy(f"rgbd-fusion:weights={fusion},max_tilt_deg=15").predict(obs)
    assert len(plain) == len(refined) >= 1
    for g, r in zip(plain, refined):
        target = to_world(g, obs)
        n = surface_normal(obs, g.u, g.v)
        if n is None or math.acos(min(n[2], 1.0)) < MIN_TILT_RAD:  # no normal, or the flat table: as predicted
            assert r == g
            continue
        assert math.degrees(math.acos(n[2])) > 15  # the wedge's top, steeper than the cap
        assert isinstance(r, PoseGrasp) and r.quality == g.quality
        assert tilt_angle(r.T_world_tcp[:3, :3]) == pytest.approx(math.radians(15))  # turned, up to the cap
        assert r.T_world_tcp[:3, 2] @ n < 0  # towards the surface, not away
        refined_target = to_world(r, obs)
        assert refined_target.width_m == pytest.approx(target.width_m)  # the margin is not added twice
    assert any(isinstance(r, PoseGrasp) for r in refined)
    with pytest.raises(PolicyLoadError, match="refine must be true or false"):
        load_policy(f"rgbd-fusion:weights={fusion},refine=1")
    with pytest.raises(PolicyLoadError, match=r"max_tilt_deg must be a number in \[0, 90\]"):
        load_policy(f"rgbd-fusion:weights={fusion},max_tilt_deg=120")
    with pytest.raises(PolicyLoadError, match=r"detect_threshold must be a number in \(0, 1\)"):
        load_policy(f"rgbd-fusion:weights={fusion},detect_threshold=1")


@pytest.mark.parametrize("name", ["ggcnn", "ggcnn2", "grconvnet"])
def test_bfloat16_runs_the_net_in_bfloat16_and_keeps_its_maps_and_grasps(name):
    from graspbench.running.runner import trial_seed
    from graspbench.trial.run import first_observation
    from graspbench.world.suite import load_suite

    suite = load_suite("ur5-wrist-single")
    obs = [first_observation(suite.scene, trial_seed(0, i))[1] for i in range(3)]
    plain, bf16 = load_policy(name), load_policy(f"{name}:bfloat16=true")
    assert next(plain.net.parameters()).dtype == torch.float32
    assert next(bf16.net.parameters()).dtype == torch.bfloat16
    a = plain.net.predict_maps(plain.net_input(obs))
    b = bf16.net.predict_maps(bf16.net_input(obs))
    assert b.dtype == np.float32 and not np.array_equal(a, b)  # it ran in bfloat16, and hands back float32
    span = a.max(axis=(0, 2, 3)) - a.min(axis=(0, 2, 3))
    assert np.all(np.abs(a - b).max(axis=(0, 2, 3)) < 0.02 * span)  # measured: under 1% of each map's range
    for ga, gb in zip(plain.predict_batch(obs), bf16.predict_batch(obs)):
        assert ga and gb and abs(ga[0].u - gb[0].u) <= 3 and abs(ga[0].v - gb[0].v) <= 3
        assert abs(ga[0].width_px - gb[0].width_px) <= 2 and 0 <= gb[0].quality <= 1  # measured: within 2.5 px


def test_the_fusion_policy_passes_bfloat16_on():
    assert next(load_policy("rgbd-fusion:bfloat16=true").net.parameters()).dtype == torch.bfloat16
    assert next(load_policy("rgbd-fusion").net.parameters()).dtype == torch.float32
    with pytest.raises(PolicyLoadError):  # the cascade has two nets and no such option
        load_policy("cascaded-angle:bfloat16=true")


def _grasps(records, policy: str):
    """``policy``'s trials of a run's records: outcome, grasp pose and width, lift (the columns a view
    that changes nothing must leave equal)."""
    cols = ["trial_id", "success", "failure", "grasp_x", "grasp_y", "grasp_z", "grasp_yaw", "grasp_width_m", "lift_m"]
    return records[records["policy"] == policy][cols].reset_index(drop=True)


def test_graspbench_s_ggcnn_sees_the_fixed_kinect_view_through_the_virtual_top_down_camera(tmp_path):
    """The shipped GG-CNN (trained on the wrist camera's top-down view) on the RM65's oblique
    Kinect: re-projected into the training view by default it grasps; given the camera's own
    image it does not. On the wrist camera nothing is re-projected: the records equal view=camera's."""
    from graspbench.running.runner import run
    from graspbench.running.store import load

    out = run("rm65-kinect-single", ["ggcnn", "ggcnn:view=camera"], 12, seed=5, workers=2, out=tmp_path / "k",
              progress=False)
    df = load(out)
    rates = df.groupby("policy")["success"].mean()
    assert rates["ggcnn"] >= 0.6 and rates["ggcnn[view=camera]"] <= 0.1, rates
    wrist = load(run("ur5-wrist-single", ["ggcnn", "ggcnn:view=camera"], 4, seed=5, workers=1, out=tmp_path / "w",
                     progress=False))
    a, b = _grasps(wrist, "ggcnn"), _grasps(wrist, "ggcnn[view=camera]")
    assert a.equals(b)


def test_the_cascade_and_the_fusion_system_see_the_fixed_kinect_view_through_the_virtual_top_down_camera(tmp_path):
    """The two systems with stages after the network (Angle-Net's patches, the fusion system's
    surface-normal refinement) work in the view the network saw: on the RM65's Kinect they grasp
    where the camera's own image gives them almost nothing; on the wrist camera the records are
    view=camera's."""
    from graspbench.running.runner import run
    from graspbench.running.store import load

    assert load_policy("cascaded-angle").view == load_policy("rgbd-fusion").view == "topdown"
    assert load_policy("cascaded-angle:view=camera").view == "camera"
    names = ["cascaded-angle", "cascaded-angle:view=camera", "rgbd-fusion", "rgbd-fusion:view=camera"]
    rates = load(run("rm65-kinect-single", names, 10, seed=5, workers=2, out=tmp_path / "k",
                     progress=False)).groupby("policy")["success"].mean()
    assert rates["cascaded-angle"] >= 0.6 and rates["rgbd-fusion"] >= 0.4, rates
    assert rates["cascaded-angle[view=camera]"] <= 0.2 and rates["rgbd-fusion[view=camera]"] <= 0.2, rates
    wrist = load(run("ur5-wrist-single", names, 3, seed=5, workers=1, out=tmp_path / "w", progress=False))
    for name in ("cascaded-angle", "rgbd-fusion"):
        a, b = _grasps(wrist, name), _grasps(wrist, f"{name}[view=camera]")
        assert len(a) == 3 and a.equals(b), name


def test_a_weights_file_names_its_view_and_one_that_names_none_runs_the_camera_image(overfit, tmp_path):
    path, _ = overfit
    assert load_policy(f"ggcnn:weights={path}").view == "camera"  # not graspbench's shipped file
    marked = tmp_path / "topdown.pt"
    export_weights(path.parent / "one.ckpt", marked, pick="last", view="topdown")
    assert load_weights(marked)["view"] == "topdown"
    assert load_policy(f"ggcnn:weights={marked}").view == "topdown"
    assert load_policy(f"ggcnn:weights={marked},view=camera").view == "camera"
    with pytest.raises(PolicyLoadError, match="unknown view 'side'"):
        load_policy(f"ggcnn:weights={path},view=side")
