#!/usr/bin/env python3
"""Quickstart: the bundled model on a folder of photos, without and with Test3R.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/quickstart.py PHOTOS_DIR [OUT_DIR]

e.g. the NLE tower photos. Prints the time of each stage and the Test3R consistency, and writes
OUT_DIR/dust3r and OUT_DIR/test3r (scene.ply, scene.glb, cameras.json, viewer.html, ...).
"""

import sys
import time

import test3r


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    photos, out = sys.argv[1], sys.argv[2] if len(sys.argv) == 3 else "quickstart_out"
    start = time.perf_counter()
    model = test3r.Model()  # models/test3r_small, loaded once
    print(f"model: {model.num_parameters / 1e6:.1f}M parameters, "
          f"loaded in {time.perf_counter() - start:.2f} s")

    for name, ttt in (("dust3r", False), ("test3r", True)):
        model.clear_prompts()
        start = time.perf_counter()
        scene = test3r.reconstruct(model, photos, ttt=ttt, progress=True)
        total = time.perf_counter() - start
        stages = ", ".join(f"{k} {v:.2f} s" for k, v in scene.seconds.items() if v > 0)
        print(f"{name}: {len(scene.pts3d)} images in {total:.2f} s ({stages}); "
              f"final loss {scene.final_loss:.6f}")
        if scene.ttt_consistency:
            before, after = scene.ttt_consistency
            print(f"  Test3R consistency |X1 - X2|: {before:.5f} -> {after:.5f}")
        print("  focals (network pixels):", " ".join(f"{f:.1f}" for f in scene.focals))
        scene.export(f"{out}/{name}", overwrite=True)  # a rerun replaces its own outputs
        print(f"  wrote {out}/{name}/scene.ply (open {out}/{name}/viewer.html in a browser)")


if __name__ == "__main__":
    main()
