#!/usr/bin/env python3
"""Checks an `octbench export` file in a Python process with no octbench: its
poses on the volumes of an .npz folder against `octbench evaluate`'s
predictions.csv, to 1e-5 (mm and degrees). Exit 0 when they agree.

  check_export.py MODEL.pt NPZ_DIR PREDICTIONS.csv [--volumes 20] [--onnx OUT.onnx]
"""
import argparse
import csv
import glob
import json
import os
import sys

import numpy as np
import torch


def main():
    p = argparse.ArgumentParser()
    p.add_argument("model")
    p.add_argument("npz_dir")
    p.add_argument("predictions")
    p.add_argument("--volumes", type=int, default=20)
    p.add_argument("--tolerance", type=float, default=1e-5)
    p.add_argument("--onnx", help="also export network 0 to ONNX here and check it")
    a = p.parse_args()

    extra = {"octbench.json": "", "method.json": "", "metrics.json": ""}
    model = torch.jit.load(a.model, _extra_files=extra)
    info = json.loads(extra["octbench.json"])
    for key in ("octbench_version", "input", "output", "dataset", "label_max"):
        if key not in info:
            sys.exit(f"check_export: octbench.json lacks '{key}'")
    if not json.loads(extra["method.json"]).get("method"):
        sys.exit("check_export: method.json lacks 'method'")
    if "training" not in json.loads(extra["metrics.json"]):
        sys.exit("check_export: metrics.json lacks the training record")

    files = sorted(glob.glob(os.path.join(a.npz_dir, "*.npz")))  # the import's order
    cols = ["t_x_mm", "t_y_mm", "t_z_mm", "theta_x_deg", "theta_y_deg", "theta_z_deg"]
    with open(a.predictions) as f:
        rows = list(csv.DictReader(f))[: a.volumes]
    if len(rows) < min(a.volumes, 1):
        sys.exit("check_export: no predictions")
    volumes = torch.from_numpy(np.stack([np.load(files[int(r["index"])])["data"] for r in rows]))
    want = np.array([[float(r["pred_" + c]) for c in cols] for r in rows])
    with torch.no_grad():
        got = model(volumes).numpy()
        one = model(volumes[0]).numpy()  # one volume, unbatched
    diff = np.abs(got - want).max()
    print(f"check_export: {len(rows)} volumes, largest |difference| {diff:.3g} "
          f"(mm and degrees; predictions.csv has 6 decimals)")
    if got.shape != (len(rows), 6) or one.shape != (1, 6) or diff > a.tolerance:
        sys.exit(f"check_export: poses differ by {diff} > {a.tolerance}")
    if np.abs(one[0] - got[0]).max() > a.tolerance:
        sys.exit("check_export: the unbatched volume's pose differs from the batch's")
    try:
        model(volumes.float())
        sys.exit("check_export: a float input was not refused")
    except Exception as e:  # torch.jit.Error
        if "uint8" not in str(e):
            raise

    if a.onnx:
        x = torch.zeros([1] + list(model.mean.shape))
        torch.onnx.export(model.network_0, (x,), a.onnx, opset_version=16, input_names=["x"],
                          output_names=["y"], dynamic_axes={"x": {0: "n"}, "y": {0: "n"}})
        try:
            import onnx
        except ImportError:
            print("check_export: python3-onnx is missing: wrote the ONNX file, not checked")
            return
        onnx.checker.check_model(onnx.load(a.onnx))
        print(f"check_export: network 0 as ONNX passes onnx.checker ({a.onnx})")


if __name__ == "__main__":
    main()
