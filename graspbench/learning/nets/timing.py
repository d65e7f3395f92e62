"""Inference timing of a network: the median wall-clock time of one forward pass."""

from __future__ import annotations

import statistics
import time

import torch

from graspbench._io import usable_cores
from graspbench.learning.nets.registry import build_net


available_threads = usable_cores  # CPU cores this process may run on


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
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    previous = torch.get_num_threads()
    torch.set_num_threads(threads or available_threads())
    try:
        gen = torch.Generator().manual_seed(0)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            net = build_net(name).eval()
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
    finally:
        torch.set_num_threads(previous)
