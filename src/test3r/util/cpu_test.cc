#include "test3r/util/cpu.h"

#include <gtest/gtest.h>

namespace test3r {
namespace {

TEST(CpuInfo, ReadsTheModelAndTheBf16Flags) {
  const CpuInfo amx = ParseCpuInfo(
      "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R) Xeon(R) Platinum 8488C\n"
      "flags\t\t: fpu avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n\nprocessor\t: 1\n"
      "model name\t: other\nflags\t\t: fpu\n");
  EXPECT_EQ(amx.model, "Intel(R) Xeon(R) Platinum 8488C");
  EXPECT_TRUE(amx.NativeBf16());
  EXPECT_EQ(amx.Flags(), "avx2 avx512f avx512_bf16 amx_bf16");
  const CpuInfo avx2 = ParseCpuInfo("model name\t: AMD EPYC\nflags\t\t: fpu avx2 avx512_bf16x\n");
  EXPECT_EQ(avx2.model, "AMD EPYC");
  EXPECT_FALSE(avx2.NativeBf16());
  EXPECT_EQ(avx2.Flags(), "avx2");
  EXPECT_EQ(ParseCpuInfo("").Flags(), "none");
  EXPECT_FALSE(HostCpu().model.empty());
}

}  // namespace
}  // namespace test3r
