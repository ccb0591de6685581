#!/usr/bin/env python3
"""Script a PyTorch pose network and save it for octbench's `torchscript` architecture.

  make_net.py inception3d --input 1,8,32,32 --outputs 6 --width 0.25 --out nets/inception3d.pt
  make_net.py convnext3d  --input 1,8,32,32 --outputs 6 --out nets/convnext3d.pt

--input is one input without the batch: channels, then the spatial sizes, as
the representation gives it (`octbench show --representation vol ...` prints
it; Vol at size 32 is 1,8,32,32). --outputs is the label split's outputs per
network: 6 for split 6d, 3 for 3d, 1 for 1d. Prints the parameter count and
checks the scripted module on a random input before it is saved.
"""
import argparse
import os
import sys

import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "..", "bench"))


def build(name, shape, outputs, width):
    if name == "inception3d":
        # the same network as octbench's built-in `inception` (residual links),
        # layer for layer: bench/reference_inception3d.py
        from reference_inception3d import Inception3D
        if len(shape) != 4:
            sys.exit("make_net.py: inception3d takes a volume input: C,D,H,W")
        return Inception3D(in_channels=shape[0], outputs=outputs, width=width)
    if name == "convnext3d":
        from convnext3d import ConvNeXt3D
        if len(shape) != 4:
            sys.exit("make_net.py: convnext3d takes a volume input: C,D,H,W")
        return ConvNeXt3D(shape, outputs)
    sys.exit(f"make_net.py: unknown network '{name}' (inception3d, convnext3d)")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("net", help="inception3d | convnext3d")
    p.add_argument("--input", required=True, help="C,D,H,W of one input (no batch)")
    p.add_argument("--outputs", type=int, required=True, help="6 (split 6d), 3 (3d) or 1 (1d)")
    p.add_argument("--width", type=float, default=1.0, help="inception3d: width multiplier")
    p.add_argument("--out", required=True, help="the .pt file to write")
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()
    shape = [int(v) for v in a.input.split(",")]
    torch.manual_seed(a.seed)
    net = build(a.net, shape, a.outputs, a.width)
    scripted = torch.jit.script(net)
    with torch.no_grad():
        y = scripted.eval()(torch.rand(2, *shape))
    if tuple(y.shape) != (2, a.outputs):
        sys.exit(f"make_net.py: the scripted module returns {tuple(y.shape)}, not (2, {a.outputs})")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    scripted.train()
    torch.jit.save(scripted, a.out)
    params = sum(t.numel() for t in net.parameters())
    print(f"{a.out}: {a.net}, input {shape}, {a.outputs} outputs, {params} parameters")


if __name__ == "__main__":
    main()
