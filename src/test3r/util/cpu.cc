#include "test3r/util/cpu.h"

#include <fstream>
#include <sstream>

namespace test3r {

std::string CpuInfo::Flags() const {
  std::string out;
  for (const auto& [present, name] : {std::pair{avx2, "avx2"},
                                      {avx512f, "avx512f"},
                                      {avx512_bf16, "avx512_bf16"},
                                      {amx_bf16, "amx_bf16"}}) {
    if (!present) continue;
    if (!out.empty()) out += ' ';
    out += name;
  }
  return out.empty() ? "none" : out;
}

CpuInfo ParseCpuInfo(const std::string& text) {
  CpuInfo info;
  bool have_model = false, have_flags = false;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line) && !(have_model && have_flags)) {
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string key = line.substr(0, colon);
    key.erase(key.find_last_not_of(" \t") + 1);
    const std::string value = colon + 2 <= line.size() ? line.substr(colon + 2) : "";
    if (key == "model name" && !have_model) {
      info.model = value;
      have_model = true;
    } else if (key == "flags" && !have_flags) {
      std::istringstream words(value);
      std::string flag;
      while (words >> flag) {
        info.avx2 |= flag == "avx2";
        info.avx512f |= flag == "avx512f";
        info.avx512_bf16 |= flag == "avx512_bf16";
        info.amx_bf16 |= flag == "amx_bf16";
      }
      have_flags = true;
    }
  }
  return info;
}

const CpuInfo& HostCpu() {
  static const CpuInfo info = [] {
    std::ifstream in("/proc/cpuinfo");
    std::stringstream text;
    text << in.rdbuf();
    return ParseCpuInfo(text.str());
  }();
  return info;
}

}  // namespace test3r
