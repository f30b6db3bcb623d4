#include "test3r/util/finite.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <limits>

#include "test3r/util/error.h"

namespace test3r {
namespace {

std::string ErrorOf(void (*check)(const at::Tensor&, const std::string&), const at::Tensor& t) {
  try {
    check(t, "pairs.safetensors: tensor pred1.conf");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Finite, NamesTheTensorAndTheFirstBadIndex) {
  at::Tensor t = torch::ones({2, 3, 4});
  EXPECT_EQ(ErrorOf(CheckFinite, t), "");
  EXPECT_EQ(ErrorOf(CheckPositive, t), "");
  t[1][2][0] = std::numeric_limits<float>::infinity();
  t[1][2][3] = std::nanf("");
  EXPECT_EQ(ErrorOf(CheckFinite, t),
            "pairs.safetensors: tensor pred1.conf: non-finite value inf at index [1, 2, 0]");
  at::Tensor c = torch::ones({3, 2}, torch::kBFloat16);
  c[2][1] = -1;
  EXPECT_EQ(ErrorOf(CheckFinite, c), "");
  EXPECT_EQ(ErrorOf(CheckPositive, c),
            "pairs.safetensors: tensor pred1.conf: value -1 at index [2, 1] is not positive");
  EXPECT_EQ(ErrorOf(CheckFinite, torch::zeros({3}, torch::kLong)), "");
  EXPECT_EQ(ErrorOf(CheckFinite, at::Tensor()), "");
}

}  // namespace
}  // namespace test3r
