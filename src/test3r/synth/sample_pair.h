#pragma once

#include <string>
#include <vector>

namespace test3r::synth {

// Two photos of a textured plane (a homography apart), view1.png and view2.png in `out_dir`
// (created), written atomically: enough for a smoke run of `infer` without any dataset. Returns
// their paths.
std::vector<std::string> WriteSamplePair(const std::string& out_dir);

}  // namespace test3r::synth
