#pragma once

// Tiny datasets written in the real on-disk formats, for the loader and runner tests.

#include <string>

namespace test3r::eval::testing {

// ROOT/chess/TestSplit.txt ("sequence1", "sequence3"), seq-01 and seq-03 with `frames` colour
// files of which only the keyframes (every 200th) are real 640x480 images; depth.proj.png with
// 65535 and > 10 m codes in the top-left corner.
void WriteSevenScenes(const std::string& root, int frames);

// ROOT/kitchen/{images/img<i>.png, depth/depth<i>.png, poses.txt} with `frames` frames; frame 1's
// pose is nan.
void WriteNrgbd(const std::string& root, int frames);

// ROOT/scan1/{images/NNNNNNNN.png (160x120), gt_depths/NNNNNNNN.pfm (mm, one inf)} for 4 views
// and ROOT/dtu.robustmvd.mvd.pickle with samples scan1/key000000 (views 0, 2, 1, 3) and
// scan1/key000002 (views 2, 0, 1), written with rmvd's classes and numpy arrays.
void WriteDtu(const std::string& root);

// ROOT/courtyard/{images/dslr_images/DSC_000N.JPG (96x64), ground_truth_depth/dslr_images/
// DSC_000N.JPG (raw float32 metres)} for 3 views and ROOT/eth3d.robustmvd.mvd.pickle with one
// sample courtyard/key000001.
void WriteEth3d(const std::string& root);

// The ground-truth depth the writers use at original pixel (x, y) of DTU / ETH3D key views.
double DtuDepthMm(double x, double y);
double Eth3dDepth(double x, double y);

}  // namespace test3r::eval::testing
