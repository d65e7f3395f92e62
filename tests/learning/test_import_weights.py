"""graspbench import-weights: the authors' published files read by the restricted unpickler,
renamed onto graspbench's networks, their conventions recorded, and nothing else loaded."""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
import types
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.cli import main  # noqa: E402
from graspbench.learning.import_weights import (ImportWeightsError, import_weights, read_published,  # noqa: E402
                                                state_dict_of)
from graspbench.learning.nets import build_net  # noqa: E402
from graspbench.learning.weights import TRAINED_DIR, load_weights  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
PUBLISHED = REPO.parent / "shared" / "published-weights"
needs_published = pytest.mark.skipif(not PUBLISHED.is_dir(), reason=f"the published weights are not at {PUBLISHED}")

FILES = [("ggcnn", "ggcnn_epoch_23_cornell_statedict.pt", "ggcnn", 62_420, 300, 150.0, "ggcnn-cornell.pt"),
         ("ggcnn2", "ggcnn2_epoch_50_cornell_statedict.pt", "ggcnn2", 66_676, 300, 150.0, "ggcnn2-cornell.pt"),
         ("grconvnet", "grconvnet3_cornell_rgbd_ch16_epoch_30_iou_0.97", "grconvnet16", 479_156, 224, 112.0,
          "grconvnet-cornell.pt")]


@needs_published
@pytest.mark.parametrize("net,file,ours,params,size,width_scale,shipped", FILES)
def test_each_published_file_imports_with_its_conventions(net, file, ours, params, size, width_scale, shipped, tmp_path):
    src = PUBLISHED / file
    out = tmp_path / "w.pt"
    meta = import_weights(src, net, out)
    w = load_weights(out)
    assert w["net"] == ours and meta["provenance"]["parameters"] == params
    assert w["input_spec"]["size"] == size and w["frame"] == {"kind": "native"}
    assert w["maps"] == {"angle": "ccw", "width_scale_px": width_scale}
    assert w["provenance"]["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    model = build_net(ours, size=size)
    model.load_state_dict(w["state_dict"])  # every tensor in place, of the right shape
    assert sum(p.numel() for p in model.parameters()) == params
    # the committed file is this command's output, byte for byte (make published-weights)
    assert out.read_bytes() == (TRAINED_DIR / "published" / shipped).read_bytes()


@needs_published
def test_the_tensors_are_the_authors_own():
    """A plain state dict: what torch's own (weights-only) loader reads, tensor for tensor."""
    src = PUBLISHED / "ggcnn2_epoch_50_cornell_statedict.pt"
    theirs = torch.load(src, map_location="cpu", weights_only=True)
    ours = {k: r.tensor(torch) for k, r in state_dict_of(read_published(src), str(src)).items()}
    assert set(ours) == set(theirs) and all(torch.equal(ours[k], theirs[k]) for k in theirs)


@needs_published
def test_gr_convnet_s_residual_blocks_are_renamed_in_order():
    src = PUBLISHED / "grconvnet3_cornell_rgbd_ch16_epoch_30_iou_0.97"
    refs = state_dict_of(read_published(src), str(src))
    w = load_weights(TRAINED_DIR / "published" / "grconvnet-cornell.pt")
    for i in range(1, 6):
        assert torch.equal(w["state_dict"][f"res.{i - 1}.conv1.weight"], refs[f"res{i}.conv1.weight"].tensor(torch))


def _fake_module(name: str, cls_name: str):
    """A module ``name`` holding a plain torch module class ``cls_name`` (so pickle names it as the
    authors' code does)."""
    mod = types.ModuleType(name)
    cls = type(cls_name, (torch.nn.Module,), {"__module__": name})
    setattr(mod, cls_name, cls)
    return mod, cls


@pytest.mark.filterwarnings("ignore:Couldn't retrieve source code")  # torch saving a class it has no source of
@pytest.mark.parametrize("zip_format", [False, True])
def test_a_whole_model_pickle_in_either_torch_format(zip_format, tmp_path, monkeypatch):
    """GG-CNN's authors also publish whole-model pickles (class models.ggcnn.GGCNN): read without
    that class, legacy and zip alike."""
    monkeypatch.setitem(sys.modules, "models", types.ModuleType("models"))
    mod, cls = _fake_module("models.ggcnn", "GGCNN")
    monkeypatch.setitem(sys.modules, "models.ggcnn", mod)
    model = cls()
    for name, layer in build_net("ggcnn").named_children():  # the authors' layers, by their names
        setattr(model, name, layer)
    src = tmp_path / "whole.pt"
    torch.save(model, src, _use_new_zipfile_serialization=zip_format)
    monkeypatch.delitem(sys.modules, "models.ggcnn")  # the importer must not need the class
    out = tmp_path / "w.pt"
    import_weights(src, "ggcnn", out)
    w = load_weights(out)
    for k, v in model.state_dict().items():
        assert torch.equal(w["state_dict"][k], v), k


class _Boom:
    """An object whose unpickling would call os.makedirs(marker)."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        return (os.makedirs, (self.marker,))


def test_a_pickle_that_would_run_code_is_refused_in_one_line_and_runs_nothing(tmp_path, capsys):
    marker = tmp_path / "ran"
    src = tmp_path / "evil.pt"
    torch.save({"conv1.weight": torch.zeros(1), "x": _Boom(str(marker))}, src, _use_new_zipfile_serialization=False)
    with pytest.raises(ImportWeightsError, match=r"names os\.makedirs, which graspbench does not load"):
        read_published(src)
    assert main(["import-weights", str(src), "--net", "ggcnn", "--out", str(tmp_path / "w.pt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "which graspbench does not load" in err[0]
    assert not marker.exists() and not (tmp_path / "w.pt").exists()
    (tmp_path / "raw.pkl").write_bytes(pickle.dumps(_Boom(str(marker)), protocol=2))  # not even a torch file
    with pytest.raises(ImportWeightsError, match="names os.makedirs"):
        read_published(tmp_path / "raw.pkl")
    assert not marker.exists()


def test_another_network_s_weights_are_refused_naming_what_differs(tmp_path):
    src = tmp_path / "ggcnn2.pt"
    torch.save(build_net("ggcnn2").state_dict(), src, _use_new_zipfile_serialization=False)
    with pytest.raises(ImportWeightsError, match="not ggcnn's tensors"):
        import_weights(src, "ggcnn", tmp_path / "w.pt")
    with pytest.raises(ImportWeightsError, match="--net must be one of ggcnn, ggcnn2, grconvnet"):
        import_weights(src, "tf-grasp", tmp_path / "w.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(ImportWeightsError, match="not a readable torch file|not a torch file"):
        import_weights(tmp_path / "junk.pt", "ggcnn", tmp_path / "w.pt")


def test_an_imported_policy_runs_in_its_frame_with_no_options():
    """ggcnn-cornell (its weights declare the native frame) on a Kinect-sized image: the input is
    the centred 300 px crop, and its grasps come back in the image's pixels, inside that crop."""
    from graspbench.policies.registry import load_policy

    pytest.importorskip("cv2")
    p = load_policy("ggcnn-cornell")
    assert p.frame.kind == "native" and p.maps.angle == "ccw" and p.size == 300
    h, w = 576, 640
    vv, uu = np.mgrid[0:h, 0:w]
    depth = (0.9 - 0.05 * ((np.abs(uu - 330) < 30) & (np.abs(vv - 300) < 12))).astype(np.float32)
    obs = types.SimpleNamespace(depth=depth, rgb=np.zeros((h, w, 3), np.uint8))
    x = p.net_input([obs])
    assert tuple(x.shape) == (1, 1, 300, 300)
    grasps = p.predict_batch([obs])[0]
    assert grasps and all(170 <= g.u < 470 and 138 <= g.v < 438 for g in grasps)


@needs_published
def test_the_licence_goes_beside_the_weights_or_the_import_refuses(tmp_path):
    src, lic = PUBLISHED / "ggcnn_epoch_23_cornell_statedict.pt", PUBLISHED / "LICENSE-ggcnn.txt"
    import_weights(src, "ggcnn", tmp_path / "w.pt", licence=lic)
    assert (tmp_path / "LICENSE-ggcnn.txt").read_bytes() == lic.read_bytes()
    assert (tmp_path / "LICENSE-ggcnn.txt").read_bytes() == (TRAINED_DIR / "published" / "LICENSE-ggcnn.txt").read_bytes()
    with pytest.raises(ImportWeightsError, match="--licence .*: no such file"):
        import_weights(src, "ggcnn", tmp_path / "x" / "w.pt", licence=tmp_path / "none.txt")
    assert not (tmp_path / "x" / "w.pt").exists()


@pytest.mark.filterwarnings("ignore:Couldn't retrieve source code")
def test_a_crafted_model_is_refused_in_one_line(tmp_path, monkeypatch):
    """Well-formed pickles of odd models: a parameter that is not a tensor, a module that holds
    itself, a tensor reaching past its storage."""
    monkeypatch.setitem(sys.modules, "models", types.ModuleType("models"))
    mod, cls = _fake_module("models.ggcnn", "GGCNN")
    monkeypatch.setitem(sys.modules, "models.ggcnn", mod)
    odd = cls()
    odd._parameters["conv1.weight"] = 5  # not a tensor
    torch.save(odd, tmp_path / "odd.pt", _use_new_zipfile_serialization=False)
    loop = cls()
    loop._modules["me"] = loop
    torch.save(loop, tmp_path / "loop.pt", _use_new_zipfile_serialization=False)
    past = torch.zeros(4).as_strided((4,), (1,))
    torch.save({"w": past}, tmp_path / "past.pt", _use_new_zipfile_serialization=False)
    for name, needle in (("odd.pt", "is a int, not a tensor"), ("loop.pt", "contains itself")):
        with pytest.raises(ImportWeightsError, match=needle):
            import_weights(tmp_path / name, "ggcnn", tmp_path / "w.pt")
    refs = state_dict_of(read_published(tmp_path / "past.pt"), "past.pt")
    refs["w"].size = (400,)  # as a crafted file would declare it
    with pytest.raises(ImportWeightsError, match="reaches past its storage"):
        refs["w"].tensor(torch)


def test_a_file_of_the_wrong_shape_for_its_name_says_so(tmp_path):
    torch.save([1, 2, 3], tmp_path / "list.pt", _use_new_zipfile_serialization=False)
    with pytest.raises(ImportWeightsError, match="holds a list, neither a state dict nor a model"):
        import_weights(tmp_path / "list.pt", "ggcnn", tmp_path / "w.pt")
