"""SE-ResUNet: the layout of the reference table, its shared SE modules, parameter count, batch-norm
folding and a few training steps."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from graspbench.learning.nets import NetInputError, SEResUNet, build_net, net_info  # noqa: E402
from tests.net_checks import adam_losses, output_sides, plain_and_optimised, randomise_batchnorm, tiny_batch  # noqa: E402

REFERENCE_PARAMETERS = 16_400_000  # "about 16.4 M", counted from the released code


pytestmark = pytest.mark.usefixtures("two_torch_threads")


def test_layer_shapes_at_224_and_at_a_smaller_size():
    torch.manual_seed(0)
    net = build_net("se-resunet")
    layers = {"conv1": (32, 224), "conv2": (64, 112), "conv3": (128, 56), "seres2": (128, 56), "down1": (256, 28),
              "seres3": (256, 28), "down2": (512, 14), "seres4": (512, 14), "up1": (256, 28), "up2": (128, 56),
              "up3": (64, 112), "seres1": (64, 112), "up4": (32, 224)}
    sides = output_sides(net, torch.randn(1, 4, 224, 224), list(layers))
    assert sides == {k: (c, s, s) for k, (c, s) in layers.items()}
    sides = output_sides(net, torch.randn(2, 4, 32, 48), ["down2", "up4"])
    assert sides == {"down2": (512, 2, 3), "up4": (32, 32, 48)}
    with pytest.raises(NetInputError, match="multiples of 16"):
        net(torch.zeros(1, 4, 40, 48))


def test_parameter_count_and_the_shared_se_modules():
    """The decoder reuses the encoder's seres3 and seres2 (as the released code): 6 SE bottleneck
    calls, 4 modules, each parameter counted once. 16,318,308 built against the reference's about
    16.4 M: 81,692 (0.50%) fewer; a figure rounded to 16.4 M leaves at least 32 K unexplained by the
    reference's table (see the module docstring), hence a 1% tolerance."""
    net = SEResUNet()
    n = net.parameter_count()
    assert n == net_info("se-resunet").parameters == 16_318_308
    assert abs(n - REFERENCE_PARAMETERS) / REFERENCE_PARAMETERS < 0.01
    calls = []
    for name in ("seres1", "seres2", "seres3", "seres4"):
        net.get_submodule(name).register_forward_hook(lambda m, i, o, name=name: calls.append(name))
    with torch.inference_mode():
        net.eval()(torch.zeros(1, 4, 32, 32))
    assert calls == ["seres2", "seres3", "seres4", "seres3", "seres2", "seres1"]
    per_module = sum(p.numel() for m in net.children() for p in m.parameters())
    assert per_module == n  # no parameter belongs to two children: shared by reuse, not by aliasing
    assert SEResUNet(channels="depth").parameter_count() == n - 3 * 32 * 81
    assert net.loss_kind == "smooth_l1" and net.dropout == 0.1


def test_folded_batch_norm_and_inference_optimisations_give_the_same_outputs():
    torch.manual_seed(0)
    net = build_net("se-resunet", channel_size=8)
    randomise_batchnorm(net)
    ref, out = plain_and_optimised(net, torch.randn(2, 4, 32, 48))
    for r, o in zip(ref, out):
        assert torch.allclose(r, o, atol=1e-4, rtol=1e-4)


def test_a_few_adam_steps_lower_the_loss():
    torch.manual_seed(0)
    x, y = tiny_batch(32, n=2)
    losses = adam_losses(build_net("se-resunet", channel_size=8), x, y, steps=8)
    assert sum(losses[-3:]) / 3 < 0.8 * losses[0], losses
