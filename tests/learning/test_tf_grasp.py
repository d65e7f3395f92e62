"""TF-Grasp and its Swin pieces: token-map shapes, the stage settings of the released configuration,
the shifted-window attention mask, the pixel shuffle, parameter count and a few training steps."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from graspbench.learning.nets import NetInputError, TFGrasp, build_net, net_info  # noqa: E402
from graspbench.learning.nets.swin import SwinBlock, pixel_shuffle_tokens, window_groups  # noqa: E402
from tests.net_checks import adam_losses, output_sides, tiny_batch  # noqa: E402

REFERENCE_PARAMETERS = 6_810_000  # "about 6.81 M", counted from the released configuration


pytestmark = pytest.mark.usefixtures("two_torch_threads")


def test_token_map_shapes_at_224_and_at_a_smaller_size():
    torch.manual_seed(0)
    net = build_net("tf-grasp")
    layers = {"encoder.0": (56, 48), "merge.0": (28, 96), "merge.1": (14, 192), "merge.2": (7, 384),
              "encoder.3": (7, 384), "expand.0": (14, 192), "decoder.0": (14, 192), "expand.1": (28, 96),
              "decoder.1": (28, 96), "expand.2": (56, 48), "decoder.2": (56, 48), "final_expand": (224, 48)}
    sides = output_sides(net, torch.randn(1, 4, 224, 224), list(layers))
    assert sides == {k: (s, s, c) for k, (s, c) in layers.items()}
    # 64 x 96: token maps 16 x 24 ... 2 x 3, padded to whole windows inside the blocks
    sides = output_sides(net, torch.randn(2, 4, 64, 96), ["encoder.0", "encoder.3", "final_expand"])
    assert sides == {"encoder.0": (16, 24, 48), "encoder.3": (2, 3, 384), "final_expand": (64, 96, 48)}
    with pytest.raises(NetInputError, match="multiples of 32"):
        net(torch.zeros(1, 4, 48, 64))


def test_the_released_configuration():
    net = TFGrasp()
    stages = list(net.encoder) + list(net.decoder)
    assert [s.blocks[0].attn.heads for s in stages] == [1, 2, 4, 8, 4, 2, 1]
    assert all([b.shift for b in s.blocks] == [0, 3] and all(b.ws == 7 for b in s.blocks) for s in stages)
    assert net.encoder[3].blocks[1]._shift(7, 7) == (0, 0)  # the 7 x 7 bottleneck is one window: no shift
    assert net.encoder[0].blocks[1]._shift(56, 56) == (3, 3)
    rates = [b.drop_path.p for s in net.encoder for b in s.blocks]
    assert rates == pytest.approx([0.1 * i / 7 for i in range(8)])
    assert [b.drop_path.p for b in net.decoder[2].blocks] == rates[:2]  # the decoder takes its scale's rates
    blk = net.encoder[0].blocks[0]
    assert isinstance(blk.mlp[1], torch.nn.ReLU) and blk.mlp[0].out_features == 4 * 48 and blk.attn.qkv.bias is not None
    assert net.pos_output.bias is None and net.pos_output.kernel_size == (1, 1)
    assert net.expand[0].expand.bias is None and net.expand[0].expand.out_features == 2 * 384
    assert net.final_expand.expand.out_features == 16 * 48
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
    assert net.loss_kind == "mse"


def test_parameter_count():
    """6,812,108 built against the reference's about 6.81 M: 2,108 (0.03%) more, within the
    rounding of a figure given to three digits (tolerance 0.1%)."""
    n = TFGrasp().parameter_count()
    assert n == net_info("tf-grasp").parameters == 6_812_108
    assert abs(n - REFERENCE_PARAMETERS) / REFERENCE_PARAMETERS < 0.001
    assert TFGrasp(channels="depth").parameter_count() == n - 3 * 48 * 16


def _may_attend(i: int, j: int, n: int, ws: int, s: int) -> bool:
    """Along one side of n tokens (padded to whole windows of ws): whether tokens i and j share a
    window after the map is rolled by -s, and neither was carried round the edge without the other."""
    n_pad = -(-n // ws) * ws
    return ((i - s) % n_pad) // ws == ((j - s) % n_pad) // ws and (i < s) == (j < s)


@pytest.mark.parametrize("h,w,shift", [(14, 14, 3), (14, 14, 0), (10, 12, 3), (7, 7, 3), (5, 9, 3)])
def test_tokens_attend_only_within_their_window(h, w, shift):
    """Which input tokens each output token of one Swin block depends on (each token perturbed
    in turn, float64): exactly those of its window, of the shifted grid for a shifted block, never
    one that the roll carried round from the opposite edge, never padding; a side of at most 7
    tokens is one window and is not shifted."""
    torch.manual_seed(0)
    ws, dim = 7, 4
    blk = SwinBlock(dim, heads=2, ws=ws, shift=shift).double().eval()
    x = torch.randn(1, h, w, dim, dtype=torch.float64)
    batch = x.repeat(h * w + 1, 1, 1, 1)  # element 0 as it is, element 1 + k with token k changed
    change = torch.randn(h * w, dim, dtype=torch.float64)  # not constant across channels: LayerNorm would remove it
    batch[1:].view(h * w, h * w, dim)[torch.arange(h * w), torch.arange(h * w)] += change
    with torch.no_grad():
        out = blk(batch)
    depends = ((out[1:] - out[:1]).abs().amax(dim=-1) > 1e-9).reshape(h, w, h, w)  # [input k][output q]
    sh, sw = (shift if h > ws else 0), (shift if w > ws else 0)
    for i in range(h):
        for j in range(w):
            expected = torch.tensor([[_may_attend(i, k, h, ws, sh) and _may_attend(j, m, w, ws, sw)
                                      for m in range(w)] for k in range(h)])
            assert torch.equal(depends[i, j], expected), (i, j)


def test_padding_never_enters_the_attention():
    """A 5 x 4 map inside one 7 x 7 window: the block equals attention over its 20 real tokens
    alone (their relative position biases picked from the table), the padding left out."""
    torch.manual_seed(0)
    h, w, ws, dim, heads = 5, 4, 7, 8, 2
    blk = SwinBlock(dim, heads=heads, ws=ws, shift=3).double().eval()
    with torch.no_grad():
        blk.attn.relative_position_bias_table.normal_()
        x = torch.randn(1, h, w, dim, dtype=torch.float64)
        out = blk(x)
        t = x.reshape(h * w, dim)
        q, k, v = blk.attn.qkv(blk.norm1(t)).reshape(h * w, 3, heads, dim // heads).permute(1, 2, 0, 3)
        at = torch.tensor([r * ws + c for r in range(h) for c in range(w)])  # the real tokens' places in the window
        bias = blk.attn.relative_position_bias_table[blk.attn.relative_position_index[at][:, at]].permute(2, 0, 1)
        a = torch.softmax(q @ k.transpose(-2, -1) * (dim // heads) ** -0.5 + bias, dim=-1)
        t = t + blk.attn.proj((a @ v).transpose(0, 1).reshape(h * w, dim))
        t = t + blk.mlp(blk.norm2(t))
    assert torch.allclose(out.reshape(h * w, dim), t, atol=1e-12)


def test_window_groups_are_the_swin_regions():
    """Without padding the labels split each shifted window as Swin's three slices per side do
    (0 : -ws, -ws : -s, -s :), which within any one window are the two sets 'in place' and 'rolled in'."""
    ws, s, n = 7, 3, 14
    g = window_groups(n, n, ws, (s, s))
    region = torch.zeros(n, n, dtype=torch.int64)
    cnt = 0
    for hs in (slice(0, -ws), slice(-ws, -s), slice(-s, None)):
        for wsl in (slice(0, -ws), slice(-ws, -s), slice(-s, None)):
            region[hs, wsl] = cnt
            cnt += 1
    for wi in range(0, n, ws):
        for wj in range(0, n, ws):
            a, b = g[wi:wi + ws, wj:wj + ws].flatten(), region[wi:wi + ws, wj:wj + ws].flatten()
            assert torch.equal(a[:, None] == a[None, :], b[:, None] == b[None, :])
    assert (window_groups(10, 10, ws, (0, 0))[10:] >= 6).all()  # padded rows: label 2 along that side


def test_pixel_shuffle_and_relative_position_index():
    torch.manual_seed(0)
    r, c = 2, 3
    x = torch.randn(2, 3, 4, r * r * c)
    y = pixel_shuffle_tokens(x, r)
    assert y.shape == (2, 6, 8, c)
    for i in range(r):
        for j in range(r):  # channels (i r + j) C .. (i r + j + 1) C go to sub-pixel (i, j)
            assert torch.equal(y[:, i::r, j::r], x[..., (i * r + j) * c:(i * r + j + 1) * c])
    # the same as torch's pixel shuffle up to the order of the channel groups
    y_torch = torch.nn.functional.pixel_shuffle(
        x.reshape(2, 3, 4, r * r, c).transpose(3, 4).reshape(2, 3, 4, -1).permute(0, 3, 1, 2), r)
    assert torch.equal(y, y_torch.permute(0, 2, 3, 1))
    idx = SwinBlock(8, 2, ws=7).attn.relative_position_index
    assert idx.shape == (49, 49) and int(idx.min()) == 0 and int(idx.max()) == 13 * 13 - 1
    assert (idx.diagonal() == 6 * 13 + 6).all()  # zero offset: the table's centre
    assert int(idx[0, 48]) == 0 and int(idx[48, 0]) == 13 * 13 - 1  # offsets (-6, -6) and (6, 6)


def test_inference_optimisations_give_the_same_outputs():
    torch.manual_seed(0)
    net = build_net("tf-grasp", embed_dim=12).eval()
    x = torch.randn(2, 4, 64, 96)
    with torch.inference_mode():
        ref = net(x)
        out = net.optimise_for_inference()(x.contiguous(memory_format=torch.channels_last))
    for r, o in zip(ref, out):
        assert torch.allclose(r, o, atol=1e-5, rtol=1e-4)


def test_a_few_adam_steps_lower_the_loss():
    torch.manual_seed(0)
    x, y = tiny_batch(32, n=2)
    losses = adam_losses(build_net("tf-grasp", embed_dim=12), x, y, steps=8)
    assert sum(losses[-3:]) / 3 < 0.8 * losses[0], losses
