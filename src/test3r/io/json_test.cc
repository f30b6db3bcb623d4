#include "test3r/io/json.h"

#include <gtest/gtest.h>

#include <cmath>

#include "test3r/util/error.h"

namespace test3r::io {
namespace {

TEST(Json, ReadsPythonInfinityTokens) {
  auto j = ParseJsonWithInfinity(
      R"({"depth_mode": ["exp", -Infinity, Infinity], "s": "Infinity", "n": NaN})", "c");
  EXPECT_TRUE(std::isinf(j["depth_mode"][1].get<double>()));
  EXPECT_LT(j["depth_mode"][1].get<double>(), 0);
  EXPECT_GT(j["depth_mode"][2].get<double>(), 0);
  EXPECT_EQ(j["s"], "Infinity");  // strings are left alone
  EXPECT_TRUE(std::isnan(j["n"].get<double>()));
}

TEST(Json, RoundTripsNonFiniteNumbers) {
  nlohmann::json j = {{"m", {"exp", -INFINITY, INFINITY}}};
  const std::string text = DumpJsonWithInfinity(j, -1);
  EXPECT_EQ(text, R"({"m":["exp",-Infinity,Infinity]})");
  EXPECT_EQ(ParseJsonWithInfinity(text, "x")["m"][2].get<double>(), INFINITY);
}

TEST(Json, GarbageNamesTheFile) {
  try {
    ParseJsonWithInfinity("{oops", "dir/config.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("dir/config.json"), std::string::npos);
  }
}

}  // namespace
}  // namespace test3r::io
