#!/usr/bin/env python3
"""The TSDF mesh (`reconstruct --mesh`) against the point cloud on held-out synthetic scenes.

For each scene (7-Scenes layout, as `test3r synth` writes it): the ground-truth cameras go in as
known cameras (`--poses`), so prediction and ground truth share one frame and scale and only the
network's depth differs; then `test3r metrics` (ICP, Acc / Comp / NC) scores scene.ply and the
mesh's vertices against the ground-truth cloud (every view's depth back-projected), and a constant
depth's cloud through the same cameras gives the trivial baseline.

Usage: scripts/mesh_study.py [--t3r build/test3r] [--root data/val_in_domain] [--scenes 3]
                             [--views 4] [--out out/mesh_study] [--weights models/test3r_small]
Prints one table row per cloud and scene, then the means; writes results.json in --out.
"""
import argparse
import json
import pathlib
import subprocess
import sys

import cv2
import numpy as np


def read_view(stem):
    k = np.loadtxt(str(stem) + ".intrinsics.txt")
    pose = np.loadtxt(str(stem) + ".pose.txt")
    depth = cv2.imread(str(stem) + ".depth.proj.png", cv2.IMREAD_UNCHANGED).astype(np.float64)
    depth[depth == 65535] = 0
    return k, pose, depth / 1000.0


def backproject(k, pose, depth):
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    valid = depth > 0
    z = depth[valid]
    x = (u[valid] - k[0, 2]) / k[0, 0] * z
    y = (v[valid] - k[1, 2]) / k[1, 1] * z
    cam = np.stack([x, y, z], 1)
    return cam @ pose[:3, :3].T + pose[:3, 3]


def write_ply(path, xyz):
    xyz = np.ascontiguousarray(xyz, dtype="<f4")
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex %d\n"
              "property float x\nproperty float y\nproperty float z\nend_header\n" % len(xyz))
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(xyz.tobytes())


def cameras_json(views, paths):
    images = []
    for i, ((k, pose, depth), path) in enumerate(zip(views, paths)):
        h, w = depth.shape
        images.append({"index": i, "path": str(path), "width": w, "height": h,
                       "focal": k[0, 0], "principal_point": [k[0, 2], k[1, 2]],
                       "K": k.tolist(), "cam_to_world": pose.tolist()})
    return {"format": "test3r-cameras", "version": 1, "num_images": len(images), "images": images}


def metrics(t3r, pred, gt, out):
    subprocess.run([t3r, "metrics", "--pred", pred, "--gt", gt, "--json", out], check=True,
                   stdout=subprocess.DEVNULL)
    return json.load(open(out))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t3r", default="build/test3r")
    ap.add_argument("--root", default="data/val_in_domain")
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--views", type=int, default=4)
    ap.add_argument("--out", default="out/mesh_study")
    ap.add_argument("--weights", default="models/test3r_small")
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for scene in sorted(pathlib.Path(a.root).glob("scene_*"))[:a.scenes]:
        stems = sorted(p.with_name(p.name[:-len(".color.png")])
                       for p in (scene / "seq-01").glob("*.color.png"))[:a.views]
        views = [read_view(s) for s in stems]
        paths = [str(s) + ".color.png" for s in stems]
        d = out / scene.name
        d.mkdir(exist_ok=True)
        json.dump(cameras_json(views, paths), open(d / "gt_cameras.json", "w"))
        write_ply(d / "gt.ply", np.concatenate([backproject(*v) for v in views]))
        median = np.median(np.concatenate([v[2][v[2] > 0] for v in views]))
        write_ply(d / "constant.ply", np.concatenate(
            [backproject(k, pose, np.where(depth > 0, median, 0)) for k, pose, depth in views]))
        rec = d / "rec"
        subprocess.run([a.t3r, "reconstruct", "--weights", a.weights, *paths, "--poses", str(d / "gt_cameras.json"),
                        "--mesh", "--out", str(rec), "--overwrite", "--threads", "2",
                        "--dtype", "fp32", "--no-viewer"], check=True, stdout=subprocess.DEVNULL)
        for name, pred in [("constant depth", d / "constant.ply"), ("points", rec / "scene.ply"),
                           ("mesh", rec / "mesh.ply")]:
            m = metrics(a.t3r, str(pred), str(d / "gt.ply"), str(d / (name.split()[0] + ".json")))
            rows.append({"scene": scene.name, "cloud": name,
                         **{k: m[k] for k in ("acc", "comp", "nc", "acc_med", "comp_med")}})
    print("%-10s %-15s %8s %8s %8s %8s %8s" % ("scene", "cloud", "Acc", "Acc-med", "Comp",
                                               "Comp-med", "NC"))
    for r in rows:
        print("%-10s %-15s %8.4f %8.4f %8.4f %8.4f %8.4f" % (
            r["scene"], r["cloud"], r["acc"], r["acc_med"], r["comp"], r["comp_med"], r["nc"]))
    for name in ("constant depth", "points", "mesh"):
        sel = [r for r in rows if r["cloud"] == name]
        print("%-10s %-15s %8.4f %8.4f %8.4f %8.4f %8.4f" % (
            "mean", name, *[np.mean([r[k] for r in sel])
                            for k in ("acc", "acc_med", "comp", "comp_med", "nc")]))
    json.dump(rows, open(out / "results.json", "w"), indent=1)


if __name__ == "__main__":
    sys.exit(main())
