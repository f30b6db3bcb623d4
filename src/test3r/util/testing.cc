#include "test3r/util/testing.h"

#include <cstdlib>
#include <filesystem>
#include <random>

namespace fs = std::filesystem;

namespace test3r::testing {

std::string SharedDir() {
  std::string dir;
  if (const char* env = std::getenv("TEST3R_SHARED")) {
    dir = env;
  } else if (const char* src = std::getenv("TEST3R_SOURCE_DIR")) {
    dir = std::string(src) + "/../shared";
  } else {
    dir = "../shared";
  }
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return "";
  return fs::canonical(dir, ec).string();
}

std::string FixturesDir() {
  const std::string shared = SharedDir();
  if (shared.empty()) return "";
  std::error_code ec;
  const std::string dir = shared + "/fixtures";
  return fs::is_directory(dir, ec) ? dir : "";
}

std::string MakeTempDir(const std::string& prefix) {
  std::random_device rd;
  fs::path dir = fs::temp_directory_path() / (prefix + "_" + std::to_string(rd()));
  fs::create_directories(dir);
  return dir.string();
}

}  // namespace test3r::testing
