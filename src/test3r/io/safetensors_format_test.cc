#include "test3r/io/safetensors_format.h"

#include <gtest/gtest.h>

#include "test3r/util/error.h"

namespace test3r::io {
namespace {

std::string WithHeader(const std::string& json, const std::string& data) {
  std::string out(8, '\0');
  const uint64_t n = json.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  return out + json + data;
}

// Parses and returns the error message ("" when it parsed).
std::string ErrorOf(const std::string& bytes) {
  try {
    ParseSafetensorsHeader(bytes.data(), bytes.size(), "bad.safetensors");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

void ExpectOneLineError(const std::string& bytes, const std::string& fragment) {
  const std::string msg = ErrorOf(bytes);
  ASSERT_FALSE(msg.empty()) << "expected an error containing '" << fragment << "'";
  EXPECT_NE(msg.find("bad.safetensors"), std::string::npos) << msg;
  EXPECT_NE(msg.find(fragment), std::string::npos) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
}

TEST(SafetensorsFormat, ParsesAValidHeader) {
  const std::string bytes = WithHeader(
      R"({"b":{"dtype":"F16","shape":[2],"data_offsets":[8,12]},"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"__metadata__":{"k":"v"}})",
      std::string(12, 'x'));
  SafetensorsHeader h = ParseSafetensorsHeader(bytes.data(), bytes.size(), "ok");
  ASSERT_EQ(h.tensors.size(), 2u);
  EXPECT_EQ(h.tensors[0].name, "a");
  EXPECT_EQ(h.tensors[1].dtype, DType::kF16);
  EXPECT_EQ(h.metadata.at("k"), "v");
}

TEST(SafetensorsFormat, RoundTripsBuiltHeaders) {
  std::vector<TensorEntry> entries{{"w", DType::kF32, {2, 3}, 0, 0},
                                   {"b", DType::kBF16, {3}, 0, 0}};
  const std::string header = BuildSafetensorsHeader(entries, {{"variant", "deep"}});
  EXPECT_EQ(header.size() % 8, 0u);
  const std::string bytes = header + std::string(24 + 6, '\0');
  SafetensorsHeader h = ParseSafetensorsHeader(bytes.data(), bytes.size(), "rt");
  ASSERT_EQ(h.tensors.size(), 2u);
  EXPECT_EQ(h.tensors[1].name, "w");
  EXPECT_EQ(h.tensors[1].shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(h.metadata.at("variant"), "deep");
}

TEST(SafetensorsFormat, TruncatedFile) {
  ExpectOneLineError(std::string("\x10\0\0", 3), "shorter than");
}

TEST(SafetensorsFormat, HeaderLengthPastEndOfFile) {
  std::string bytes =
      WithHeader(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})", "xxxx");
  bytes[0] = static_cast<char>(0xff);
  bytes[1] = static_cast<char>(0xff);
  ExpectOneLineError(bytes, "runs past the end");
}

TEST(SafetensorsFormat, GarbageJson) {
  ExpectOneLineError(WithHeader("{not json!", ""), "not valid JSON");
}

TEST(SafetensorsFormat, WrongDType) {
  ExpectOneLineError(
      WithHeader(R"({"t":{"dtype":"I64","shape":[1],"data_offsets":[0,8]}})", std::string(8, 'x')),
      "'t' has unsupported dtype");
}

TEST(SafetensorsFormat, ShapeOffsetMismatch) {
  ExpectOneLineError(
      WithHeader(R"({"t":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", std::string(8, 'x')),
      "'t' holds 8 bytes but its shape and dtype need 12");
}

TEST(SafetensorsFormat, OffsetsOutsideDataArea) {
  ExpectOneLineError(
      WithHeader(R"({"t":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})", std::string(8, 'x')),
      "'t' data_offsets");
}

TEST(SafetensorsFormat, OverlappingTensors) {
  ExpectOneLineError(
      WithHeader(
          R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
          std::string(12, 'x')),
      "overlap");
}

TEST(SafetensorsFormat, NegativeDimension) {
  ExpectOneLineError(
      WithHeader(R"({"t":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}})", "xxxx"),
      "invalid dimension");
}

}  // namespace
}  // namespace test3r::io
