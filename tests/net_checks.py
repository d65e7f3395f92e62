"""Shared checks for the grasp-network tests: a tiny labelled batch, non-trivial batch-norm
statistics, a few optimiser steps, hooks recording layer output shapes."""

from __future__ import annotations

import math

import numpy as np
import torch

from graspbench.learning.grasp_maps import grasp_targets, network_input
from graspbench.learning.rectangles import GraspRectangle


def tiny_batch(size: int, n: int = 4, channels: str = "rgbd", seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """``n`` top views (size x size px) of a box on a table, each labelled with a grasp across the
    box's short side: inputs B x C x size x size and targets B x 4 x size x size."""
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for _ in range(n):
        depth = np.full((size, size), 0.70, np.float32) + rng.normal(0, 5e-4, (size, size)).astype(np.float32)
        c = size // 2 + int(rng.integers(-2, 3))
        angle = float(rng.uniform(-math.pi / 2, math.pi / 2))
        box = GraspRectangle(c, c, angle + math.pi / 2, 2 * size // 5, size // 5)
        depth[box.mask(depth.shape)] = 0.62
        rgb = np.where(box.mask(depth.shape)[..., None], 200, 60).astype(np.uint8).repeat(3, axis=2)
        xs.append(network_input(depth, rgb if channels == "rgbd" else None, channels))
        ys.append(grasp_targets([GraspRectangle(c, c, angle, size // 5 + 8, 6)], depth.shape).stack())
    return torch.as_tensor(np.stack(xs)), torch.as_tensor(np.stack(ys))


@torch.no_grad()
def randomise_batchnorm(net: torch.nn.Module, seed: int = 0) -> None:
    """Batch-norm statistics and affine terms that are not the identity (so folding them matters)."""
    gen = torch.Generator().manual_seed(seed)
    for m in net.modules():
        if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
            n = m.num_features
            m.running_mean.copy_(torch.rand(n, generator=gen) - 0.5)
            m.running_var.copy_(0.5 + 1.5 * torch.rand(n, generator=gen))
            m.weight.copy_(0.5 + torch.rand(n, generator=gen))
            m.bias.copy_(0.4 * torch.rand(n, generator=gen) - 0.2)


def adam_losses(net, x: torch.Tensor, y: torch.Tensor, steps: int, lr: float = 1e-3) -> list[float]:
    """The training loss before each of ``steps`` Adam steps on the one batch (x, y)."""
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    losses = []
    for _ in range(steps):
        loss, _ = net.compute_loss(x, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses


def output_sides(net: torch.nn.Module, x: torch.Tensor, layers: list[str]) -> dict[str, tuple[int, ...]]:
    """{layer: the shape of its output without the batch dimension} over one eval forward of x
    (for a module that runs more than once, its last call)."""
    shapes = {}
    hooks = [net.get_submodule(name).register_forward_hook(
        lambda m, i, o, name=name: shapes.__setitem__(name, tuple(o.shape[1:]))) for name in layers]
    try:
        with torch.inference_mode():
            out = net.eval()(x)
    finally:
        for h in hooks:
            h.remove()
    assert len(out) == 4 and all(o.shape == (x.shape[0], 1, *x.shape[2:]) for o in out)
    return shapes


def plain_and_optimised(net, x: torch.Tensor) -> tuple[tuple[torch.Tensor, ...], tuple[torch.Tensor, ...]]:
    """(outputs of ``net`` in eval mode, its outputs after ``optimise_for_inference`` on a
    channels-last ``x``), asserting that no batch norm is left."""
    net.eval()
    with torch.inference_mode():
        ref = net(x)
        net.optimise_for_inference()
        assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
        out = net(x.contiguous(memory_format=torch.channels_last))
    return ref, out
