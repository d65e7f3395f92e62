"""SGNet (the SGNet paper): the feature sizes its section 3.2 gives, the DSFormer's transformer settings,
the patch unfolding, parameter count against the paper's, batch-norm folding and a few training steps."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from graspbench.learning.nets import NetInputError, SGNet, build_net, net_info  # noqa: E402
from graspbench.learning.nets.sgnet import SRM, PatchTransformer  # noqa: E402
from tests.net_checks import adam_losses, output_sides, plain_and_optimised, randomise_batchnorm, tiny_batch  # noqa: E402

PAPER_PARAMETERS = 1_072_180  # Table 3 ("1M" in the abstract)


pytestmark = pytest.mark.usefixtures("two_torch_threads")


def test_feature_sizes_of_the_paper_at_224_and_a_smaller_size():
    """Section 3.2: F_in, F1, F2 (= F1 + the Cbr branch), F3, F4, F_out of the first DSFormer
    128, 160, 160, 160, 128, 128 and of the second 160, 190, 190, 190, 160, 160 channels, all 56 x 56;
    the spatial path at half the input (112), the TConv output at the input's size."""
    torch.manual_seed(0)
    net = build_net("sgnet")
    layers = {"c1": (32, 112), "c2": (64, 112), "mv1": (128, 56), "mv2": (160, 56), "fcm1": (64, 112),
              "fcm2": (64, 112), "mfm_se": (64, 112), "tconv": (32, 224)}
    for i, (cin, cmid) in ((1, (128, 160)), (2, (160, 190))):
        layers.update({f"dsformer{i}.local_dsc": (cmid, 56), f"dsformer{i}.local_cbr": (cmid, 56),
                       f"dsformer{i}.transformer": (cmid, 56), f"dsformer{i}.reduce": (cin, 56),
                       f"dsformer{i}": (cin, 56)})
    sides = output_sides(net, torch.randn(1, 4, 224, 224), list(layers))
    assert sides == {k: (c, s, s) for k, (c, s) in layers.items()}
    sides = output_sides(net, torch.randn(2, 4, 40, 32), ["dsformer2", "mfm_se"])
    assert sides == {"dsformer2": (160, 10, 8), "mfm_se": (64, 20, 16)}
    with pytest.raises(NetInputError, match="multiples of 8"):
        net(torch.zeros(1, 4, 36, 32))


def test_transformer_settings_and_parameter_count():
    """Depth 1, 4 heads of width 8, 2 x 2 patches (section 3.2). 1,118,144 built against the
    paper's 1,072,180: 45,964 (4.3%) more, from the widths and expansions the paper leaves unstated
    (tolerance 5%)."""
    net = SGNet()
    for d in (net.dsformer1, net.dsformer2):
        t = d.transformer
        assert (t.heads, t.head_dim, t.patch) == (4, 8, 2) and t.qkv.out_features == 3 * 32
    assert sum(isinstance(m, PatchTransformer) for m in net.modules()) == 2
    n = net.parameter_count()
    assert n == net_info("sgnet").parameters == 1_118_144
    assert abs(n - PAPER_PARAMETERS) / PAPER_PARAMETERS < 0.05
    assert net.loss_kind == "smooth_l1"


def test_patch_unfolding_mixes_only_pixels_at_one_place_of_their_patches():
    torch.manual_seed(0)
    t = PatchTransformer(8).double().eval()
    x = torch.randn(1, 8, 6, 8, dtype=torch.float64)
    for i, j in ((0, 0), (3, 4), (5, 7)):
        y = x.clone()
        y[0, :, i, j] += torch.randn(8, dtype=torch.float64)
        with torch.no_grad():
            changed = (t(y) - t(x)).abs().amax(dim=1)[0] > 1e-9
        rows, cols = torch.meshgrid(torch.arange(6), torch.arange(8), indexing="ij")
        assert torch.equal(changed, (rows % 2 == i % 2) & (cols % 2 == j % 2)), (i, j)


def test_srm_gate():
    """SRM: x times a per-channel sigmoid gate of (mean, std); zero weights and fresh batch
    norm statistics gate every channel by one half."""
    srm = SRM(3).eval()
    x = torch.randn(2, 3, 5, 5)
    assert torch.allclose(srm(x), 0.5 * x)
    with torch.no_grad():
        srm.cfc.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, -1.0]]))
    flat = x.flatten(2)
    mean, std = flat.mean(-1), flat.std(-1, unbiased=False)
    z = torch.stack([mean[:, 0], std[:, 1], mean[:, 2] - std[:, 2]], 1)
    gate = torch.sigmoid(z / (1 + 1e-5) ** 0.5)
    assert torch.allclose(srm(x), x * gate[:, :, None, None], atol=1e-5)


def test_folded_batch_norm_and_inference_optimisations_give_the_same_outputs():
    torch.manual_seed(0)
    net = build_net("sgnet")
    randomise_batchnorm(net)
    ref, out = plain_and_optimised(net, torch.randn(2, 4, 32, 40))
    for r, o in zip(ref, out):
        assert torch.allclose(r, o, atol=1e-4, rtol=1e-4)


def test_a_few_adam_steps_lower_the_loss():
    torch.manual_seed(0)
    x, y = tiny_batch(32, n=2)
    losses = adam_losses(build_net("sgnet"), x, y, steps=8)
    assert sum(losses[-3:]) / 3 < 0.8 * losses[0], losses


def test_a_training_batch_of_one_image_runs_and_leaves_the_srm_statistics():
    """A dataset's last batch may hold one image: SRM's batch norm then uses its running statistics."""
    net = build_net("sgnet").train()
    srm = next(m for m in net.modules() if type(m).__name__ == "SRM")
    with torch.no_grad():
        srm.cfc.normal_()  # (its weights start at 0, which gives every image the same statistics)
    before = srm.bn.running_mean.clone()
    loss, _ = net.compute_loss(torch.randn(1, 4, 32, 32), torch.zeros(1, 4, 32, 32))
    loss.backward()
    assert torch.isfinite(loss) and torch.equal(srm.bn.running_mean, before)
    net.compute_loss(torch.randn(2, 4, 32, 32), torch.zeros(2, 4, 32, 32))  # a batch of two updates them
    assert not torch.equal(srm.bn.running_mean, before)
