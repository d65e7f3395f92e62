"""Weng et al.'s Angle-Net: its layout, its input check, and training on patches through ``train``."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.learning.dataset import DatasetMeta, DatasetWriter  # noqa: E402
from graspbench.learning.nets import NetInputError, build_net, time_inference  # noqa: E402
from graspbench.learning.rectangles import GraspRectangle  # noqa: E402
from graspbench.learning.training import load_checkpoint, train  # noqa: E402
from graspbench.learning.weights import export_weights, load_weights, net_from_weights  # noqa: E402


def test_the_layout_of_the_paper():
    net = build_net("angle-net")
    convs = [m for m in net.features if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [16, 32, 64, 128]
    assert (net.fc1.out_features, net.fc2.out_features) == (4096, 1)
    assert net.parameter_count() == 2_202_929
    assert net.spec.size == 300 and (net.patch, net.window) == (32, 64)
    out = net(torch.zeros(5, 4, 32, 32))
    assert out.shape == (5,)
    with pytest.raises(NetInputError, match="expected B x 4 x 32 x 32 patches"):
        net(torch.zeros(1, 4, 300, 300))
    with pytest.raises(ValueError, match="multiple of 16"):
        build_net("angle-net", patch=40)
    assert time_inference("angle-net", repeats=2, warmup=1) > 0


@pytest.fixture(scope="module")
def bars(tmp_path_factory):
    """24 top views of a bar at a random angle, each labelled with three grasps across it
    (20 train scenes, 4 val scenes of other objects)."""
    root = tmp_path_factory.mktemp("bars") / "bars"
    s, rng = 64, np.random.default_rng(0)
    names = [f"bar{i}" for i in range(24)]
    with DatasetWriter(root, DatasetMeta(name="bars", split={"train": names[:20], "val": names[20:], "test": []})) as w:
        for i, name in enumerate(names):
            a = float(rng.uniform(-math.pi / 2, math.pi / 2))
            depth = np.full((s, s), 0.7, np.float32)
            mask = GraspRectangle(s / 2, s / 2, a, 44, 12).mask((s, s))
            depth[mask] = 0.62
            rgb = np.where(mask[..., None], 200, 60).astype(np.uint8).repeat(3, axis=2)
            labels = [[s / 2 + t * math.cos(a), s / 2 + t * math.sin(a), a + math.pi / 2, 24, 8, 1] for t in (-10, 0, 10)]
            w.add_scene(rgb, depth, np.full((3, 3), np.nan), None, labels, [name], seed=i,
                        split="train" if i < 20 else "val")
    return root


def test_training_on_patches_learns_the_residual_angle(bars, tmp_path):
    out = tmp_path / "an.ckpt"
    r = train("angle-net", bars, out, epochs=15, batch_size=4, lr=5e-4, progress=False, input_size=64)
    first, last = r["history"][0], r["history"][-1]
    assert last["loss"] < 0.5 * first["loss"]
    val = last["val"]
    assert val["patches"] == 12 and val["reference_error_deg"] > 10  # 4 val scenes x 3 labels
    assert val["angle_error_deg"] < 0.5 * val["reference_error_deg"], val
    ck = load_checkpoint(out)
    assert ck["net"] == "angle-net" and ck["input_spec"]["size"] == 64 and ck["best"]["val"]["accuracy"] is not None
    export_weights(out, tmp_path / "an.pt")
    net = net_from_weights(load_weights(tmp_path / "an.pt"))
    assert net.spec.size == 64 and not net.training


def test_a_resumed_patch_run_is_the_uninterrupted_one(bars, tmp_path):
    kw = dict(batch_size=4, progress=False, input_size=64, max_steps=2)
    train("angle-net", bars, tmp_path / "a.ckpt", epochs=3, **kw)
    train("angle-net", bars, tmp_path / "b.ckpt", epochs=1, **kw)
    train("angle-net", bars, tmp_path / "b.ckpt", epochs=3, resume=True, **kw)
    a, b = load_checkpoint(tmp_path / "a.ckpt"), load_checkpoint(tmp_path / "b.ckpt")
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
