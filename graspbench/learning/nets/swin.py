"""Swin transformer pieces in plain torch (Liu et al. 2021): (shifted-)window multi-head
self-attention with a relative position bias, the Swin block, patch merging and patch expanding.

Token maps are B x H x W x C (channels last). Windows are ws x ws tokens; a map whose side is not
a multiple of ws is zero-padded to one, and padded tokens are masked out of every real token's
attention. A shifted block rolls the map by -shift along each side longer than ws (no shift
along a side of at most ws tokens: one window covers it) and masks pairs of tokens that the roll
brought together from opposite edges, so attention never crosses a window of the shifted grid.
Masked pairs get -inf before the softmax (Swin adds -100): their attention weight is exactly 0.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def window_groups(h: int, w: int, ws: int, shift: tuple[int, int]) -> torch.Tensor:
    """Hp x Wp int64 labels of the padded, rolled map (Hp, Wp = h, w rounded up to multiples of
    ws): two tokens of one window may attend to each other iff their labels are equal. Per side
    a token is 0 (in place), 1 (rolled in from the opposite edge) or 2 (padding)."""
    def side(n: int, s: int) -> torch.Tensor:
        n_pad = -(-n // ws) * ws
        src = (torch.arange(n_pad) + s) % n_pad  # rolled position -> the padded map's position
        lab = torch.zeros(n_pad, dtype=torch.int64)
        lab[src >= n] = 2
        lab[(torch.arange(n_pad) >= n_pad - s) & (src < n)] = 1
        return lab
    return side(h, shift[0])[:, None] * 3 + side(w, shift[1])[None, :]


def window_partition(x: torch.Tensor, ws: int) -> torch.Tensor:
    """B x H x W x C (H, W multiples of ws) -> (B nW) x ws^2 x C, windows row-major."""
    b, h, w, c = x.shape
    x = x.reshape(b, h // ws, ws, w // ws, ws, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(-1, ws * ws, c)


def window_reverse(x: torch.Tensor, ws: int, b: int, h: int, w: int) -> torch.Tensor:
    """Inverse of :func:`window_partition`: (B nW) x ws^2 x C -> B x H x W x C."""
    c = x.shape[-1]
    x = x.reshape(b, h // ws, w // ws, ws, ws, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(b, h, w, c)


class WindowAttention(nn.Module):
    """Multi-head self-attention inside ws x ws windows, qkv with bias, a learned relative
    position bias per head ((2 ws - 1)^2 entries, indexed by the in-window offset) and an output
    projection. Input (B nW) x ws^2 x C and an optional nW x ws^2 x ws^2 additive mask (0 or -inf)."""

    def __init__(self, dim: int, ws: int, heads: int):
        super().__init__()
        self.ws, self.heads = ws, heads
        self.scale = (dim // heads) ** -0.5
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.relative_position_bias_table = nn.Parameter(torch.zeros((2 * ws - 1) ** 2, heads))
        nn.init.trunc_normal_(self.relative_position_bias_table, std=0.02)
        yx = torch.stack(torch.meshgrid(torch.arange(ws), torch.arange(ws), indexing="ij")).flatten(1)  # 2 x ws^2
        d = yx[:, :, None] - yx[:, None, :] + ws - 1  # 2 x ws^2 x ws^2, offsets shifted to >= 0
        self.register_buffer("relative_position_index", d[0] * (2 * ws - 1) + d[1], persistent=False)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        bw, n, c = x.shape
        q, k, v = self.qkv(x).reshape(bw, n, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        attn = (q * self.scale) @ k.transpose(-2, -1)  # (B nW) x heads x n x n
        bias = self.relative_position_bias_table[self.relative_position_index.reshape(-1)]
        attn = attn + bias.reshape(n, n, self.heads).permute(2, 0, 1)[None]
        if mask is not None:
            nw = mask.shape[0]
            attn = (attn.reshape(bw // nw, nw, self.heads, n, n) + mask[None, :, None]).reshape(bw, self.heads, n, n)
        out = (attn.softmax(dim=-1) @ v).transpose(1, 2).reshape(bw, n, c)
        return self.proj(out)


class DropPath(nn.Module):
    """Stochastic depth: in training, zero a sample's whole residual branch with probability p
    and scale the kept ones by 1 / (1 - p); the identity in eval mode."""

    def __init__(self, p: float = 0.0):
        super().__init__()
        self.p = float(p)

    def forward(self, x):
        if not self.training or self.p == 0.0:
            return x
        keep = x.new_empty((x.shape[0],) + (1,) * (x.dim() - 1)).bernoulli_(1.0 - self.p)
        return x * keep / (1.0 - self.p)


class SwinBlock(nn.Module):
    """Pre-norm transformer block on a B x H x W x C map: x + W-MSA(LN x) (shifted by ``shift``
    tokens if nonzero), then x + MLP(LN x) with hidden width ``mlp_ratio`` C and ``act``."""

    def __init__(self, dim: int, heads: int, ws: int = 7, shift: int = 0, mlp_ratio: float = 4.0,
                 drop_path: float = 0.0, act: type[nn.Module] = nn.GELU):
        super().__init__()
        self.ws, self.shift = ws, shift
        self.norm1 = nn.LayerNorm(dim)
        self.attn = WindowAttention(dim, ws, heads)
        self.drop_path = DropPath(drop_path)
        self.norm2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), act(), nn.Linear(hidden, dim))

    def _shift(self, h: int, w: int) -> tuple[int, int]:
        return (self.shift if h > self.ws else 0, self.shift if w > self.ws else 0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, h, w, c = x.shape
        ws = self.ws
        sh, sw = self._shift(h, w)
        y = self.norm1(x)
        hp, wp = -(-h // ws) * ws, -(-w // ws) * ws
        y = F.pad(y, (0, 0, 0, wp - w, 0, hp - h))
        if sh or sw:
            y = torch.roll(y, shifts=(-sh, -sw), dims=(1, 2))
        mask = None
        if sh or sw or hp != h or wp != w:
            g = window_partition(window_groups(h, w, ws, (sh, sw))[None, :, :, None], ws)[..., 0]  # nW x ws^2
            mask = torch.zeros(g.shape[0], ws * ws, ws * ws, dtype=y.dtype, device=y.device)
            mask.masked_fill_((g[:, :, None] != g[:, None, :]).to(y.device), float("-inf"))
        y = window_reverse(self.attn(window_partition(y, ws), mask), ws, b, hp, wp)
        if sh or sw:
            y = torch.roll(y, shifts=(sh, sw), dims=(1, 2))
        x = x + self.drop_path(y[:, :h, :w])
        return x + self.drop_path(self.mlp(self.norm2(x)))


class PatchMerging(nn.Module):
    """B x H x W x C -> B x H/2 x W/2 x 2C: each 2 x 2 group of tokens concatenated (4C), LayerNorm,
    linear 4C -> 2C without bias. H and W must be even."""

    def __init__(self, dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(4 * dim)
        self.reduction = nn.Linear(4 * dim, 2 * dim, bias=False)

    def forward(self, x):
        x = torch.cat([x[:, 0::2, 0::2], x[:, 1::2, 0::2], x[:, 0::2, 1::2], x[:, 1::2, 1::2]], dim=-1)
        return self.reduction(self.norm(x))


def pixel_shuffle_tokens(x: torch.Tensor, r: int) -> torch.Tensor:
    """B x H x W x (r^2 C) -> B x rH x rW x C: channel (i r + j) C + k goes to sub-pixel (i, j),
    channel k (the 2-D pixel shuffle on channels-last tokens)."""
    b, h, w, c = x.shape
    x = x.reshape(b, h, w, r, r, c // (r * r)).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(b, h * r, w * r, c // (r * r))


class PatchExpand(nn.Module):
    """B x H x W x C -> B x rH x rW x C out: linear C -> r^2 C_out without bias, a pixel shuffle by r
    (:func:`pixel_shuffle_tokens`), LayerNorm over C_out."""

    def __init__(self, dim: int, r: int, out_dim: int):
        super().__init__()
        self.r = r
        self.expand = nn.Linear(dim, r * r * out_dim, bias=False)
        self.norm = nn.LayerNorm(out_dim)

    def forward(self, x):
        return self.norm(pixel_shuffle_tokens(self.expand(x), self.r))
