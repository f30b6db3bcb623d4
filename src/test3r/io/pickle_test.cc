#include "test3r/io/pickle.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "test3r/util/error.h"

namespace test3r::io {
namespace {

// Builds pickle byte strings opcode by opcode (little helpers, no validation).
class Bytes {
 public:
  Bytes& Op(uint8_t op) {
    s_.push_back(static_cast<char>(op));
    return *this;
  }
  Bytes& Raw(const std::string& raw) {
    s_ += raw;
    return *this;
  }
  Bytes& LE(uint64_t v, int n) {
    for (int i = 0; i < n; ++i) s_.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
    return *this;
  }
  Bytes& Proto(int p) { return Op(0x80).LE(static_cast<uint64_t>(p), 1); }
  Bytes& Unicode(const std::string& t) { return Op('X').LE(t.size(), 4).Raw(t); }
  Bytes& Int1(int v) { return Op('K').LE(static_cast<uint64_t>(v), 1); }
  Bytes& Int4(int32_t v) { return Op('J').LE(static_cast<uint32_t>(v), 4); }
  Bytes& Global(const std::string& module, const std::string& name) {
    return Op('c').Raw(module + "\n" + name + "\n");
  }
  Bytes& Put(int i) { return Op('q').LE(static_cast<uint64_t>(i), 1); }
  Bytes& Get(int i) { return Op('h').LE(static_cast<uint64_t>(i), 1); }
  Bytes& BinFloat(double d) {
    Op('G');
    uint64_t u;
    std::memcpy(&u, &d, 8);
    for (int i = 7; i >= 0; --i) s_.push_back(static_cast<char>((u >> (8 * i)) & 0xff));
    return *this;
  }
  Bytes& Stop() { return Op('.'); }
  const std::string& str() const { return s_; }

 private:
  std::string s_;
};

Pickle Parse(const std::string& bytes, const UnpickleLimits& limits = UnpickleLimits()) {
  return Unpickle(bytes.data(), bytes.size(), "test.pkl", limits);
}

// Expects a one-line test3r::Error naming the source and containing `what`.
void ExpectError(const std::string& bytes, const std::string& what,
                 const UnpickleLimits& limits = UnpickleLimits()) {
  try {
    Parse(bytes, limits);
    ADD_FAILURE() << "no error, expected: " << what;
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("test.pkl"), std::string::npos) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
}

// The first tensor of the fixture checkpoint, as torch.save writes it (protocol 2).
std::string TorchLikePickle() {
  Bytes b;
  b.Proto(2).Op('}').Put(0).Op('(');
  b.Unicode("args").Put(1).Global("argparse", "Namespace").Put(2).Op(')').Op(0x81).Put(3);
  b.Op('}').Put(4).Op('(').Unicode("model").Put(5).Unicode("Net(a=1)").Put(6);
  b.Unicode("lr").BinFloat(1e-4).Op('u').Op('b');
  b.Get(5).Op('}').Put(10).Op('(');
  b.Unicode("w").Put(11).Global("torch._utils", "_rebuild_tensor_v2").Put(12).Op('(');
  b.Op('(').Unicode("storage").Put(13).Global("torch", "FloatStorage").Put(14);
  b.Unicode("0").Put(15).Unicode("cpu").Put(16).Int1(64).Op('t').Put(17).Op('Q');
  b.Int1(0).Int1(64).Op(0x85).Put(18).Int1(1).Op(0x85).Put(19).Op(0x89);
  b.Global("collections", "OrderedDict").Put(20).Op(')').Op('R').Put(21).Op('t').Put(22).Op('R');
  b.Put(23);
  // a second tensor re-using the memoised globals and storage class
  b.Unicode("v").Get(12).Op('(').Op('(').Get(13).Get(14).Unicode("1").Get(16).Op('M').LE(4096, 2);
  b.Op('t').Op('Q').Int1(0).Int1(64).Int1(64).Op(0x86).Int1(64).Int1(1).Op(0x86).Op(0x89);
  b.Get(20).Op(')').Op('R').Op('t').Op('R');
  b.Op('u').Unicode("epoch").Int1(7).Op('u').Stop();
  return b.str();
}

TEST(Pickle, ScalarsAndContainers) {
  Bytes b;
  b.Proto(2).Op('}').Op('(');
  b.Unicode("none").Op('N');
  b.Unicode("t").Op(0x88);
  b.Unicode("f").Op(0x89);
  b.Unicode("k").Int1(200);
  b.Unicode("m").Op('M').LE(65535, 2);
  b.Unicode("j").Int4(-5);
  b.Unicode("g").BinFloat(-2.5);
  b.Unicode("by").Op('C').LE(3, 1).Raw(std::string("a\0b", 3));
  b.Unicode("s").Op(0x8c).LE(2, 1).Raw("hi");
  b.Unicode("e").Op(')');
  b.Unicode("t3").Int1(1).Int1(2).Int1(3).Op(0x87);
  b.Unicode("l").Op(']').Int1(1).Op('a').Op('(').Int1(2).Int1(3).Op('e');
  b.Unicode("set").Op(0x8f).Op('(').Int1(4).Op(0x90);
  b.Op('u').Stop();
  const Pickle p = Parse(b.str());
  const PickleValue& r = p.root();
  ASSERT_EQ(r.kind, PickleKind::kDict);
  EXPECT_EQ(r.name, "");
  EXPECT_EQ(r.entries.size(), 13u);
  EXPECT_EQ(r.Lookup("none")->kind, PickleKind::kNone);
  EXPECT_TRUE(r.Lookup("t")->boolean);
  EXPECT_FALSE(r.Lookup("f")->boolean);
  EXPECT_EQ(r.Lookup("f")->kind, PickleKind::kBool);
  EXPECT_EQ(r.Lookup("k")->integer, 200);
  EXPECT_EQ(r.Lookup("m")->integer, 65535);
  EXPECT_EQ(r.Lookup("j")->integer, -5);
  EXPECT_EQ(r.Lookup("g")->real, -2.5);
  EXPECT_EQ(r.Lookup("by")->kind, PickleKind::kBytes);
  EXPECT_EQ(r.Lookup("by")->text, std::string("a\0b", 3));
  EXPECT_EQ(r.Lookup("s")->text, "hi");
  EXPECT_EQ(r.Lookup("e")->kind, PickleKind::kTuple);
  EXPECT_TRUE(r.Lookup("e")->items.empty());
  ASSERT_EQ(r.Lookup("t3")->items.size(), 3u);
  EXPECT_EQ(r.Lookup("t3")->items[2]->integer, 3);
  const PickleValue* l = r.Lookup("l");
  ASSERT_EQ(l->kind, PickleKind::kList);
  ASSERT_EQ(l->items.size(), 3u);
  EXPECT_EQ(l->items[0]->integer, 1);
  EXPECT_EQ(l->items[2]->integer, 3);
  EXPECT_EQ(r.Lookup("set")->kind, PickleKind::kSet);
  EXPECT_EQ(r.Lookup("missing"), nullptr);
  EXPECT_EQ(PickleDebugString(*r.Lookup("t3")), "(1, 2, 3)");
  EXPECT_EQ(PickleDebugString(*r.Lookup("l")), "[1, 2, 3]");
}

TEST(Pickle, Integers) {
  // LONG1: 0 bytes, negative, a 9-byte value with a redundant sign byte, a true big int.
  Bytes b;
  b.Proto(2).Op('(');
  b.Op(0x8a).LE(0, 1);
  b.Op(0x8a).LE(1, 1).LE(0xff, 1);                               // -1
  b.Op(0x8a).LE(2, 1).LE(0x00, 1).LE(0x80, 1);                   // -32768
  b.Op(0x8a).LE(9, 1).LE(0xffffffffffffffffull, 8).LE(0x00, 1);  // 2^64 - 1: big
  b.Op(0x8a).LE(9, 1).LE(0x8000000000000000ull, 8).LE(0xff, 1);  // INT64_MIN
  b.Op(0x8b).LE(2, 4).LE(0x0100, 2);                             // LONG4 256
  b.Op('I').Raw("-12\n").Op('I').Raw("01\n").Op('L').Raw("123L\n");
  b.Op('F').Raw("0.25\n").Op('F').Raw("inf\n");
  b.Op('t').Stop();
  const Pickle p = Parse(b.str());
  const auto& it = p.root().items;
  ASSERT_EQ(it.size(), 11u);
  EXPECT_EQ(it[0]->integer, 0);
  EXPECT_EQ(it[1]->integer, -1);
  EXPECT_EQ(it[2]->integer, -32768);
  EXPECT_EQ(it[3]->kind, PickleKind::kBigInt);
  EXPECT_EQ(it[3]->text.size(), 9u);
  EXPECT_EQ(it[4]->kind, PickleKind::kInt);
  EXPECT_EQ(it[4]->integer, INT64_MIN);
  EXPECT_EQ(it[5]->integer, 256);
  EXPECT_EQ(it[6]->integer, -12);
  EXPECT_EQ(it[7]->kind, PickleKind::kBool);
  EXPECT_TRUE(it[7]->boolean);
  EXPECT_EQ(it[8]->integer, 123);
  EXPECT_EQ(it[9]->real, 0.25);
  EXPECT_TRUE(std::isinf(it[10]->real));
}

TEST(Pickle, MemoSharesValues) {
  Bytes b;
  b.Proto(2).Op(']').Put(0).Op('r').LE(70000, 4).Op(0x94);  // one list under keys 0, 70000, 2
  b.Get(0).Op('a').Op('j').LE(70000, 4).Op('a').Op('g').Raw("2\n").Op('a');
  b.Op('p').Raw("9\n").Op('N').Op('0').Stop();  // PUT 9, push None, POP it: the root is the list
  const Pickle p = Parse(b.str());
  // The list contains itself three times (a cycle): printing stays bounded.
  ASSERT_EQ(p.root().items.size(), 3u);
  for (const PickleValue* v : p.root().items) EXPECT_EQ(v, &p.root());
  const std::string s = PickleDebugString(p.root(), 3);
  EXPECT_LT(s.size(), 1000u);
  EXPECT_LE(PickleDebugString(p.root(), 100000).size(), 4099u);  // the output budget
  EXPECT_NE(s.find("..."), std::string::npos);
}

TEST(Pickle, TorchSaveStructure) {
  const Pickle p = Parse(TorchLikePickle());
  const PickleValue& r = p.root();
  ASSERT_EQ(r.kind, PickleKind::kDict);
  const PickleValue* args = r.Lookup("args");
  ASSERT_NE(args, nullptr);
  EXPECT_TRUE(args->IsCallOf("argparse", "Namespace"));
  ASSERT_NE(args->state, nullptr);
  EXPECT_EQ(args->state->Lookup("model")->text, "Net(a=1)");
  EXPECT_DOUBLE_EQ(args->state->Lookup("lr")->real, 1e-4);
  EXPECT_EQ(r.Lookup("epoch")->integer, 7);

  const PickleValue* sd = r.Lookup("model");
  ASSERT_EQ(sd->kind, PickleKind::kDict);
  ASSERT_EQ(sd->entries.size(), 2u);
  const PickleValue* w = sd->Lookup("w");
  ASSERT_TRUE(w->IsCallOf("torch._utils", "_rebuild_tensor_v2"));
  ASSERT_EQ(w->args->items.size(), 6u);
  const PickleValue* pid = w->args->items[0];
  ASSERT_EQ(pid->kind, PickleKind::kPersistentId);
  ASSERT_EQ(pid->args->items.size(), 5u);
  EXPECT_TRUE(pid->args->items[1]->IsGlobal("torch", "FloatStorage"));
  // The backward hooks: OrderedDict() becomes an (empty) dict.
  EXPECT_EQ(w->args->items[5]->kind, PickleKind::kDict);
  EXPECT_EQ(w->args->items[5]->name, "collections.OrderedDict");
  EXPECT_EQ(PickleDebugString(*w),
            "torch._utils._rebuild_tensor_v2(PID(('storage', torch.FloatStorage, '0', 'cpu', 64)), "
            "0, (64,), (1,), False, collections.OrderedDict({}))");
  const PickleValue* v = sd->Lookup("v");
  EXPECT_EQ(v->callable, w->callable);  // memoised global shared
  EXPECT_EQ(v->args->items[0]->args->items[4]->integer, 4096);
}

TEST(Pickle, Protocol4Framing) {
  Bytes b;
  Bytes body;
  body.Op(0x8c).LE(5, 1).Raw("torch").Op(0x94).Op(0x8c).LE(12, 1).Raw("FloatStorage").Op(0x94);
  body.Op(0x93).Op(0x94).Op(')').Op(0x81).Op(0x8e).LE(2, 8).Raw("xy").Op(0x86).Stop();
  b.Proto(4).Op(0x95).LE(body.str().size(), 8).Raw(body.str());
  const Pickle p = Parse(b.str());
  ASSERT_EQ(p.root().kind, PickleKind::kTuple);
  EXPECT_TRUE(p.root().items[0]->IsCallOf("torch", "FloatStorage"));
  EXPECT_EQ(p.root().items[1]->text, "xy");
}

TEST(Pickle, OrderedDictWithMetadataState) {
  // state_dict() pickles as OrderedDict() + SETITEMS + BUILD({'_metadata': ...}).
  Bytes b;
  b.Proto(2).Global("collections", "OrderedDict").Op(')').Op('R').Op('(');
  b.Unicode("a").Int1(1).Op('u').Op('}').Unicode("_metadata").Op('N').Op('s').Op('b').Stop();
  const Pickle p = Parse(b.str());
  EXPECT_EQ(p.root().kind, PickleKind::kDict);
  EXPECT_EQ(p.root().Lookup("a")->integer, 1);
  ASSERT_NE(p.root().state, nullptr);
  EXPECT_NE(p.root().state->Lookup("_metadata"), nullptr);
}

TEST(Pickle, TextProtocol0) {
  Bytes b;
  b.Op('(').Op('(').Op('S').Raw("'a\\'b\\x41'\n").Op('V').Raw("caf\\u00e9\n").Op('P').Raw("pid\n");
  b.Op('i').Raw("mod\ncls\n").Op('l').Stop();
  const Pickle p = Parse(b.str());
  ASSERT_EQ(p.root().kind, PickleKind::kList);
  ASSERT_EQ(p.root().items.size(), 1u);  // INST consumed the items after the MARK as its args
  const PickleValue* o = p.root().items[0];
  EXPECT_TRUE(o->IsCallOf("mod", "cls"));
  ASSERT_EQ(o->args->items.size(), 3u);
  EXPECT_EQ(o->args->items[0]->text, "a'bA");
  EXPECT_EQ(o->args->items[1]->text, "caf\xc3\xa9");
  EXPECT_EQ(o->args->items[2]->kind, PickleKind::kPersistentId);
}

TEST(Pickle, MalformedInputsThrow) {
  ExpectError("", "empty input");
  ExpectError(Bytes().Proto(2).str(), "no STOP");
  ExpectError(Bytes().Proto(6).Op('N').Stop().str(), "unsupported protocol 6");
  ExpectError(Bytes().Proto(2).Op(0xff).str(), "unknown opcode");
  ExpectError(Bytes().Proto(2).Op('R').str(), "stack underflow");
  ExpectError(Bytes().Proto(2).Stop().str(), "stack underflow");
  ExpectError(Bytes().Proto(2).Op('0').str(), "no MARK");
  ExpectError(Bytes().Proto(2).Op('t').str(), "no MARK");
  ExpectError(Bytes().Proto(2).Op('N').Op('(').Op(0x85).str(),
              "stack underflow");  // not below MARK
  ExpectError(Bytes().Proto(2).Get(3).str(), "memo key 3 not found");
  ExpectError(Bytes().Proto(2).Op('j').LE(0xffffffff, 4).str(), "memo key 4294967295 not found");
  ExpectError(Bytes().Proto(2).Op('q').LE(0, 1).str(), "stack underflow");
  ExpectError(Bytes().Proto(2).Op('X').LE(0xffffffff, 4).Raw("abc").str(), "truncated");
  ExpectError(Bytes().Proto(2).Op(0x8d).LE(~0ull, 8).str(), "truncated");
  ExpectError(Bytes().Proto(2).Op(0x8b).LE(0xffffffff, 4).str(), "negative LONG4 length");
  ExpectError(Bytes().Proto(2).Op('T').LE(0x80000000u, 4).str(), "negative BINSTRING length");
  ExpectError(Bytes().Proto(2).Op('c').Raw("torch\nFloatStorage").str(), "missing end of line");
  ExpectError(Bytes().Proto(2).Int1(1).Int1(2).Op('a').str(), "APPENDS on a int");
  ExpectError(Bytes().Proto(2).Op('}').Op('(').Int1(1).Op('u').str(), "odd number");
  ExpectError(Bytes().Proto(2).Int1(1).Op('N').Op('b').str(), "BUILD on a int");
  ExpectError(Bytes().Proto(2).Int1(1).Int1(2).Op(0x93).str(), "STACK_GLOBAL");
  ExpectError(Bytes().Proto(2).Op(0x82).LE(1, 1).str(), "extension registry");
  ExpectError(Bytes().Proto(5).Op(0x97).str(), "out-of-band");
  ExpectError(Bytes().Op('I').Raw("12x\n").str(), "invalid integer");
  ExpectError(Bytes().Op('I').Raw("99999999999999999999999\n").str(), "out of range");
  ExpectError(Bytes().Op('S').Raw("abc\n").str(), "must be quoted");
  ExpectError(Bytes().Op('g').Raw("-1\n").str(), "invalid memo index");
  ExpectError(Bytes().Op(0x95).LE(100, 8).Op('N').str(), "truncated");
  ExpectError(Bytes().Proto(2).Op(']').Op('o').str(), "no MARK");
  ExpectError(Bytes().Proto(2).Op('(').Op('o').str(), "OBJ without a class");
  ExpectError(Bytes().Proto(2).Op('N').Op('N').Op(0x81).str(), "NEWOBJ arguments are not a tuple");
}

TEST(Pickle, ErrorNamesOffsetAndOpcode) {
  try {
    Parse(Bytes().Proto(2).Op('N').Op(0xfe).str());
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), "test.pkl: pickle: unknown opcode at offset 3 (opcode 0xfe)");
  }
  try {
    Parse(Bytes().Proto(2).Op('R').str());
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), "test.pkl: pickle: stack underflow at offset 2 (opcode 'R')");
  }
}

TEST(Pickle, Limits) {
  UnpickleLimits limits;
  limits.max_marks = 4;
  ExpectError(Bytes().Raw(std::string(5, '(')).str(), "too many nested MARKs", limits);
  limits = UnpickleLimits();
  limits.max_stack = 10;
  ExpectError(Bytes().Raw(std::string(11, 'N')).str(), "stack too deep", limits);
  limits = UnpickleLimits();
  limits.max_nodes = 10;
  ExpectError(Bytes().Raw(std::string(20, ']')).str(), "too many values", limits);
  limits = UnpickleLimits();
  limits.max_memo = 2;
  ExpectError(Bytes().Op('N').Put(0).Put(1).Put(1).Put(2).str(), "memo too large", limits);
  // Deep nesting costs no native recursion: 100000 nested lists parse, and print bounded.
  Bytes deep;
  for (int i = 0; i < 100000; ++i) deep.Op(']');
  for (int i = 0; i < 99999; ++i) deep.Op('a');
  deep.Stop();
  const Pickle p = Parse(deep.str());
  EXPECT_EQ(PickleDebugString(p.root(), 4), "[[[[[...]]]]]");
}

TEST(Pickle, EveryTruncationThrows) {
  const std::string full = TorchLikePickle();
  ASSERT_NO_THROW(Parse(full));
  for (size_t n = 0; n < full.size(); ++n) {
    EXPECT_THROW(Parse(full.substr(0, n)), Error) << "prefix of " << n << " bytes";
  }
}

TEST(Pickle, MutatedInputsNeverCrash) {
  const std::string full = TorchLikePickle();
  std::mt19937 rng(1234);
  size_t parsed = 0;
  size_t rejected = 0;
  for (size_t i = 0; i < full.size(); ++i) {
    for (int v : {0x00, 0xff, 0x28, 0x80, static_cast<int>(rng() & 0xff)}) {
      std::string m = full;
      m[i] = static_cast<char>(v);
      try {
        const Pickle p = Parse(m);
        PickleDebugString(p.root());
        ++parsed;
      } catch (const Error&) {
        ++rejected;
      }
    }
  }
  // Random opcode soup.
  const std::string ops = "()0125FGIJKLMNPQRSTUVXabcdeghijlopqrstu}].";
  for (int iter = 0; iter < 20000; ++iter) {
    std::string s;
    const int len = static_cast<int>(rng() % 40);
    for (int k = 0; k < len; ++k) {
      if (rng() % 3 == 0) {
        s.push_back(static_cast<char>(rng() & 0xff));
      } else {
        s.push_back(ops[rng() % ops.size()]);
      }
    }
    try {
      const Pickle p = Parse(s);
      PickleDebugString(p.root());
      ++parsed;
    } catch (const Error&) {
      ++rejected;
    }
  }
  EXPECT_GT(parsed, 0u);
  EXPECT_GT(rejected, 0u);
}

TEST(Pickle, EscapeForMessage) {
  EXPECT_EQ(EscapeForMessage("a\nb\\"), "a\\x0ab\\\\");
  EXPECT_EQ(EscapeForMessage("abcdef", 3), "abc...");
}

}  // namespace
}  // namespace test3r::io
