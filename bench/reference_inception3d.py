#!/usr/bin/env python3
"""PyTorch reference of octbench's Inception3D (residual long-range links).

The same network as plugins/architectures/inception.cpp, layer for layer and
with the same parameter names, written the way a PyTorch user would write it
(nn.Conv3d + nn.BatchNorm3d + ReLU, eager mode). `octbench bench` runs it in
the same process tree and thread count as its own measurements, so every
speed figure is also a ratio against it.

Prints one JSON object on stdout:
  torch_version, threads, parameters,
  eager_ms [mean, std]       single-volume inference, eager, no_grad
  frozen_ms [mean, std]      the same after torch.jit.freeze + optimize_for_inference
                             (null when TorchScript cannot freeze it)
  train_samples_per_s        batch / median step time of --train-steps Adam steps at --batch,
                             after --train-warmup untimed ones (0 steps: absent)
  train_step_s               each timed step's seconds
  max_abs_output_difference  with --weights: |ours - octbench| on octbench's input

--weights DIR reads octbench's exported weights (manifest.json + weights.bin,
float32, little-endian) and its input/output, so the two networks are shown to
compute the same function before they are timed.
"""
import argparse
import json
import math
import os
import statistics
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

BN_EPS = 1e-4
BN_MOMENTUM = 0.1


def scaled(c, w):
    # std::lround: halves away from zero (Python's round() would go to even)
    return max(1, int(math.floor(c * w + 0.5)))


class ConvBn(nn.Module):
    def __init__(self, cin, cout, k, stride=1, relu=True):
        super().__init__()
        self.conv = nn.Conv3d(cin, cout, k, stride=stride, padding=k // 2, bias=False)
        self.bn = nn.BatchNorm3d(cout, eps=BN_EPS, momentum=BN_MOMENTUM)
        nn.init.trunc_normal_(self.conv.weight, std=0.01, a=-0.02, b=0.02)
        self.relu = relu

    def forward(self, x):
        x = self.bn(self.conv(x))
        return F.relu(x) if self.relu else x


def pad_channels(x, out: int):
    extra = out - x.shape[1]
    if extra == 0:
        return x
    before = (extra + 1) // 2
    return torch.constant_pad_nd(x, [0, 0, 0, 0, 0, 0, before, extra - before], 0.0)


def shortcut(x, out: int):
    return pad_channels(F.avg_pool3d(x, 2, 2, 0, ceil_mode=True), out)


class Paths(nn.Module):
    def __init__(self, cin, d, s):
        super().__init__()
        self.path1 = ConvBn(cin, d[0], 1, s)
        self.path2a = ConvBn(cin, d[1], 1)
        self.path2b = ConvBn(d[1], d[2], 3, s)
        self.path3a = ConvBn(cin, d[3], 1)
        self.path3b = ConvBn(d[3], d[4], 3)
        self.path3c = ConvBn(d[4], d[4], 3, s)
        self.out = d[0] + d[2] + d[4]

    def forward(self, x):
        return torch.cat([self.path1(x), self.path2b(self.path2a(x)),
                          self.path3c(self.path3b(self.path3a(x)))], 1)


class Normal(nn.Module):
    def __init__(self, cin, d):
        super().__init__()
        self.paths = Paths(cin, d, 1)
        self.project = ConvBn(self.paths.out, cin, 1, relu=False)

    def forward(self, x):
        return F.relu(0.8 * self.project(self.paths(x)) + x)


class Reduction(nn.Module):
    def __init__(self, cin, d):
        super().__init__()
        self.paths = Paths(cin, d, 2)
        self.out = self.paths.out

    def forward(self, x):
        y = self.paths(x)
        return 0.8 * y + shortcut(x, y.shape[1])


class Module(nn.Module):
    def __init__(self, cin, red, normal, blocks):
        super().__init__()
        r = Reduction(cin, red)
        self.out = r.out
        self.body = nn.Sequential(r, *[Normal(self.out, normal) for _ in range(blocks)])
        self.link = ConvBn(cin, self.out, 1, 2)

    def forward(self, x):
        return 0.5 * self.body(x) + self.link(x)


class Stem(nn.Module):
    def __init__(self, cin, w):
        super().__init__()
        c48, c64 = scaled(48, w), scaled(64, w)
        self.stem = nn.Sequential(ConvBn(cin, c48, 3), ConvBn(c48, c64, 3, 2),
                                  *[ConvBn(c64, c64, 3) for _ in range(3)])
        self.out = c64

    def forward(self, x):
        return self.stem(x)


class Head(nn.Module):
    def __init__(self, cin, outputs):
        super().__init__()
        self.fc = nn.Linear(cin, outputs)
        nn.init.trunc_normal_(self.fc.weight, std=0.01, a=-0.02, b=0.02)
        nn.init.zeros_(self.fc.bias)

    def forward(self, x):
        return self.fc(x.mean(dim=(2, 3, 4)))


class Inception3D(nn.Module):
    def __init__(self, in_channels=1, outputs=3, width=1.0):
        super().__init__()
        self.initial = Stem(in_channels, width)
        red = [[30, 64, 64, 64, 64], [40, 86, 86, 86, 86]]
        normal = [[20, 42, 42, 42, 42], [30, 64, 64, 64, 64]]
        mods, cin = [], self.initial.out
        for m, blocks in enumerate([3, 4]):
            mod = Module(cin, [scaled(c, width) for c in red[m]],
                         [scaled(c, width) for c in normal[m]], blocks)
            cin = mod.out
            mods.append(mod)
        self.modules_ = nn.Sequential(*mods)
        self.head = Head(cin, outputs)

    def forward(self, x):
        return self.head(self.modules_(self.initial(x)))


def octbench_name(name):
    # octbench registers the module sequence as "modules"
    return name.replace("modules_.", "modules.", 1)


def load_octbench(net, folder):
    with open(os.path.join(folder, "manifest.json")) as f:
        manifest = json.load(f)
    blob = np.fromfile(os.path.join(folder, "weights.bin"), dtype="<f4")
    tensors = {t["name"]: torch.from_numpy(
        blob[t["offset"]:t["offset"] + int(np.prod(t["shape"]))].reshape(t["shape"]).copy())
        for t in manifest["tensors"]}
    state = net.state_dict()
    missing = []
    for name, value in state.items():
        if name.endswith("num_batches_tracked"):
            continue
        key = octbench_name(name)
        if key not in tensors:
            missing.append(key)
            continue
        if tuple(tensors[key].shape) != tuple(value.shape):
            sys.exit(f"reference: {key}: octbench shape {tuple(tensors[key].shape)}, "
                     f"reference {tuple(value.shape)}")
        value.copy_(tensors[key])
    if missing:
        sys.exit(f"reference: octbench's export lacks {len(missing)} tensors, first {missing[0]}")
    return manifest


def time_passes(fn, x, passes):
    with torch.no_grad():
        for _ in range(3):
            fn(x)
        ms = []
        for _ in range(passes):
            t0 = time.perf_counter()
            fn(x).sum().item()
            ms.append((time.perf_counter() - t0) * 1e3)
    return [statistics.fmean(ms), statistics.stdev(ms) if len(ms) > 1 else 0.0]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, required=True)
    p.add_argument("--size", type=int, default=64, help="lateral size; depth is size/4")
    p.add_argument("--width", type=float, default=1.0)
    p.add_argument("--passes", type=int, default=100)
    p.add_argument("--train-steps", type=int, default=0)
    p.add_argument("--train-warmup", type=int, default=3)
    p.add_argument("--batch", type=int, default=15)
    p.add_argument("--weights", help="octbench's export folder")
    p.add_argument("--no-frozen", action="store_true")
    a = p.parse_args()

    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    net = Inception3D(width=a.width).eval()
    out = {"torch_version": torch.__version__, "threads": torch.get_num_threads(),
           "parameters": sum(t.numel() for t in net.parameters())}
    d = max(1, a.size // 4)
    x = torch.rand(1, 1, d, a.size, a.size)
    if a.weights:
        manifest = load_octbench(net, a.weights)
        x = torch.from_numpy(np.fromfile(os.path.join(a.weights, "input.bin"), dtype="<f4")
                             .reshape(manifest["input_shape"]).copy())
        theirs = np.fromfile(os.path.join(a.weights, "output.bin"), dtype="<f4")
        with torch.no_grad():
            ours = net(x).numpy().ravel()
        out["max_abs_output_difference"] = float(np.abs(ours - theirs).max())

    out["eager_ms"] = time_passes(net, x, a.passes)
    out["frozen_ms"] = None
    if not a.no_frozen:
        try:
            with torch.no_grad():
                frozen = torch.jit.optimize_for_inference(torch.jit.freeze(torch.jit.script(net)))
            out["frozen_ms"] = time_passes(frozen, x, a.passes)
        except Exception as e:  # report, do not fail the eager figures
            out["frozen_error"] = f"{type(e).__name__}: {e}".splitlines()[0]

    if a.train_steps > 0:
        net.train()
        opt = torch.optim.Adam(net.parameters(), lr=1e-4)
        xb = torch.rand(a.batch, 1, d, a.size, a.size)
        yb = torch.rand(a.batch, 3)

        def step():
            opt.zero_grad()
            F.mse_loss(net(xb), yb).backward()
            opt.step()

        for _ in range(a.train_warmup):  # untimed: allocations, oneDNN primitives
            step()
        times = []
        for _ in range(a.train_steps):
            t0 = time.perf_counter()
            step()
            times.append(time.perf_counter() - t0)
        out["train_step_s"] = times
        out["train_samples_per_s"] = a.batch / statistics.median(times)
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()
