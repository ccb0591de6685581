"""A small 3D ConvNeXt (Liu et al., "A ConvNet for the 2020s", CVPR 2022), an
architecture octbench does not have: a patchifying stem, stages of depthwise
7x7x7 convolutions with LayerNorm, an inverted bottleneck MLP with GELU and a
learnt layer scale, and LayerNorm + stride-2 convolutions between stages.
Scriptable with TorchScript (torch.jit.script)."""
from typing import List

import torch
import torch.nn as nn


class ChannelsLayerNorm(nn.Module):
    """LayerNorm over the channels of [N, C, D, H, W]."""

    def __init__(self, channels: int):
        super().__init__()
        self.norm = nn.LayerNorm(channels, eps=1e-6)

    def forward(self, x):
        return self.norm(x.permute(0, 2, 3, 4, 1)).permute(0, 4, 1, 2, 3)


class Block(nn.Module):
    def __init__(self, dim: int, layer_scale: float = 1e-6):
        super().__init__()
        self.dwconv = nn.Conv3d(dim, dim, 7, padding=3, groups=dim)
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.pwconv1 = nn.Linear(dim, 4 * dim)
        self.act = nn.GELU()
        self.pwconv2 = nn.Linear(4 * dim, dim)
        self.gamma = nn.Parameter(layer_scale * torch.ones(dim))

    def forward(self, x):
        y = self.dwconv(x).permute(0, 2, 3, 4, 1)
        y = self.pwconv2(self.act(self.pwconv1(self.norm(y))))
        return x + (self.gamma * y).permute(0, 4, 1, 2, 3)


def strides(extent: List[int], factor: int) -> List[int]:
    """Per-axis stride `factor`, or less where the extent is smaller."""
    return [max(1, min(factor, e)) for e in extent]


class ConvNeXt3D(nn.Module):
    def __init__(self, input_shape, outputs, dims=(24, 48, 96), depths=(2, 2, 2)):
        super().__init__()
        channels, extent = input_shape[0], list(input_shape[1:])
        s = strides(extent, 4)
        self.stem = nn.Sequential(nn.Conv3d(channels, dims[0], s, stride=s),
                                  ChannelsLayerNorm(dims[0]))
        extent = [e // k for e, k in zip(extent, s)]
        stages = []
        for i, (dim, depth) in enumerate(zip(dims, depths)):
            layers = []
            if i > 0:
                s = strides(extent, 2)
                layers += [ChannelsLayerNorm(dims[i - 1]), nn.Conv3d(dims[i - 1], dim, s, stride=s)]
                extent = [e // k for e, k in zip(extent, s)]
            layers += [Block(dim) for _ in range(depth)]
            stages.append(nn.Sequential(*layers))
        self.stages = nn.Sequential(*stages)
        self.norm = nn.LayerNorm(dims[-1], eps=1e-6)
        self.head = nn.Linear(dims[-1], outputs)

    def forward(self, x):
        x = self.stages(self.stem(x))
        return self.head(self.norm(x.mean(dim=(2, 3, 4))))
