#pragma once

// The host CPU as benchmarks report it: its model name and the instruction-set flags that decide
// which matrix kernels oneDNN can use (bf16 runs several times the fp32 rate only with native
// bf16: AVX512-BF16 or AMX).

#include <string>

namespace test3r {

struct CpuInfo {
  std::string model = "unknown CPU";  // /proc/cpuinfo "model name"
  bool avx2 = false, avx512f = false, avx512_bf16 = false, amx_bf16 = false;

  bool NativeBf16() const { return avx512_bf16 || amx_bf16; }
  // "avx2 avx512f avx512_bf16 amx_bf16", the ones present ("none" when none is).
  std::string Flags() const;
};

// Parses /proc/cpuinfo's text (the first processor's entries).
CpuInfo ParseCpuInfo(const std::string& proc_cpuinfo);
// This machine's, read once.
const CpuInfo& HostCpu();

}  // namespace test3r
