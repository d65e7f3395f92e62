"""DCSFC-Grasp: structure as the paper states it, sizes, parameter count, the
spatial feature centre's codebook against its formula, inference optimisations and training."""

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.learning.nets import DCSFCGrasp, NetInputError, build_net, net_info  # noqa: E402
from graspbench.learning.nets.carafe import CARAFE  # noqa: E402
from graspbench.learning.nets.deform_conv import DeformableConv2d  # noqa: E402
from graspbench.learning.nets.sfc import Codebook, drop_path  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_registry_entry_and_parameter_count():
    info = net_info("dcsfc-grasp")
    net = build_net("dcsfc-grasp")
    assert isinstance(net, DCSFCGrasp) and net.name == "dcsfc-grasp"
    assert net.parameter_count() == info.parameters == 3_033_750
    assert info.paper_parameters is None  # the paper states none
    assert (info.channels, info.input_size, net.spec.in_channels, net.spec.size, net.spec.multiple) == (
        "rgbd", 224, 4, 224, 4)
    assert net.loss_kind == "smooth_l1"  # eq. (14)
    assert DCSFCGrasp(channels="depth").spec.in_channels == 1


def test_the_structure_the_paper_states():
    net = build_net("dcsfc-grasp")
    dcns = [m for m in net.modules() if isinstance(m, DeformableConv2d)]
    assert len(dcns) == 2
    for d in dcns:  # shared projection weight (eq. (5)), separable offset/mask predictor, 3 x 3 taps
        assert d.conv.shared_weight and d.conv.weight.dim() == 2 and d.conv.kernel_size == (3, 3)
        assert d.predictor.depthwise.groups == d.conv.in_channels and d.predictor.project.kernel_size == (1, 1)
        assert d.predictor.project.out_channels == 27
        assert not d.predictor.project.weight.any()  # offsets start at 0
    assert net.sfc.stem.kernel_size == (7, 7) and isinstance(net.sfc.stem_bn, torch.nn.BatchNorm2d)
    assert isinstance(net.sfc.mlp.norm1, torch.nn.GroupNorm) and net.sfc.mlp.dconv.groups == 128
    assert tuple(net.sfc.lfc.codebook.codewords.shape) == (64, 128) and net.sfc.lfc.codebook.scales.shape == (64,)
    assert len(net.res) == 5
    ups = [m for m in net.modules() if isinstance(m, CARAFE)]
    assert len(ups) == 2 and all((u.scale, u.up_kernel, u.compressor.out_channels) == (2, 5, 64) for u in ups)
    assert not any(isinstance(m, torch.nn.ConvTranspose2d) for m in net.modules())


def test_sizes_at_a_small_non_square_input_and_bad_inputs():
    torch.manual_seed(0)
    net = build_net("dcsfc-grasp").eval()
    sizes = {}
    names = ("dcn1", "down1", "dcn2", "down2", "sfc", "fuse", "res", "up1", "up2", "final")
    hooks = [net.get_submodule(n).register_forward_hook(
        lambda m, i, o, n=n: sizes.__setitem__(n, tuple(o.shape[1:]))) for n in names]
    with torch.inference_mode():
        out = net(torch.randn(2, 4, 24, 40))
    for h in hooks:
        h.remove()
    assert len(out) == 4 and all(tuple(o.shape) == (2, 1, 24, 40) for o in out)
    assert sizes == {"dcn1": (32, 24, 40), "down1": (64, 12, 20), "dcn2": (64, 12, 20), "down2": (128, 6, 10),
                     "sfc": (256, 6, 10), "fuse": (128, 6, 10), "res": (128, 6, 10), "up1": (64, 12, 20),
                     "up2": (32, 24, 40), "final": (32, 24, 40)}
    with pytest.raises(NetInputError, match="multiples of 4"):
        net(torch.zeros(1, 4, 26, 24))
    with pytest.raises(NetInputError, match="expected 4 input channel"):
        net(torch.zeros(1, 1, 24, 24))


def test_the_codebook_is_its_formula():
    """e_k = sum_i softmax_k(-s_k |x_i - b_k|^2) (x_i - b_k) (eq. (10)); e = mean_k ReLU(BN(e_k))."""
    torch.manual_seed(0)
    cb = Codebook(5, codes=3).double()
    with torch.no_grad():
        cb.scales.copy_(torch.tensor([0.3, 1.0, 2.0]))
        cb.codewords.normal_()
    x = torch.randn(2, 5, 3, 4, dtype=torch.float64)
    got = cb.encode(x)
    for b in range(2):
        pts = x[b].reshape(5, -1).t()  # N x C
        for k in range(3):
            logits = torch.stack([-cb.scales[j] * ((pts - cb.codewords[j]) ** 2).sum(1) for j in range(3)], 1)
            a = torch.softmax(logits, 1)[:, k]
            assert torch.allclose(got[b, k], (a[:, None] * (pts - cb.codewords[k])).sum(0))
    cb.eval()
    with torch.no_grad():
        assert torch.allclose(cb(x), torch.relu(cb.bn(got)).mean(1))


def test_drop_path_is_the_identity_in_eval_and_unbiased_in_training():
    torch.manual_seed(0)
    x = torch.ones(4000, 3)
    assert torch.equal(drop_path(x, 0.1, training=False), x)
    y = drop_path(x, 0.1, training=True)
    kept = (y[:, 0] != 0).float().mean().item()
    assert abs(kept - 0.9) < 0.03 and torch.allclose(y[y != 0], torch.tensor(1 / 0.9))
    assert torch.all((y == 0).all(1) | (y != 0).all(1))  # whole samples


def _randomise(net):
    """Batch-norm statistics, layer scales and offset predictors away from their initial values."""
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, (torch.nn.BatchNorm2d, torch.nn.BatchNorm1d)):
                m.running_mean.copy_(torch.rand(m.running_mean.shape, generator=g) - 0.5)
                m.running_var.copy_(torch.rand(m.running_var.shape, generator=g) * 1.5 + 0.5)
                m.weight.copy_(torch.rand(m.weight.shape, generator=g) + 0.5)
                m.bias.copy_(torch.rand(m.bias.shape, generator=g) * 0.4 - 0.2)
        for p in (net.sfc.mlp.scale1, net.sfc.mlp.scale2):
            p.fill_(0.3)
        for d in (net.dcn1, net.dcn2):
            d.predictor.project.weight.normal_(0, 0.2, generator=g)
            d.predictor.project.bias.normal_(0, 0.5, generator=g)


def test_folded_batch_norm_and_inference_optimisations_give_the_same_outputs():
    torch.manual_seed(0)
    net = build_net("dcsfc-grasp")
    _randomise(net)
    net.eval()
    x = torch.randn(2, 4, 32, 28)
    with torch.inference_mode():
        ref = net(x)
        offset, _ = net.dcn1.predictor(x)
        assert offset.abs().mean() > 0.1  # the deformable sampling is in play
        net.fuse_batchnorm()
        assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
        fused = net(x)
        net.optimise_for_inference()
        fast = net(x.contiguous(memory_format=torch.channels_last))
    for r, f, o in zip(ref, fused, fast):
        assert torch.allclose(r, f, atol=1e-4, rtol=1e-4) and torch.allclose(r, o, atol=1e-4, rtol=1e-4)


def test_a_few_adam_steps_lower_the_loss():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = build_net("dcsfc-grasp").train()
    x = torch.as_tensor(rng.normal(0, 1, (2, 4, 24, 24)).astype(np.float32))
    y = torch.zeros(2, 4, 24, 24)
    y[:, 0, 8:16, 6:18] = 1.0  # a grasp region: quality 1, angle 30 deg, width 60 px
    y[:, 1, 8:16, 6:18] = math.cos(math.radians(60))
    y[:, 2, 8:16, 6:18] = math.sin(math.radians(60))
    y[:, 3, 8:16, 6:18] = 0.4
    opt = torch.optim.AdamW(net.parameters(), lr=5e-4)  # the paper's optimiser and initial rate
    losses = []
    for _ in range(10):
        loss, terms = net.compute_loss(x, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert list(terms) == ["pos", "cos", "sin", "width"]
    assert np.mean(losses[-3:]) < 0.7 * losses[0], losses
    grads = [net.dcn1.predictor.project.weight, net.sfc.lfc.codebook.codewords, net.sfc.lfc.codebook.scales,
             net.up2.encoder.weight]
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in grads)
