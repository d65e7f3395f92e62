"""Timing of a network: the median wall-clock time of one forward pass, or of one training step."""

from __future__ import annotations

import contextlib
import statistics
import time

import torch

from graspbench._io import usable_cores
from graspbench.learning.nets.registry import build_net


available_threads = usable_cores  # CPU cores this process may run on


def _seeded_net(name: str, repeats: int, size: int | None = None):
    """(network ``name`` built under torch seed 0, leaving the global RNG as it was; a generator
    seeded 0 for its inputs), after checking ``repeats``."""
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = build_net(name, **({"size": size} if size else {}))
    return net, torch.Generator().manual_seed(0)


@contextlib.contextmanager
def _threads(threads: int | None):
    """torch at ``threads`` CPU threads (default: the cores this process has), as before afterwards."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads or available_threads())
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def time_inference(name: str, repeats: int = 30, *, size: int | None = None, batch: int = 1,
                   channels_last: bool = False, fuse_bn: bool = False, subpixel: bool = False,
                   bfloat16: bool = False, threads: int | None = None, warmup: int = 3,
                   device: str = "cpu") -> float:
    """Median milliseconds of one forward pass of network ``name`` (eval mode, inference mode,
    random weights and a random input of batch x C x size x size, size = the net's design size
    by default) over ``repeats`` timed passes after ``warmup`` untimed ones. ``channels_last``
    uses the channels-last memory format, ``fuse_bn`` folds batch norms into the convolutions,
    ``subpixel`` runs strided transposed convolutions as convolution + pixel shuffle (all three:
    :meth:`GraspNet.optimise_for_inference`); ``bfloat16`` runs weights and input in bfloat16
    (outputs then differ from float32 by about 1% of their range; fast only on CPUs with
    AVX512-BF16 or AMX). torch's thread count is set to ``threads`` (default: the cores this process has) for the
    measurement and restored after it."""
    with _threads(threads):
        net, gen = _seeded_net(name, repeats)
        net.eval()
        if fuse_bn:
            net.fuse_batchnorm()
        if subpixel:
            net.subpixel_transposed()
        x = net.example_input(batch, size, generator=gen)
        net, x = net.to(device), x.to(device)
        if bfloat16:
            net, x = net.to(torch.bfloat16), x.to(torch.bfloat16)
        if channels_last:
            net = net.to(memory_format=torch.channels_last)
            x = x.contiguous(memory_format=torch.channels_last)
        sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
        times = []
        with torch.inference_mode():
            for i in range(warmup + repeats):
                sync()
                t0 = time.perf_counter()
                net(x)
                sync()
                if i >= warmup:
                    times.append((time.perf_counter() - t0) * 1000.0)
        return float(statistics.median(times))


def example_target(net, batch: int, size: int, generator=None) -> torch.Tensor:
    """Random training targets for a batch of ``net`` at ``size`` px: B residual angles (rad) for a
    patch network, else B x 4 x S x S grasp maps (pos 0/1, cos, sin, width 0-1), with the three
    object-box maps of a net trained on them."""
    if getattr(net, "family", "maps") == "patches":
        return 0.2 * torch.randn(batch, generator=generator)
    s = size
    pos = (torch.rand(batch, 1, s, s, generator=generator) > 0.9).float()
    angle = torch.rand(batch, 1, s, s, generator=generator) * torch.pi
    maps = [pos, torch.cos(2 * angle), torch.sin(2 * angle), torch.rand(batch, 1, s, s, generator=generator)]
    if getattr(net, "object_targets", False):
        maps.append(torch.rand(batch, 3, s, s, generator=generator))
    return torch.cat(maps, dim=1)


def time_training_step(name: str, repeats: int = 3, *, size: int | None = None, batch: int = 8,
                       channels_last: bool = False, bfloat16: bool = False, threads: int | None = None,
                       warmup: int = 1) -> float:
    """Median seconds per image of one training step of network ``name`` (forward, the net's own
    loss, backward and an Adam step, train mode, random weights, inputs and targets of
    :func:`example_target`) at batch ``batch``, over ``repeats`` timed steps after ``warmup``
    untimed ones. ``channels_last`` and ``bfloat16`` are :func:`graspbench.learning.training.train`'s
    options (bfloat16: an autocast of the forward pass, float32 weights and optimiser)."""
    with _threads(threads):
        net, gen = _seeded_net(name, repeats, size)
        with torch.random.fork_rng(devices=[]):
            net.train()
            s = size or net.spec.size
            x, y = net.example_input(batch, s, generator=gen), example_target(net, batch, s, generator=gen)
            if channels_last:
                net = net.to(memory_format=torch.channels_last)
                x = x.contiguous(memory_format=torch.channels_last)
            opt = torch.optim.Adam(net.parameters(), lr=1e-4)
            times = []
            for i in range(warmup + repeats):
                t0 = time.perf_counter()
                opt.zero_grad(set_to_none=True)
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bfloat16):
                    loss, _ = net.compute_loss(x, y)
                loss.backward()
                opt.step()
                if i >= warmup:
                    times.append((time.perf_counter() - t0) / batch)
        return float(statistics.median(times))
