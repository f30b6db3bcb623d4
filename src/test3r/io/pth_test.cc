#include "test3r/io/pth.h"

#include <caffe2/serialize/inline_container.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "test3r/io/json.h"
#include "test3r/io/safetensors.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace test3r::io {
namespace {

namespace fs = std::filesystem;

bool BitwiseEqual(const at::Tensor& a, const at::Tensor& b) {
  if (a.scalar_type() != b.scalar_type() || a.sizes() != b.sizes()) return false;
  const at::Tensor ca = a.contiguous();
  const at::Tensor cb = b.contiguous();
  return std::memcmp(ca.data_ptr(), cb.data_ptr(), ca.nbytes()) == 0;
}

// Protocol-2 pickle writer for the few shapes torch.save produces.
class PickleWriter {
 public:
  PickleWriter() { Op(0x80).Op(2); }
  PickleWriter& Op(uint8_t op) {
    s_.push_back(static_cast<char>(op));
    return *this;
  }
  PickleWriter& Str(const std::string& t) {
    Op('X');
    for (int i = 0; i < 4; ++i) s_.push_back(static_cast<char>((t.size() >> (8 * i)) & 0xff));
    s_ += t;
    return *this;
  }
  PickleWriter& Int(int64_t v) {
    Op(0x8a).Op(8);  // LONG1, 8 bytes
    for (int i = 0; i < 8; ++i)
      s_.push_back(static_cast<char>((static_cast<uint64_t>(v) >> (8 * i)) & 0xff));
    return *this;
  }
  PickleWriter& Global(const std::string& module, const std::string& name) {
    Op('c');
    s_ += module + "\n" + name + "\n";
    return *this;
  }
  PickleWriter& Mark() { return Op('('); }
  PickleWriter& Tuple() { return Op('t'); }
  PickleWriter& Ints(const std::vector<int64_t>& v) {
    Mark();
    for (int64_t x : v) Int(x);
    return Tuple();
  }
  // torch._utils.<fn>(PID(('storage', torch.<cls>, key, 'cpu', numel)), offset, size, stride,
  // False, OrderedDict())
  PickleWriter& Tensor(const std::string& cls, const std::string& key, int64_t numel,
                       int64_t offset, const std::vector<int64_t>& size,
                       const std::vector<int64_t>& stride,
                       const std::string& fn = "_rebuild_tensor_v2") {
    Global("torch._utils", fn).Mark();
    Mark().Str("storage").Global("torch", cls).Str(key).Str("cpu").Int(numel).Tuple().Op('Q');
    Int(offset).Ints(size).Ints(stride).Op(0x89);
    Global("collections", "OrderedDict").Op(')').Op('R');
    return Tuple().Op('R');
  }
  // argparse.Namespace(model=...)
  PickleWriter& Namespace(const std::string& model) {
    Global("argparse", "Namespace").Op(')').Op(0x81).Op('}').Mark();
    Str("model").Str(model).Str("lr").Int(1).Op('u');
    return Op('b');
  }
  const std::string& str() const { return s_; }

 private:
  std::string s_;
};

template <typename T>
std::string RawBytes(const std::vector<T>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

class PthTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test3r::testing::MakeTempDir("test3r_pth"); }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  std::string Write(const std::string& name, const std::string& pickle,
                    const std::map<std::string, std::string>& records) {
    const std::string path = dir_ + "/" + name + ".pth";
    caffe2::serialize::PyTorchStreamWriter writer(path);
    if (!pickle.empty()) writer.writeRecord("data.pkl", pickle.data(), pickle.size());
    for (const auto& [record, bytes] : records) {
      writer.writeRecord(record, bytes.data(), bytes.size());
    }
    writer.writeEndOfFile();
    return path;
  }

  // Expects a one-line Error naming the file and containing all of `parts`.
  void ExpectError(const std::string& path, const std::vector<std::string>& parts) {
    try {
      LoadPth(path);
      ADD_FAILURE() << "no error for " << path;
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(path), std::string::npos) << msg;
      for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << msg;
      EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    }
  }

  std::string dir_;
};

TEST_F(PthTest, SharedStoragesDtypesAndNesting) {
  PickleWriter p;
  p.Op('}').Mark();
  p.Str("args").Namespace("Net(a=1)");
  p.Str("model").Global("collections", "OrderedDict").Op(')').Op('R').Mark();
  p.Str("a").Tensor("FloatStorage", "0", 6, 0, {2, 3}, {3, 1});
  p.Str("a_t").Tensor("FloatStorage", "0", 6, 0, {3, 2}, {1, 3});
  p.Str("tail").Tensor("FloatStorage", "0", 6, 4, {2}, {1});
  p.Str("half").Tensor("HalfStorage", "1", 2, 0, {2}, {1});
  p.Str("bf16").Tensor("BFloat16Storage", "2", 2, 0, {1, 2}, {2, 1});
  p.Str("f64").Tensor("DoubleStorage", "3", 1, 0, {}, {});
  p.Str("i64").Tensor("LongStorage", "4", 3, 2, {}, {});
  p.Str("empty").Tensor("FloatStorage", "6", 0, 0, {0, 3}, {3, 1});
  p.Str("param").Global("torch._utils", "_rebuild_parameter").Mark();
  p.Tensor("FloatStorage", "0", 6, 1, {2}, {2}).Op(0x88).Global("collections", "OrderedDict");
  p.Op(')').Op('R').Tuple().Op('R');
  p.Str("not_a_tensor").Int(5);
  p.Op('u');
  // OrderedDict state, as state_dict() carries _metadata
  p.Op('}').Str("_metadata").Op('}').Op('s').Op('b');
  // an optimizer whose tensors reference a storage that is not even in the archive: never read
  p.Str("optimizer").Op('}').Str("state").Op(']').Tensor("FloatStorage", "99", 4, 0, {4}, {1});
  p.Op('a').Op('s');
  p.Str("epoch").Int(3).Op('u').Op('.');

  const std::vector<float> f = {0, 1, 2, 3, 4, 5};
  const std::vector<uint16_t> half = {0x3c00, 0xc000};  // 1, -2
  const std::vector<uint16_t> bf16 = {0x3f80, 0x4040};  // 1, 3
  const std::vector<double> f64 = {2.5};
  const std::vector<int64_t> i64 = {7, 8, -9};
  const std::string path = Write("nested", p.str(),
                                 {{"data/0", RawBytes(f)},
                                  {"data/1", RawBytes(half)},
                                  {"data/2", RawBytes(bf16)},
                                  {"data/3", RawBytes(f64)},
                                  {"data/4", RawBytes(i64)},
                                  {"data/6", ""}});
  const PthCheckpoint ck = LoadPth(path);
  EXPECT_EQ(ck.model_string, "Net(a=1)");
  std::set<std::string> names;
  for (const auto& [name, t] : ck.state_dict) names.insert(name);
  EXPECT_EQ(names, (std::set<std::string>{"a", "a_t", "tail", "half", "bf16", "f64", "i64", "empty",
                                          "param"}));
  const auto& sd = ck.state_dict;
  EXPECT_TRUE(torch::equal(sd.at("a"), torch::arange(6, torch::kFloat32).view({2, 3})));
  EXPECT_TRUE(torch::equal(sd.at("a_t"), torch::arange(6, torch::kFloat32).view({2, 3}).t()));
  EXPECT_EQ(sd.at("a_t").strides().vec(), (std::vector<int64_t>{1, 3}));
  EXPECT_TRUE(torch::equal(sd.at("tail"), torch::tensor({4.f, 5.f})));
  EXPECT_TRUE(torch::equal(sd.at("param"), torch::tensor({1.f, 3.f})));
  // One storage shared by every tensor of key "0".
  EXPECT_TRUE(sd.at("a").storage().is_alias_of(sd.at("a_t").storage()));
  EXPECT_TRUE(sd.at("a").storage().is_alias_of(sd.at("tail").storage()));
  EXPECT_TRUE(sd.at("a").storage().is_alias_of(sd.at("param").storage()));
  EXPECT_EQ(sd.at("tail").storage_offset(), 4);
  EXPECT_EQ(sd.at("half").scalar_type(), torch::kFloat16);
  EXPECT_TRUE(torch::equal(sd.at("half").to(torch::kFloat32), torch::tensor({1.f, -2.f})));
  EXPECT_EQ(sd.at("bf16").scalar_type(), torch::kBFloat16);
  EXPECT_TRUE(torch::equal(sd.at("bf16").to(torch::kFloat32), torch::tensor({{1.f, 3.f}})));
  EXPECT_EQ(sd.at("f64").scalar_type(), torch::kFloat64);
  EXPECT_EQ(sd.at("f64").dim(), 0);
  EXPECT_EQ(sd.at("f64").item<double>(), 2.5);
  EXPECT_EQ(sd.at("i64").scalar_type(), torch::kInt64);
  EXPECT_EQ(sd.at("i64").item<int64_t>(), -9);
  EXPECT_EQ(sd.at("empty").sizes().vec(), (std::vector<int64_t>{0, 3}));
}

TEST_F(PthTest, TopLevelStateDict) {
  PickleWriter p;
  p.Op('}').Mark().Str("w").Tensor("FloatStorage", "k", 2, 0, {2}, {1}).Op('u').Op('.');
  const std::vector<float> f = {1.5f, -1.f};
  const PthCheckpoint ck = LoadPth(Write("flat", p.str(), {{"data/k", RawBytes(f)}}));
  EXPECT_EQ(ck.model_string, "");
  ASSERT_EQ(ck.state_dict.size(), 1u);
  EXPECT_TRUE(torch::equal(ck.state_dict.at("w"), torch::tensor({1.5f, -1.f})));
}

TEST_F(PthTest, Errors) {
  const std::vector<float> f6 = {0, 1, 2, 3, 4, 5};
  auto one = [](const std::string& cls, const std::string& key, int64_t numel, int64_t offset,
                std::vector<int64_t> size, std::vector<int64_t> stride,
                const std::string& fn = "_rebuild_tensor_v2") {
    PickleWriter p;
    p.Op('}').Mark().Str("model").Op('}').Mark().Str("blk.w");
    p.Tensor(cls, key, numel, offset, size, stride, fn).Op('u').Op('u').Op('.');
    return p.str();
  };
  ExpectError(Write("missing", one("FloatStorage", "0", 6, 0, {6}, {1}), {}),
              {"tensor 'blk.w'", "missing storage record 'data/0'"});
  ExpectError(Write("oob1", one("FloatStorage", "0", 6, 0, {7}, {1}), {{"data/0", RawBytes(f6)}}),
              {"tensor 'blk.w'", "out of bounds"});
  ExpectError(Write("oob2", one("FloatStorage", "0", 6, 5, {2}, {1}), {{"data/0", RawBytes(f6)}}),
              {"tensor 'blk.w'", "out of bounds"});
  ExpectError(
      Write("oob3", one("FloatStorage", "0", 6, 0, {2, 3}, {4, 1}), {{"data/0", RawBytes(f6)}}),
      {"out of bounds"});
  ExpectError(Write("ovf", one("FloatStorage", "0", 6, 0, {3, 3}, {INT64_MAX / 2, 1}),
                    {{"data/0", RawBytes(f6)}}),
              {"overflow"});
  ExpectError(Write("neg", one("FloatStorage", "0", 6, 0, {2}, {-1}), {{"data/0", RawBytes(f6)}}),
              {"negative size or stride"});
  ExpectError(Write("short", one("FloatStorage", "0", 10, 0, {6}, {1}), {{"data/0", RawBytes(f6)}}),
              {"storage record 'data/0' has 24 bytes, 40 expected"});
  ExpectError(Write("qint", one("QInt8Storage", "0", 6, 0, {6}, {1}), {{"data/0", RawBytes(f6)}}),
              {"unsupported storage type torch.QInt8Storage"});
  ExpectError(Write("qtensor", one("FloatStorage", "0", 6, 0, {6}, {1}, "_rebuild_qtensor"),
                    {{"data/0", RawBytes(f6)}}),
              {"unsupported tensor kind torch._utils._rebuild_qtensor"});
  ExpectError(Write("nopkl", "", {{"data/0", RawBytes(f6)}}), {"no data.pkl"});
  ExpectError(Write("badpkl", std::string("\x80\x02}(", 4), {}), {"data.pkl", "pickle"});

  PickleWriter list_root;
  list_root.Op(']').Op('.');
  ExpectError(Write("list", list_root.str(), {}), {"not a dict"});
  PickleWriter no_sd;
  no_sd.Op('}').Str("epoch").Int(1).Op('s').Op('.');
  ExpectError(Write("nosd", no_sd.str(), {}), {"no 'model' state dict"});
  PickleWriter module;
  module.Op('}').Str("model").Global("dust3r.model", "AsymmetricCroCo3DStereo").Op(')').Op(0x81);
  module.Op('s').Op('.');
  ExpectError(Write("module", module.str(), {}), {"'model' is a object", "not a state dict"});
  PickleWriter two_types;
  two_types.Op('}').Mark().Str("a").Tensor("FloatStorage", "0", 6, 0, {6}, {1});
  two_types.Str("b").Tensor("HalfStorage", "0", 12, 0, {6}, {1}).Op('u').Op('.');
  ExpectError(Write("twotypes", two_types.str(), {{"data/0", RawBytes(f6)}}),
              {"used with two types"});

  const std::string text = dir_ + "/text.pth";
  std::ofstream(text) << "hello, this is not a zip\n";
  ExpectError(text, {"not a zip archive"});
  const std::string legacy = dir_ + "/legacy.pth";
  std::ofstream(legacy, std::ios::binary) << std::string("\x80\x02\x8a\x0a", 4) << "rest";
  ExpectError(legacy, {"legacy"});
  const std::string fake_zip = dir_ + "/fake.pth";
  std::ofstream(fake_zip, std::ios::binary) << "PK\x03\x04 garbage garbage garbage";
  ExpectError(fake_zip, {"not a readable torch.save archive"});
  ExpectError(dir_ + "/absent.pth", {"no such file"});
}

// The fixture checkpoint: same weights as model_small/model.safetensors, saved the official way.
TEST(PthFixture, MatchesSafetensorsAndConfig) {
  TEST3R_REQUIRE_FIXTURES();
  const std::string dir = test3r::testing::FixturesDir() + "/model_small";
  const PthCheckpoint ck = LoadPth(dir + "/checkpoint.pth");
  const TensorFile st = LoadSafetensors(dir + "/model.safetensors");

  // Names: the safetensors' names less the aliases (layer_rn.{k} for layer{k+1}_rn).
  const nlohmann::json aliases = nlohmann::json::parse(st.metadata.at("aliases"));
  ASSERT_EQ(aliases.size(), 8u);
  std::set<std::string> expected;
  for (const auto& [name, t] : st.tensors) {
    if (!aliases.contains(name)) expected.insert(name);
  }
  std::set<std::string> got;
  for (const auto& [name, t] : ck.state_dict) got.insert(name);
  EXPECT_EQ(got, expected);
  EXPECT_EQ(got.size(), 749u);
  EXPECT_EQ(got.count("downstream_head1.dpt.scratch.layer1_rn.weight"), 1u);
  EXPECT_EQ(got.count("mask_token"), 1u);

  for (const auto& [name, t] : ck.state_dict) {
    ASSERT_TRUE(st.has(name)) << name;
    EXPECT_EQ(t.scalar_type(), torch::kFloat32) << name;
    EXPECT_TRUE(t.is_contiguous()) << name;
    EXPECT_TRUE(BitwiseEqual(t, st.at(name))) << name;
  }
  for (const auto& [alias, target] : aliases.items()) {
    ASSERT_EQ(ck.state_dict.count(target.get<std::string>()), 1u) << target;
    EXPECT_TRUE(BitwiseEqual(ck.state_dict.at(target.get<std::string>()), st.at(alias))) << alias;
  }

  // The model string in the official form (model/weights_test.cc checks its rewrite).
  EXPECT_EQ(ck.model_string.rfind("AsymmetricCroCo3DStereo(", 0), 0u) << ck.model_string;
  EXPECT_NE(ck.model_string.find("ManyAR_PatchEmbed"), std::string::npos);
  EXPECT_EQ(ck.model_string.find("landscape_only"), std::string::npos);
}

}  // namespace
}  // namespace test3r::io
