"""The learned grasp-map policies (ggcnn, ggcnn2, grconvnet): options, the network frame end to end,
the shipped weights, and a run through ``graspbench run`` (needs torch)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.cli import main  # noqa: E402
from graspbench.dataset import DatasetMeta, DatasetWriter  # noqa: E402
from graspbench.nets import net_info  # noqa: E402
from graspbench.observation import Observation  # noqa: E402
from graspbench.policies.learned import GraspNetPolicy  # noqa: E402
from graspbench.policies.registry import PolicyLoadError, load_policy  # noqa: E402
from graspbench.rectangles import GraspRectangle  # noqa: E402
from graspbench.training import train  # noqa: E402
from graspbench.weights import TRAINED_DIR, export_weights, load_weights  # noqa: E402

H, W = 72, 96  # wider than high: the policy sees the centred 72 x 72 square, x0 = 12
U, V, A, OPENING = 49.3, 34.6, 0.6, 20.0  # the one label, in the image's pixels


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
                        ("device=tpu", "device must be 'cpu', 'cuda' or 'cuda:N'")):
        with pytest.raises(PolicyLoadError, match=match):
            load_policy(f"ggcnn:weights={weights},{opts}")
    if not torch.cuda.is_available():
        with pytest.raises(PolicyLoadError, match="torch sees no CUDA device"):
            load_policy(f"ggcnn:weights={weights},device=cuda")
    with pytest.raises(PolicyLoadError, match="holds 'ggcnn' weights; this policy runs grconvnet16, grconvnet"):
        load_policy(f"grconvnet:weights={weights}")
    with pytest.raises(PolicyLoadError, match="no weights at"):
        load_policy(f"ggcnn2:weights={tmp_path / 'none.pt'}")


@pytest.mark.parametrize("policy,net", [("ggcnn", "ggcnn"), ("ggcnn2", "ggcnn2"), ("grconvnet", "grconvnet16"),
                                        ("grasp-dsc", "grasp-dsc")])
def test_the_shipped_weights_load_and_say_where_they_came_from(policy, net):
    p = load_policy(policy)
    assert isinstance(p, GraspNetPolicy) and p.weights_path.parent == TRAINED_DIR
    w = load_weights(p.weights_path)
    # GG-CNN2 and Grasp-DSC ship the last epoch of a fine-tune (with clutter data) of their best
    # single-object epoch
    fine_tuned = policy in ("ggcnn2", "grasp-dsc")
    assert w["net"] == net and w["pick"] == ("last" if fine_tuned else "best") and w["val"]["images"] > 0
    init = w["trained"]["config"].get("init")
    assert (init is not None and init["net"] == net) if fine_tuned else init is None
    assert sum(v.numel() for v in w["state_dict"].values() if v.is_floating_point()) >= net_info(net).parameters
    t = w["trained"]
    assert t["dataset"]["name"].startswith("seed000-single") and len(t["dataset"]["hash"]) == 64
    assert t["epochs"] >= w["epoch"] >= 1 and t["git"]["commit"]
    assert p.size == net_info(net).input_size
    assert p.inputs == ({"rgb", "depth"} if net_info(net).channels == "rgbd" else {"depth"})


def test_shipped_weights_are_small():
    files = sorted(TRAINED_DIR.glob("*.pt"))
    assert [f.name for f in files] == ["ggcnn.pt", "ggcnn2.pt", "grasp-dsc.pt", "grconvnet16.pt"]
    assert sum(f.stat().st_size for f in files) < 15e6


def test_a_learned_policy_runs_through_graspbench_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--suite", "seed000-single", "--policy", "ggcnn", "--policy", "grconvnet:num_grasps=2",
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


def test_graspbench_policies_lists_the_nets(capsys):
    assert main(["policies"]) == 0
    out = capsys.readouterr().out
    for name in ("ggcnn ", "ggcnn2 ", "grconvnet ", "grasp-dsc "):
        line = next(ln for ln in out.splitlines() if ln.startswith(name))
        assert "weights, device, num_grasps" in line


@pytest.mark.parametrize("name", ["ggcnn2", "grconvnet"])
def test_predict_batch_equals_predict_one_by_one(name):
    from dataclasses import replace

    from graspbench.policies.api import batches
    from graspbench.runner import trial_seed
    from graspbench.suite import load_suite
    from graspbench.trial import first_observation

    suite = load_suite("seed000-single")
    obs = [first_observation(suite.scene, trial_seed(0, i))[1] for i in range(3)]
    obs.append(replace(obs[0], rgb=obs[0].rgb[10:-10, 20:], depth=obs[0].depth[10:-10, 20:]))  # another size
    policy = load_policy(name)
    assert batches(policy) and not batches(load_policy("centroid-pca"))
    together = policy.predict_batch(obs)
    from graspbench.grasp_maps import maps_to_grasps
    from graspbench.net_frame import grasp_to_image, image_to_net

    alone = []  # each image through the network and the reference post-processing on its own
    for o in obs:
        x = image_to_net(o.depth, o.rgb, policy.net.spec.channels, policy.size)
        m = policy.net.predict_maps(x)[0]
        alone.append([grasp_to_image(g, o.depth.shape, policy.size)
                      for g in maps_to_grasps(*m, num_grasps=policy.num_grasps)])
    assert len(together) == len(obs) and policy.predict_batch([]) == []
    for a, b in zip(together, alone):
        assert len(a) == len(b) >= 1
        for g, h in zip(a, b):
            assert (g.u, g.v) == (h.u, h.v)  # the same peaks
            assert g.angle == pytest.approx(h.angle, abs=1e-4) and g.width_px == pytest.approx(h.width_px, abs=1e-3)
            assert g.quality == pytest.approx(h.quality, abs=1e-5)
