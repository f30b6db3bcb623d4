#include "test3r/util/overwrite_guard.h"

#include <filesystem>
#include <system_error>

#include "test3r/util/error.h"

namespace test3r {

void CheckNotAnInput(const std::string& output, const std::vector<std::string>& inputs,
                     const std::string& what) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (output.empty() || !fs::exists(output, ec)) {
    // A file that does not exist yet cannot be an existing input; a missing input is not read.
    return;
  }
  for (const std::string& input : inputs) {
    if (input.empty()) continue;
    if (fs::equivalent(output, input, ec) && !ec)
      Fail(what, " ", output, ": is an input of this run (", input, "); refusing to overwrite it");
  }
}

}  // namespace test3r
