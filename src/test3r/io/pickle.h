#pragma once

// A small unpickler for the data.pkl of torch.save archives, without LibTorch (so it can be fuzzed
// and sanitised on its own). It never executes anything: globals, REDUCE / NEWOBJ / BUILD and
// persistent ids become inert nodes of a value tree that the caller interprets. Every failure on
// bad input (truncation, unknown opcode, stack underflow, bad memo index, limits) is a one-line
// test3r::Error naming the source and the byte offset.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace test3r::io {

enum class PickleKind {
  kNone,
  kBool,
  kInt,     // fits in int64
  kBigInt,  // LONG1 / LONG4 wider than 8 bytes: `text` holds the little-endian two's complement
  kFloat,
  kString,  // text (BINUNICODE & co., and protocol-0/1 str, decoded as in Python 3)
  kBytes,   // BINBYTES & co. and BYTEARRAY8
  kTuple,
  kList,
  kSet,  // set or frozenset
  kDict,
  kGlobal,        // GLOBAL / STACK_GLOBAL / INST: `text` = module, `name` = qualified name
  kObject,        // REDUCE / NEWOBJ / NEWOBJ_EX / OBJ / INST: callable(args), maybe BUILD state
  kPersistentId,  // PERSID / BINPERSID: `args` = the persistent id value
};

const char* PickleKindName(PickleKind kind);

struct PickleValue {
  PickleKind kind = PickleKind::kNone;
  bool boolean = false;
  int64_t integer = 0;
  double real = 0.0;
  std::string text;  // kString, kBytes, kBigInt; kGlobal: the module
  // kGlobal: the name; kDict: "collections.OrderedDict" for an OrderedDict, "" for a plain dict.
  std::string name;
  // kTuple / kList / kSet: the elements; kObject: items added by APPEND(S).
  std::vector<const PickleValue*> items;
  // kDict: key/value pairs in insertion order (duplicates kept: Lookup returns the last one);
  // kObject: items added by SETITEM(S).
  std::vector<std::pair<const PickleValue*, const PickleValue*>> entries;
  const PickleValue* callable = nullptr;  // kObject: the class or function (usually a kGlobal)
  const PickleValue* args = nullptr;      // kObject: the argument tuple; kPersistentId: the id
  const PickleValue* kwargs = nullptr;    // kObject from NEWOBJ_EX: the keyword-argument dict
  const PickleValue* state = nullptr;     // kObject / kDict: the last BUILD state, or nullptr

  bool is(PickleKind k) const { return kind == k; }
  bool IsGlobal(const std::string& module, const std::string& qualified_name) const {
    return kind == PickleKind::kGlobal && text == module && name == qualified_name;
  }
  // kObject whose callable is the global module.name.
  bool IsCallOf(const std::string& module, const std::string& qualified_name) const {
    return kind == PickleKind::kObject && callable != nullptr &&
           callable->IsGlobal(module, qualified_name);
  }
  // kDict (or kObject with SETITEMS entries): the value of the last entry whose key is the string
  // `key`, or nullptr.
  const PickleValue* Lookup(const std::string& key) const;
};

// The value tree of one pickle. All nodes are owned here (the memo can make the "tree" a DAG, or
// even cyclic for hostile input: code that recurses into it must bound its depth).
class Pickle {
 public:
  Pickle();
  Pickle(Pickle&&) noexcept;
  Pickle& operator=(Pickle&&) noexcept;
  ~Pickle();

  const PickleValue& root() const { return *root_; }
  size_t node_count() const { return nodes_.size(); }

 private:
  friend class Unpickler;
  std::vector<std::unique_ptr<PickleValue>> nodes_;
  const PickleValue* root_ = nullptr;
};

struct UnpickleLimits {
  size_t max_nodes = size_t{1} << 24;  // values created
  size_t max_stack = size_t{1} << 24;  // stack entries
  size_t max_marks = size_t{1} << 16;  // nested MARKs
  size_t max_memo = size_t{1} << 24;   // memo entries
};

// Parses protocols 0 to 5 (no extension registry, no out-of-band buffers). `source` names the data
// in error messages, e.g. "model.pth:data.pkl".
Pickle Unpickle(const void* data, size_t size, const std::string& source,
                const UnpickleLimits& limits = UnpickleLimits());

// A printable, bounded rendering of a value for messages and tests, e.g.
// "torch._utils._rebuild_tensor_v2(PID(('storage', torch.FloatStorage, '0', 'cpu', 64)), 0, ...)".
// Nesting deeper than max_depth (at most 200) prints "..."; the result is cut after 4 KiB.
std::string PickleDebugString(const PickleValue& value, int max_depth = 8);

// `text` made safe for a one-line message: non-printable bytes escaped, cut after max_len bytes.
std::string EscapeForMessage(const std::string& text, size_t max_len = 120);

}  // namespace test3r::io
