#include "test3r/io/python_literal.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "test3r/util/error.h"

namespace test3r::io {
namespace {

using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();

const char* kDust3rLarge =
    "AsymmetricCroCo3DStereo(pos_embed='RoPE100', patch_embed_cls='ManyAR_PatchEmbed', "
    "img_size=(512, 512), head_type='dpt', output_mode='pts3d', depth_mode=('exp', -inf, inf), "
    "conf_mode=('exp', 1, inf), enc_embed_dim=1024, enc_depth=24, enc_num_heads=16, "
    "dec_embed_dim=768, dec_depth=12, dec_num_heads=12)";

const char* kMast3r =
    "AsymmetricMASt3R(enc_depth=24, dec_depth=12, enc_embed_dim=1024, dec_embed_dim=768, "
    "enc_num_heads=16, dec_num_heads=12, pos_embed='RoPE100',patch_embed_cls='PatchEmbedDust3R', "
    "img_size=(512,512), head_type='catmlp+dpt', output_mode='pts3d+desc24', "
    "depth_mode=('exp', -inf, inf), conf_mode=('exp', 1, inf), landscape_only=False, "
    "two_confs=True, desc_conf_mode=('exp', 0, inf), desc_mode=('norm'))";

void ExpectLiteralError(const std::string& text, const std::string& what) {
  try {
    const json j = ParsePythonLiteral(text);
    ADD_FAILURE() << "no error for '" << text << "', got " << j.dump();
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
}

void ExpectModelError(const std::string& text, const std::string& what) {
  try {
    const json j = ParseModelString(text);
    ADD_FAILURE() << "no error for '" << text << "', got " << j.dump();
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
    EXPECT_NE(msg.find("model string"), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
}

TEST(PythonLiteral, Scalars) {
  EXPECT_EQ(ParsePythonLiteral("42"), json(42));
  EXPECT_TRUE(ParsePythonLiteral("42").is_number_integer());
  EXPECT_EQ(ParsePythonLiteral("-7"), json(-7));
  EXPECT_EQ(ParsePythonLiteral("+7"), json(7));
  EXPECT_EQ(ParsePythonLiteral("1_000"), json(1000));
  EXPECT_EQ(ParsePythonLiteral("0x1F"), json(31));
  EXPECT_EQ(ParsePythonLiteral("0o17"), json(15));
  EXPECT_EQ(ParsePythonLiteral("0b101"), json(5));
  EXPECT_TRUE(ParsePythonLiteral("1.").is_number_float());
  EXPECT_DOUBLE_EQ(ParsePythonLiteral("1.").get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(ParsePythonLiteral(".5").get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(ParsePythonLiteral("1e-6").get<double>(), 1e-6);
  EXPECT_DOUBLE_EQ(ParsePythonLiteral("-2.5E+3").get<double>(), -2500.0);
  EXPECT_DOUBLE_EQ(ParsePythonLiteral("123456789012345678901234").get<double>(),
                   1.2345678901234568e23);
  EXPECT_EQ(ParsePythonLiteral("inf").get<double>(), kInf);
  EXPECT_EQ(ParsePythonLiteral("-inf").get<double>(), -kInf);
  EXPECT_EQ(ParsePythonLiteral("math.inf").get<double>(), kInf);
  EXPECT_TRUE(std::isnan(ParsePythonLiteral("nan").get<double>()));
  EXPECT_EQ(ParsePythonLiteral("True"), json(true));
  EXPECT_EQ(ParsePythonLiteral("False"), json(false));
  EXPECT_TRUE(ParsePythonLiteral(" None ").is_null());
}

TEST(PythonLiteral, Strings) {
  EXPECT_EQ(ParsePythonLiteral("'abc'"), json("abc"));
  EXPECT_EQ(ParsePythonLiteral("\"it's\""), json("it's"));
  EXPECT_EQ(ParsePythonLiteral("'a\\'b\\\\c\\n'"), json("a'b\\c\n"));
  EXPECT_EQ(ParsePythonLiteral("'\\x41\\u00e9\\101'"), json("A\xc3\xa9"
                                                            "A"));
  EXPECT_EQ(ParsePythonLiteral("'a' \"b\""), json("ab"));
  EXPECT_EQ(ParsePythonLiteral("r'\\d'"), json("\\d"));
  EXPECT_EQ(ParsePythonLiteral("'\\q'"), json("\\q"));
  EXPECT_EQ(ParsePythonLiteral("''"), json(""));
}

TEST(PythonLiteral, Containers) {
  EXPECT_EQ(ParsePythonLiteral("(1, 2)"), json::array({1, 2}));
  EXPECT_EQ(ParsePythonLiteral("(1,)"), json::array({1}));
  EXPECT_EQ(ParsePythonLiteral("(1)"), json(1));
  EXPECT_EQ(ParsePythonLiteral("('norm')"), json("norm"));
  EXPECT_EQ(ParsePythonLiteral("()"), json::array());
  EXPECT_EQ(ParsePythonLiteral("[]"), json::array());
  EXPECT_EQ(ParsePythonLiteral("[1, [2, (3, 'x')], ]"), json::parse(R"([1, [2, [3, "x"]]])"));
  EXPECT_EQ(ParsePythonLiteral("{'a': 1, \"b\": (True, None), 'c': {}}"),
            json::parse(R"({"a": 1, "b": [true, null], "c": {}})"));
  const json mode = ParsePythonLiteral("('exp', -inf, inf)");
  ASSERT_EQ(mode.size(), 3u);
  EXPECT_EQ(mode[1].get<double>(), -kInf);
  EXPECT_EQ(mode[2].get<double>(), kInf);
}

TEST(PythonLiteral, Errors) {
  ExpectLiteralError("", "expected a value");
  ExpectLiteralError("'abc", "unterminated string");
  ExpectLiteralError("(1, 2", "expected ',' or ')'");
  ExpectLiteralError("(1 2)", "expected ',' or ')'");
  ExpectLiteralError("[1, 2)", "expected ',' or ']'");
  ExpectLiteralError("1 2", "unexpected text after the end");
  ExpectLiteralError("foo", "unsupported name 'foo'");
  ExpectLiteralError("partial(nn.LayerNorm, eps=1e-6)", "calls");
  ExpectLiteralError("1.2.3", "invalid number");
  ExpectLiteralError("12abc", "invalid number");
  ExpectLiteralError("0x", "invalid integer");
  ExpectLiteralError("-'a'", "unary sign");
  ExpectLiteralError("{1: 2}", "dict keys must be strings");
  ExpectLiteralError("'''doc'''", "triple-quoted");
  ExpectLiteralError("'\\u12'", "truncated");
  ExpectLiteralError("@", "unexpected character");
  ExpectLiteralError(std::string(100000, '('), "nesting too deep");
  ExpectLiteralError(std::string(100000, '-') + "1", "nesting too deep");
  ExpectLiteralError(std::string(100000, '['), "nesting too deep");
  // Found by fuzz/python_literal_fuzz.cc: raw non-UTF-8 bytes made a JSON string whose dump() in
  // an error message threw nlohmann's type_error instead of an Error.
  ExpectLiteralError("'Ro\x9f\x9fPE100'", "not valid UTF-8");
  ExpectLiteralError("'\xc0\x80'", "not valid UTF-8");       // overlong NUL
  ExpectLiteralError("'\xed\xa0\x80'", "not valid UTF-8");   // a surrogate
  ExpectLiteralError("'ab' '\xe2\x82'", "not valid UTF-8");  // truncated sequence
  EXPECT_EQ(ParsePythonLiteral("'\xe2\x82\xac \\xff'"), json("\xe2\x82\xac \xc3\xbf"));
}

TEST(ModelString, Dust3rLarge) {
  std::string cls;
  const json j = ParseModelString(kDust3rLarge, &cls);
  EXPECT_EQ(cls, "AsymmetricCroCo3DStereo");
  const json expected = {
      {"pos_embed", "RoPE100"},
      {"patch_embed_cls", "ManyAR_PatchEmbed"},
      {"img_size", {512, 512}},
      {"head_type", "dpt"},
      {"output_mode", "pts3d"},
      {"depth_mode", {"exp", -kInf, kInf}},
      {"conf_mode", {"exp", 1, kInf}},
      {"enc_embed_dim", 1024},
      {"enc_depth", 24},
      {"enc_num_heads", 16},
      {"dec_embed_dim", 768},
      {"dec_depth", 12},
      {"dec_num_heads", 12},
  };
  EXPECT_EQ(j, expected) << j.dump();
  EXPECT_TRUE(j["enc_depth"].is_number_integer());
  EXPECT_TRUE(j["conf_mode"][1].is_number_integer());
}

TEST(ModelString, Mast3r) {
  std::string cls;
  const json j = ParseModelString(kMast3r, &cls);
  EXPECT_EQ(cls, "AsymmetricMASt3R");
  EXPECT_EQ(j["head_type"], "catmlp+dpt");
  EXPECT_EQ(j["output_mode"], "pts3d+desc24");
  EXPECT_EQ(j["two_confs"], true);
  EXPECT_EQ(j["landscape_only"], false);
  EXPECT_EQ(j["desc_mode"], "norm");
  EXPECT_EQ(j["desc_conf_mode"], json({"exp", 0, kInf}));
  EXPECT_EQ(j["img_size"], json({512, 512}));
  EXPECT_EQ(j.size(), 17u);
}

TEST(ModelString, Forms) {
  std::string cls;
  EXPECT_EQ(ParseModelString("  Net ( ) ", &cls), json::object());
  EXPECT_EQ(cls, "Net");
  EXPECT_EQ(ParseModelString("models.dust3r.Net(a=1,\n  b='x',)", &cls),
            json({{"a", 1}, {"b", "x"}}));
  EXPECT_EQ(cls, "models.dust3r.Net");
  ExpectModelError("Net(1, a=2)", "positional arguments are not supported");
  ExpectModelError("Net(a=1, a=2)", "keyword argument 'a' repeated");
  ExpectModelError("Net(a==1)", "positional");
  ExpectModelError("Net(a=1", "expected ',' or ')'");
  ExpectModelError("Net(a=1) x", "unexpected text after the end");
  ExpectModelError("(a=1)", "expected a class name");
  ExpectModelError("Net", "expected '('");
  ExpectModelError("", "expected a class name");
}

}  // namespace
}  // namespace test3r::io
