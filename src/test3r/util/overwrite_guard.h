#pragma once

// Outputs that would destroy inputs: `reconstruct --save-pairs photo.png` or `tune --weights D
// --out D/model.safetensors` must fail before any work, not overwrite what the run just read.

#include <string>
#include <vector>

namespace test3r {

// Error naming `what` and `output` when `output` is the same file as one of `inputs`, compared by
// real path (symlinks, "./" and "../" spellings and hard links all count). Inputs that do not
// exist are ignored; a directory among `inputs` stands for itself only.
void CheckNotAnInput(const std::string& output, const std::vector<std::string>& inputs,
                     const std::string& what);

}  // namespace test3r
