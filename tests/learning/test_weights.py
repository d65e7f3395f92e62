"""Weights files: export from a training checkpoint, what they record, loading them (needs torch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.cli import main  # noqa: E402
from graspbench.errors import GraspbenchError  # noqa: E402
from graspbench.learning.dataset import DatasetMeta, DatasetWriter  # noqa: E402
from graspbench.learning.rectangles import GraspRectangle  # noqa: E402
from graspbench.learning.training import load_checkpoint, train  # noqa: E402
from graspbench.learning.weights import WeightsError, export_weights, load_weights, net_from_weights  # noqa: E402

SIZE = 36


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    root = tmp_path_factory.mktemp("w")
    rng = np.random.default_rng(0)
    with DatasetWriter(root / "data", DatasetMeta(name="bars", split={"train": ["a"], "val": ["b"], "test": []})) as w:
        for k in range(6):
            depth = np.full((40, 40), 0.7, np.float32)
            u, v, a = rng.uniform(14, 26), rng.uniform(14, 26), rng.uniform(-1.5, 1.5)
            depth[GraspRectangle(u, v, a + math.pi / 2, 20, 6).mask((40, 40))] = 0.6
            split = "val" if k == 5 else "train"
            w.add_scene(np.zeros((40, 40, 3), np.uint8), depth, np.full((3, 3), np.nan), None,
                        [[u, v, a, 12, 6, 1]], ["b" if split == "val" else "a"], seed=k, split=split)
    out = root / "ggcnn.ckpt"
    train("ggcnn", root / "data", out, epochs=4, batch_size=2, progress=False, input_size=SIZE)
    return out, root / "data"


def test_export_picks_the_best_validation_epoch_or_the_last(ckpt, tmp_path):
    path, _ = ckpt
    ck = load_checkpoint(path)
    accs = [h["val"]["accuracy"] for h in ck["history"]]
    best_epoch = 1 + int(np.argmax(accs))  # the first epoch of the highest accuracy
    assert ck["best"]["epoch"] == best_epoch
    if best_epoch < 4:  # the best epoch's weights are a copy, not the live (last) ones
        assert any(not torch.equal(v, ck["state_dict"][k]) for k, v in ck["best"]["state_dict"].items())
    best = export_weights(path, tmp_path / "best.pt")
    last = export_weights(path, tmp_path / "last.pt", pick="last")
    assert best["epoch"] == best_epoch and last["epoch"] == 4 and best["val"]["accuracy"] == max(accs)
    for name, want in (("best.pt", ck["best"]["state_dict"]), ("last.pt", ck["state_dict"])):
        got = load_weights(tmp_path / name)["state_dict"]
        assert set(got) == set(want) and all(torch.equal(got[k], want[k]) for k in want)


def test_a_weights_file_records_its_provenance_and_no_local_path(ckpt, tmp_path):
    path, data = ckpt
    meta = export_weights(path, tmp_path / "w.pt")
    w = load_weights(tmp_path / "w.pt")
    assert w["net"] == "ggcnn" and w["input_spec"]["size"] == SIZE and w["format"] == "graspbench-weights"
    t = w["trained"]
    assert t["epochs"] == 4 and t["dataset"]["name"] == "bars" and len(t["dataset"]["hash"]) == 64
    assert len(t["history"]) == 4 and "commit" in t["git"] and t["torch"] == torch.__version__
    assert "optimizer" not in w and str(data) not in repr(meta) and str(tmp_path) not in repr(meta)


def test_weights_and_checkpoint_give_the_same_network(ckpt, tmp_path):
    path, _ = ckpt
    export_weights(path, tmp_path / "w.pt", pick="last")
    x = torch.randn(1, 1, SIZE, SIZE)
    a = net_from_weights(load_weights(path))(x)
    b = net_from_weights(load_weights(tmp_path / "w.pt"))(x)
    assert all(torch.equal(p, q) for p, q in zip(a, b))


def test_bad_weights_files_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(WeightsError, match="no weights at"):
        load_weights(tmp_path / "none.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(WeightsError, match="not a readable weights file"):
        load_weights(tmp_path / "junk.pt")
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(WeightsError, match="neither a graspbench weights file nor a training checkpoint"):
        load_weights(tmp_path / "other.pt")
    w = {"format": "graspbench-weights", "format_version": 1, "net": "ggcnn2",
         "input_spec": {"channels": "depth", "size": SIZE}, "state_dict": {"nope": torch.zeros(1)}}
    with pytest.raises(WeightsError, match="do not fit network 'ggcnn2'"):
        net_from_weights(w)
    assert main(["export-weights", "--ckpt", str(tmp_path / "junk.pt"), "--out", str(tmp_path / "x.pt")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_cli_export_weights(ckpt, tmp_path, capsys):
    path, _ = ckpt
    assert main(["export-weights", "--ckpt", str(path), "--out", str(tmp_path / "w.pt"), "--pick", "last"]) == 0
    out = capsys.readouterr().out
    assert "ggcnn, epoch 4 of 4 (last)" in out and (tmp_path / "w.pt").is_file()


def test_half_precision_weights_are_half_the_file_and_load_rounded_into_float32(ckpt, tmp_path, capsys):
    path, _ = ckpt
    full, half = tmp_path / "full.pt", tmp_path / "half.pt"
    assert export_weights(path, full)["dtype"] == "float32"
    assert main(["export-weights", "--ckpt", str(path), "--out", str(half), "--half"]) == 0
    w32, w16 = load_weights(full), load_weights(half)
    assert w16["dtype"] == "float16" and all(v.dtype == torch.float16 for v in w16["state_dict"].values())
    assert half.stat().st_size < 0.75 * full.stat().st_size
    net = net_from_weights(w16)
    for k, p in net.state_dict().items():
        assert p.dtype == torch.float32 and torch.equal(p, w32["state_dict"][k].half().float()), k
    with pytest.raises(WeightsError, match="dtype must be one of 'float32', 'float16', 'int8'"):
        export_weights(path, tmp_path / "x.pt", dtype="bfloat16")


def test_int8_weights_are_a_quarter_of_the_file_and_load_per_channel_scaled(ckpt, tmp_path, capsys):
    path, data = ckpt
    full, small = tmp_path / "full.pt", tmp_path / "int8.pt"
    export_weights(path, full)
    assert main(["export-weights", "--ckpt", str(path), "--out", str(small), "--int8"]) == 0
    raw = torch.load(small, weights_only=True)
    assert raw["format_version"] == 2 and raw["dtype"] == "int8"
    w32, w8 = load_weights(full), load_weights(small)
    for k, v in w32["state_dict"].items():
        q = w8["state_dict"][k]
        assert q.dtype == v.dtype and q.shape == v.shape, k
        if v.dim() >= 2:  # per output channel: off by half a step of that channel at most
            assert raw["state_dict"][k].dtype == torch.int8
            step = v.abs().flatten(1).amax(1) / 127
            err = (q - v).abs().flatten(1).amax(1)
            assert torch.all(err <= step / 2 + 1e-7) and not torch.equal(q, v), k
        else:
            assert torch.equal(q, v), k  # biases and the like stay float32
    net32, net8 = net_from_weights(w32), net_from_weights(w8)
    x = torch.from_numpy(np.random.default_rng(0).normal(0, 0.05, (1, 1, SIZE, SIZE)).astype(np.float32))
    with torch.no_grad():
        for a, b in zip(net32(x), net8(x)):
            assert torch.allclose(a, b, atol=0.02 * float(a.abs().max()) + 1e-4)
    assert small.stat().st_size < 0.5 * full.stat().st_size  # GG-CNN's small tensors keep it above a quarter
    fewer = dict(raw["scales"])
    fewer.popitem()
    torch.save({**raw, "scales": fewer}, tmp_path / "bad.pt")  # an int8 tensor without its scale
    with pytest.raises(WeightsError, match="its int8 tensors and its scales differ"):
        load_weights(tmp_path / "bad.pt")
    torch.save({**raw, "scales": {k: v[:1] for k, v in raw["scales"].items()}}, tmp_path / "bad.pt")
    with pytest.raises(WeightsError, match="does not match its scales"):
        load_weights(tmp_path / "bad.pt")
    torch.save({**raw, "format_version": 1}, tmp_path / "bad.pt")
    with pytest.raises(WeightsError, match="dtype 'int8' in a version 1 file"):
        load_weights(tmp_path / "bad.pt")
    with pytest.raises(GraspbenchError, match="an int8 weights file; start from a float32 or float16 export"):
        train("ggcnn", data, tmp_path / "ft.ckpt", epochs=1, progress=False, input_size=SIZE, init=small)
    assert main(["export-weights", "--ckpt", str(path), "--out", str(tmp_path / "x.pt"), "--int8", "--half"]) == 2
    assert "not allowed with" in capsys.readouterr().err
