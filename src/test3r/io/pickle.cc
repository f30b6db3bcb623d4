#include "test3r/io/pickle.h"

#include <algorithm>
#include <charconv>
#include <cstring>
#include <string_view>
#include <system_error>
#include <unordered_map>

#include "test3r/util/error.h"

namespace test3r::io {

const char* PickleKindName(PickleKind kind) {
  switch (kind) {
    case PickleKind::kNone:
      return "None";
    case PickleKind::kBool:
      return "bool";
    case PickleKind::kInt:
      return "int";
    case PickleKind::kBigInt:
      return "big int";
    case PickleKind::kFloat:
      return "float";
    case PickleKind::kString:
      return "str";
    case PickleKind::kBytes:
      return "bytes";
    case PickleKind::kTuple:
      return "tuple";
    case PickleKind::kList:
      return "list";
    case PickleKind::kSet:
      return "set";
    case PickleKind::kDict:
      return "dict";
    case PickleKind::kGlobal:
      return "global";
    case PickleKind::kObject:
      return "object";
    case PickleKind::kPersistentId:
      return "persistent id";
  }
  return "?";
}

const PickleValue* PickleValue::Lookup(const std::string& key) const {
  for (auto it = entries.rbegin(); it != entries.rend(); ++it) {
    const PickleValue* k = it->first;
    if (k != nullptr && k->kind == PickleKind::kString && k->text == key) return it->second;
  }
  return nullptr;
}

Pickle::Pickle() = default;
Pickle::Pickle(Pickle&&) noexcept = default;
Pickle& Pickle::operator=(Pickle&&) noexcept = default;
Pickle::~Pickle() = default;

std::string EscapeForMessage(const std::string& text, size_t max_len) {
  static const char kHex[] = "0123456789abcdef";
  std::string out;
  const size_t n = std::min(text.size(), max_len);
  for (size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c == '\\') {
      out += "\\\\";
    } else if (c >= 0x20 && c < 0x7f) {
      out.push_back(static_cast<char>(c));
    } else {
      out += "\\x";
      out.push_back(kHex[c >> 4]);
      out.push_back(kHex[c & 15]);
    }
  }
  if (text.size() > max_len) out += "...";
  return out;
}

namespace {

// Opcodes (pickletools names), protocols 0 to 5.
enum Op : uint8_t {
  kMark = '(',
  kStop = '.',
  kPop = '0',
  kPopMark = '1',
  kDup = '2',
  kFloat = 'F',
  kInt = 'I',
  kBinInt = 'J',
  kBinInt1 = 'K',
  kLong = 'L',
  kBinInt2 = 'M',
  kNone = 'N',
  kPersId = 'P',
  kBinPersId = 'Q',
  kReduce = 'R',
  kString = 'S',
  kBinString = 'T',
  kShortBinString = 'U',
  kUnicode = 'V',
  kBinUnicode = 'X',
  kAppend = 'a',
  kBuild = 'b',
  kGlobal = 'c',
  kDict = 'd',
  kEmptyDict = '}',
  kAppends = 'e',
  kGet = 'g',
  kBinGet = 'h',
  kInst = 'i',
  kLongBinGet = 'j',
  kList = 'l',
  kEmptyList = ']',
  kObj = 'o',
  kPut = 'p',
  kBinPut = 'q',
  kLongBinPut = 'r',
  kSetItem = 's',
  kTuple = 't',
  kEmptyTuple = ')',
  kSetItems = 'u',
  kBinFloat = 'G',
  kProto = 0x80,
  kNewObj = 0x81,
  kExt1 = 0x82,
  kExt2 = 0x83,
  kExt4 = 0x84,
  kTuple1 = 0x85,
  kTuple2 = 0x86,
  kTuple3 = 0x87,
  kNewTrue = 0x88,
  kNewFalse = 0x89,
  kLong1 = 0x8a,
  kLong4 = 0x8b,
  kBinBytes = 'B',
  kShortBinBytes = 'C',
  kShortBinUnicode = 0x8c,
  kBinUnicode8 = 0x8d,
  kBinBytes8 = 0x8e,
  kEmptySet = 0x8f,
  kAddItems = 0x90,
  kFrozenSet = 0x91,
  kNewObjEx = 0x92,
  kStackGlobal = 0x93,
  kMemoize = 0x94,
  kFrame = 0x95,
  kByteArray8 = 0x96,
  kNextBuffer = 0x97,
  kReadOnlyBuffer = 0x98,
};

void AppendUtf8(uint32_t cp, std::string* out) {
  if (cp < 0x80) {
    out->push_back(static_cast<char>(cp));
  } else if (cp < 0x800) {
    out->push_back(static_cast<char>(0xc0 | (cp >> 6)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3f)));
  } else if (cp < 0x10000) {
    out->push_back(static_cast<char>(0xe0 | (cp >> 12)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3f)));
  } else {
    out->push_back(static_cast<char>(0xf0 | (cp >> 18)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 12) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3f)));
  }
}

int HexDigit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

}  // namespace

class Unpickler {
 public:
  Unpickler(const void* data, size_t size, const std::string& source, const UnpickleLimits& limits)
      : data_(static_cast<const uint8_t*>(data)), size_(size), source_(source), limits_(limits) {}

  Pickle Run() {
    none_ = NewNode(PickleKind::kNone);
    true_ = NewNode(PickleKind::kBool);
    true_->boolean = true;
    false_ = NewNode(PickleKind::kBool);
    if (data_ == nullptr && size_ > 0) Error("null data");
    while (true) {
      op_pos_ = pos_;
      if (pos_ >= size_) {
        op_ = -1;
        Error(size_ == 0 ? "empty input" : "truncated: no STOP opcode before the end");
      }
      op_ = data_[pos_++];
      if (Step()) break;
    }
    return std::move(result_);
  }

 private:
  [[noreturn]] void Error(const std::string& what) const {
    if (op_ < 0) Fail(source_, ": pickle: ", what, " at offset ", op_pos_);
    const char c = static_cast<char>(op_);
    if (op_ >= 0x21 && op_ < 0x7f) {
      Fail(source_, ": pickle: ", what, " at offset ", op_pos_, " (opcode '", c, "')");
    }
    static const char kHex[] = "0123456789abcdef";
    const char hex[3] = {kHex[(op_ >> 4) & 15], kHex[op_ & 15], '\0'};
    Fail(source_, ": pickle: ", what, " at offset ", op_pos_, " (opcode 0x", hex, ")");
  }

  // ---- nodes and stacks ----
  PickleValue* NewNode(PickleKind kind) {
    if (result_.nodes_.size() >= limits_.max_nodes) Error("too many values");
    result_.nodes_.push_back(std::make_unique<PickleValue>());
    PickleValue* v = result_.nodes_.back().get();
    v->kind = kind;
    return v;
  }
  void Push(PickleValue* v) {
    if (stack_.size() >= limits_.max_stack) Error("stack too deep");
    stack_.push_back(v);
  }
  PickleValue* Pop() {
    if (stack_.size() <= StackFloor()) Error("stack underflow");
    PickleValue* v = stack_.back();
    stack_.pop_back();
    return v;
  }
  PickleValue* Top() {
    if (stack_.size() <= StackFloor()) Error("stack underflow");
    return stack_.back();
  }
  // Values pushed since the last MARK cannot be popped below it by plain pops.
  size_t StackFloor() const { return marks_.empty() ? 0 : marks_.back(); }
  std::vector<PickleValue*> PopMark() {
    if (marks_.empty()) Error("no MARK on the stack");
    const size_t mark = marks_.back();
    marks_.pop_back();
    std::vector<PickleValue*> items(stack_.begin() + static_cast<std::ptrdiff_t>(mark),
                                    stack_.end());
    stack_.resize(mark);
    return items;
  }
  PickleValue* MakeSequence(PickleKind kind, const std::vector<PickleValue*>& items) {
    PickleValue* v = NewNode(kind);
    v->items.assign(items.begin(), items.end());
    return v;
  }
  void Memoize(uint64_t index) {
    PickleValue* v = Top();
    auto it = memo_.find(index);
    if (it == memo_.end() && memo_.size() >= limits_.max_memo) Error("memo too large");
    memo_[index] = v;
  }
  void MemoGet(uint64_t index) {
    auto it = memo_.find(index);
    if (it == memo_.end()) Error("memo key " + std::to_string(index) + " not found");
    Push(it->second);
  }

  // ---- raw reads ----
  const uint8_t* Read(size_t n) {
    if (n > size_ - pos_) {
      Error("truncated: needs " + std::to_string(n) + " bytes, " + std::to_string(size_ - pos_) +
            " left");
    }
    const uint8_t* p = data_ + pos_;
    pos_ += n;
    return p;
  }
  uint64_t ReadLE(size_t n) {
    const uint8_t* p = Read(n);
    uint64_t v = 0;
    for (size_t i = 0; i < n; ++i) v |= static_cast<uint64_t>(p[i]) << (8 * i);
    return v;
  }
  size_t ReadLength(size_t n) {
    const uint64_t len = ReadLE(n);
    if (len > size_ - pos_) {
      Error("truncated: length " + std::to_string(len) + " but " + std::to_string(size_ - pos_) +
            " bytes left");
    }
    return static_cast<size_t>(len);
  }
  std::string ReadString(size_t len) {
    const uint8_t* p = Read(len);
    return std::string(reinterpret_cast<const char*>(p), len);
  }
  // One '\n'-terminated line, without the '\n'.
  std::string_view ReadLine() {
    const void* nl = std::memchr(data_ + pos_, '\n', size_ - pos_);
    if (nl == nullptr) Error("truncated: missing end of line");
    const size_t len = static_cast<size_t>(static_cast<const uint8_t*>(nl) - (data_ + pos_));
    std::string_view line(reinterpret_cast<const char*>(data_ + pos_), len);
    pos_ += len + 1;
    return line;
  }

  // ---- text forms (protocols 0 and 1) ----
  static std::string_view Trim(std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) {
      s.remove_prefix(1);
    }
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) {
      s.remove_suffix(1);
    }
    return s;
  }
  int64_t ParseTextInt(std::string_view line) {
    std::string_view s = Trim(line);
    if (!s.empty() && s.front() == '+') s.remove_prefix(1);
    int64_t v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec == std::errc::result_out_of_range) Error("integer out of range");
    if (ec != std::errc() || end != s.data() + s.size() || s.empty()) {
      Error("invalid integer '" + EscapeForMessage(std::string(line)) + "'");
    }
    return v;
  }
  uint64_t ParseTextIndex(std::string_view line) {
    std::string_view s = Trim(line);
    uint64_t v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || end != s.data() + s.size() || s.empty()) {
      Error("invalid memo index '" + EscapeForMessage(std::string(line)) + "'");
    }
    return v;
  }
  double ParseTextFloat(std::string_view line) {
    std::string_view s = Trim(line);
    if (!s.empty() && s.front() == '+') s.remove_prefix(1);
    double v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if ((ec != std::errc() && ec != std::errc::result_out_of_range) || s.empty() ||
        end != s.data() + s.size()) {
      Error("invalid float '" + EscapeForMessage(std::string(line)) + "'");
    }
    return v;
  }
  // STRING: a quoted Python 2 str literal with backslash escapes.
  std::string ParseQuoted(std::string_view line) {
    if (line.size() < 2 || line.front() != line.back() ||
        (line.front() != '\'' && line.front() != '"')) {
      Error("the STRING argument must be quoted");
    }
    std::string_view s = line.substr(1, line.size() - 2);
    std::string out;
    for (size_t i = 0; i < s.size(); ++i) {
      if (s[i] != '\\' || i + 1 == s.size()) {
        out.push_back(s[i]);
        continue;
      }
      const char c = s[++i];
      switch (c) {
        case 'n':
          out.push_back('\n');
          break;
        case 't':
          out.push_back('\t');
          break;
        case 'r':
          out.push_back('\r');
          break;
        case '0':
          out.push_back('\0');
          break;
        case '\\':
        case '\'':
        case '"':
          out.push_back(c);
          break;
        case 'x':
          if (i + 2 < s.size() && HexDigit(s[i + 1]) >= 0 && HexDigit(s[i + 2]) >= 0) {
            out.push_back(static_cast<char>(HexDigit(s[i + 1]) * 16 + HexDigit(s[i + 2])));
            i += 2;
            break;
          }
          [[fallthrough]];
        default:
          out.push_back('\\');
          out.push_back(c);
      }
    }
    return out;
  }
  // UNICODE: raw-unicode-escape (\uXXXX, \UXXXXXXXX; other bytes are Latin-1).
  std::string ParseRawUnicode(std::string_view s) {
    std::string out;
    for (size_t i = 0; i < s.size(); ++i) {
      if (s[i] == '\\' && i + 1 < s.size() && (s[i + 1] == 'u' || s[i + 1] == 'U')) {
        const size_t digits = s[i + 1] == 'u' ? 4 : 8;
        if (i + 2 + digits > s.size()) Error("truncated \\u escape in UNICODE");
        uint32_t cp = 0;
        for (size_t k = 0; k < digits; ++k) {
          const int d = HexDigit(s[i + 2 + k]);
          if (d < 0) Error("invalid \\u escape in UNICODE");
          cp = cp * 16 + static_cast<uint32_t>(d);
        }
        if (cp > 0x10ffff) Error("invalid code point in UNICODE");
        AppendUtf8(cp, &out);
        i += 1 + digits;
      } else {
        AppendUtf8(static_cast<unsigned char>(s[i]), &out);
      }
    }
    return out;
  }

  // ---- value makers ----
  void PushInt(int64_t v) {
    PickleValue* n = NewNode(PickleKind::kInt);
    n->integer = v;
    Push(n);
  }
  void PushFloat(double v) {
    PickleValue* n = NewNode(PickleKind::kFloat);
    n->real = v;
    Push(n);
  }
  void PushText(PickleKind kind, std::string s) {
    PickleValue* n = NewNode(kind);
    n->text = std::move(s);
    Push(n);
  }
  // LONG1 / LONG4: little-endian two's complement of any width.
  void PushLong(const uint8_t* p, size_t n) {
    if (n == 0) return PushInt(0);
    const bool negative = (p[n - 1] & 0x80) != 0;
    // Drop redundant sign bytes, then see whether it fits in 8 bytes.
    size_t len = n;
    while (len > 1 && p[len - 1] == (negative ? 0xff : 0x00) &&
           ((p[len - 2] & 0x80) != 0) == negative) {
      --len;
    }
    if (len > 8) {
      PushText(PickleKind::kBigInt, std::string(reinterpret_cast<const char*>(p), n));
      return;
    }
    uint64_t u = negative ? ~uint64_t{0} : 0;
    for (size_t i = 0; i < len; ++i) {
      u &= ~(uint64_t{0xff} << (8 * i));
      u |= static_cast<uint64_t>(p[i]) << (8 * i);
    }
    int64_t v;
    std::memcpy(&v, &u, sizeof(v));
    PushInt(v);
  }
  PickleValue* MakeGlobal(std::string module, std::string name) {
    PickleValue* g = NewNode(PickleKind::kGlobal);
    g->text = std::move(module);
    g->name = std::move(name);
    return g;
  }
  PickleValue* MakeObject(PickleValue* callable, PickleValue* args) {
    // OrderedDict() (how state dicts are pickled): a dict, so that SETITEMS can fill it.
    if (callable->IsGlobal("collections", "OrderedDict") && args->kind == PickleKind::kTuple &&
        args->items.empty()) {
      PickleValue* d = NewNode(PickleKind::kDict);
      d->name = "collections.OrderedDict";
      return d;
    }
    PickleValue* o = NewNode(PickleKind::kObject);
    o->callable = callable;
    o->args = args;
    return o;
  }
  void SetItems(const std::vector<PickleValue*>& items) {
    if (items.size() % 2 != 0) Error("odd number of items for SETITEMS");
    PickleValue* target = Top();
    if (target->kind != PickleKind::kDict && target->kind != PickleKind::kObject) {
      Error(std::string("SETITEMS on a ") + PickleKindName(target->kind));
    }
    for (size_t i = 0; i < items.size(); i += 2)
      target->entries.emplace_back(items[i], items[i + 1]);
  }
  void Appends(const std::vector<PickleValue*>& items) {
    PickleValue* target = Top();
    if (target->kind != PickleKind::kList && target->kind != PickleKind::kObject) {
      Error(std::string("APPENDS on a ") + PickleKindName(target->kind));
    }
    target->items.insert(target->items.end(), items.begin(), items.end());
  }

  // Executes the opcode op_ (already consumed); returns true at STOP.
  bool Step() {
    switch (op_) {
      case kProto: {
        const uint8_t proto = *Read(1);
        if (proto > 5) Error("unsupported protocol " + std::to_string(proto));
        return false;
      }
      case kFrame:
        ReadLength(8);  // frames only group opcodes: the data stays in place
        return false;
      case kStop:
        result_.root_ = Pop();
        return true;

      case kMark:
        if (marks_.size() >= limits_.max_marks) Error("too many nested MARKs");
        marks_.push_back(stack_.size());
        return false;
      case kPop:
        if (stack_.size() > StackFloor()) {
          Pop();
        } else {
          PopMark();  // as in CPython: POP with only a MARK left discards the MARK
        }
        return false;
      case kPopMark:
        PopMark();
        return false;
      case kDup:
        Push(Top());
        return false;

      case kNone:
        Push(none_);
        return false;
      case kNewTrue:
        Push(true_);
        return false;
      case kNewFalse:
        Push(false_);
        return false;

      case kInt: {
        const std::string_view line = ReadLine();
        const std::string_view t = Trim(line);
        if (t == "01") {
          Push(true_);
        } else if (t == "00") {
          Push(false_);
        } else {
          PushInt(ParseTextInt(line));
        }
        return false;
      }
      case kLong: {
        std::string_view line = Trim(ReadLine());
        if (!line.empty() && line.back() == 'L') line.remove_suffix(1);
        PushInt(ParseTextInt(line));
        return false;
      }
      case kBinInt: {
        const auto u = static_cast<uint32_t>(ReadLE(4));
        int32_t v;
        std::memcpy(&v, &u, sizeof(v));
        PushInt(v);
        return false;
      }
      case kBinInt1:
        PushInt(static_cast<int64_t>(ReadLE(1)));
        return false;
      case kBinInt2:
        PushInt(static_cast<int64_t>(ReadLE(2)));
        return false;
      case kLong1: {
        const size_t n = ReadLength(1);
        PushLong(Read(n), n);
        return false;
      }
      case kLong4: {
        const auto u = static_cast<uint32_t>(ReadLE(4));
        if (u > 0x7fffffffu) Error("negative LONG4 length");
        if (u > size_ - pos_) Error("truncated: LONG4 length past the end");
        PushLong(Read(u), u);
        return false;
      }
      case kFloat:
        PushFloat(ParseTextFloat(ReadLine()));
        return false;
      case kBinFloat: {
        const uint8_t* p = Read(8);
        uint64_t u = 0;
        for (int i = 0; i < 8; ++i) u = (u << 8) | p[i];
        double v;
        std::memcpy(&v, &u, sizeof(v));
        PushFloat(v);
        return false;
      }

      case kString:
        PushText(PickleKind::kString, ParseQuoted(ReadLine()));
        return false;
      case kBinString: {
        const auto u = static_cast<uint32_t>(ReadLE(4));
        if (u > 0x7fffffffu) Error("negative BINSTRING length");
        if (u > size_ - pos_) Error("truncated: BINSTRING length past the end");
        PushText(PickleKind::kString, ReadString(u));
        return false;
      }
      case kShortBinString:
        PushText(PickleKind::kString, ReadString(ReadLength(1)));
        return false;
      case kUnicode:
        PushText(PickleKind::kString, ParseRawUnicode(ReadLine()));
        return false;
      case kShortBinUnicode:
        PushText(PickleKind::kString, ReadString(ReadLength(1)));
        return false;
      case kBinUnicode:
        PushText(PickleKind::kString, ReadString(ReadLength(4)));
        return false;
      case kBinUnicode8:
        PushText(PickleKind::kString, ReadString(ReadLength(8)));
        return false;
      case kShortBinBytes:
        PushText(PickleKind::kBytes, ReadString(ReadLength(1)));
        return false;
      case kBinBytes:
        PushText(PickleKind::kBytes, ReadString(ReadLength(4)));
        return false;
      case kBinBytes8:
      case kByteArray8:
        PushText(PickleKind::kBytes, ReadString(ReadLength(8)));
        return false;

      case kEmptyTuple:
        Push(NewNode(PickleKind::kTuple));
        return false;
      case kTuple:
        Push(MakeSequence(PickleKind::kTuple, PopMark()));
        return false;
      case kTuple1:
      case kTuple2:
      case kTuple3: {
        const size_t n = static_cast<size_t>(op_ - kTuple1 + 1);
        if (stack_.size() < StackFloor() + n) Error("stack underflow");
        std::vector<PickleValue*> items(stack_.end() - static_cast<std::ptrdiff_t>(n),
                                        stack_.end());
        stack_.resize(stack_.size() - n);
        Push(MakeSequence(PickleKind::kTuple, items));
        return false;
      }
      case kEmptyList:
        Push(NewNode(PickleKind::kList));
        return false;
      case kList:
        Push(MakeSequence(PickleKind::kList, PopMark()));
        return false;
      case kAppend: {
        PickleValue* v = Pop();
        Appends({v});
        return false;
      }
      case kAppends:
        Appends(PopMark());
        return false;
      case kEmptyDict:
        Push(NewNode(PickleKind::kDict));
        return false;
      case kDict: {
        const std::vector<PickleValue*> items = PopMark();
        Push(NewNode(PickleKind::kDict));
        SetItems(items);
        return false;
      }
      case kSetItem: {
        PickleValue* value = Pop();
        PickleValue* key = Pop();
        SetItems({key, value});
        return false;
      }
      case kSetItems:
        SetItems(PopMark());
        return false;
      case kEmptySet:
        Push(NewNode(PickleKind::kSet));
        return false;
      case kFrozenSet:
        Push(MakeSequence(PickleKind::kSet, PopMark()));
        return false;
      case kAddItems: {
        const std::vector<PickleValue*> items = PopMark();
        PickleValue* target = Top();
        if (target->kind != PickleKind::kSet && target->kind != PickleKind::kObject) {
          Error(std::string("ADDITEMS on a ") + PickleKindName(target->kind));
        }
        target->items.insert(target->items.end(), items.begin(), items.end());
        return false;
      }

      case kGlobal: {
        std::string module(ReadLine());
        std::string name(ReadLine());
        Push(MakeGlobal(std::move(module), std::move(name)));
        return false;
      }
      case kStackGlobal: {
        PickleValue* name = Pop();
        PickleValue* module = Pop();
        if (name->kind != PickleKind::kString || module->kind != PickleKind::kString) {
          Error("STACK_GLOBAL requires two strings");
        }
        Push(MakeGlobal(module->text, name->text));
        return false;
      }
      case kInst: {
        std::string module(ReadLine());
        std::string name(ReadLine());
        const std::vector<PickleValue*> args = PopMark();
        PickleValue* g = MakeGlobal(std::move(module), std::move(name));
        Push(MakeObject(g, MakeSequence(PickleKind::kTuple, args)));
        return false;
      }
      case kObj: {
        std::vector<PickleValue*> items = PopMark();
        if (items.empty()) Error("OBJ without a class");
        PickleValue* cls = items.front();
        items.erase(items.begin());
        Push(MakeObject(cls, MakeSequence(PickleKind::kTuple, items)));
        return false;
      }
      case kReduce:
      case kNewObj: {
        PickleValue* args = Pop();
        PickleValue* callable = Pop();
        if (op_ == kNewObj && args->kind != PickleKind::kTuple)
          Error("NEWOBJ arguments are not a tuple");
        Push(MakeObject(callable, args));
        return false;
      }
      case kNewObjEx: {
        PickleValue* kwargs = Pop();
        PickleValue* args = Pop();
        PickleValue* cls = Pop();
        if (args->kind != PickleKind::kTuple || kwargs->kind != PickleKind::kDict) {
          Error("NEWOBJ_EX needs a tuple and a dict");
        }
        PickleValue* o = MakeObject(cls, args);
        if (o->kind == PickleKind::kObject) o->kwargs = kwargs;
        Push(o);
        return false;
      }
      case kBuild: {
        PickleValue* state = Pop();
        PickleValue* target = Top();
        if (target->kind != PickleKind::kObject && target->kind != PickleKind::kDict &&
            target->kind != PickleKind::kList && target->kind != PickleKind::kSet) {
          Error(std::string("BUILD on a ") + PickleKindName(target->kind));
        }
        target->state = state;
        return false;
      }
      case kPersId: {
        PickleValue* pid = NewNode(PickleKind::kString);
        pid->text = std::string(ReadLine());
        PickleValue* v = NewNode(PickleKind::kPersistentId);
        v->args = pid;
        Push(v);
        return false;
      }
      case kBinPersId: {
        PickleValue* pid = Pop();
        PickleValue* v = NewNode(PickleKind::kPersistentId);
        v->args = pid;
        Push(v);
        return false;
      }

      case kPut:
        Memoize(ParseTextIndex(ReadLine()));
        return false;
      case kBinPut:
        Memoize(ReadLE(1));
        return false;
      case kLongBinPut:
        Memoize(ReadLE(4));
        return false;
      case kMemoize:
        Memoize(memo_.size());
        return false;
      case kGet:
        MemoGet(ParseTextIndex(ReadLine()));
        return false;
      case kBinGet:
        MemoGet(ReadLE(1));
        return false;
      case kLongBinGet:
        MemoGet(ReadLE(4));
        return false;

      case kExt1:
      case kExt2:
      case kExt4:
        Error("extension registry opcodes are not supported");
      case kNextBuffer:
      case kReadOnlyBuffer:
        Error("out-of-band buffers are not supported");
      default:
        Error("unknown opcode");
    }
  }

  const uint8_t* data_;
  size_t size_;
  const std::string& source_;
  UnpickleLimits limits_;
  size_t pos_ = 0;
  size_t op_pos_ = 0;
  int op_ = -1;
  Pickle result_;
  std::vector<PickleValue*> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint64_t, PickleValue*> memo_;
  PickleValue* none_ = nullptr;
  PickleValue* true_ = nullptr;
  PickleValue* false_ = nullptr;
};

Pickle Unpickle(const void* data, size_t size, const std::string& source,
                const UnpickleLimits& limits) {
  return Unpickler(data, size, source, limits).Run();
}

namespace {

void Render(const PickleValue* v, int depth, std::string* out, size_t budget);

void RenderList(const std::vector<const PickleValue*>& items, int depth, std::string* out,
                size_t budget) {
  constexpr size_t kMaxItems = 16;
  for (size_t i = 0; i < items.size(); ++i) {
    if (i > 0) *out += ", ";
    if (i == kMaxItems || out->size() > budget) {
      *out += "...";
      return;
    }
    Render(items[i], depth, out, budget);
  }
}

void Render(const PickleValue* v, int depth, std::string* out, size_t budget) {
  if (v == nullptr) {
    *out += "<null>";
    return;
  }
  if (depth < 0 || out->size() > budget) {
    *out += "...";
    return;
  }
  switch (v->kind) {
    case PickleKind::kNone:
      *out += "None";
      return;
    case PickleKind::kBool:
      *out += v->boolean ? "True" : "False";
      return;
    case PickleKind::kInt:
      *out += std::to_string(v->integer);
      return;
    case PickleKind::kBigInt:
      *out += "<" + std::to_string(v->text.size()) + "-byte int>";
      return;
    case PickleKind::kFloat: {
      char buf[32];
      const auto res = std::to_chars(buf, buf + sizeof(buf), v->real);
      out->append(buf, res.ptr);
      return;
    }
    case PickleKind::kString:
      *out += "'" + EscapeForMessage(v->text) + "'";
      return;
    case PickleKind::kBytes:
      *out += "b'" + EscapeForMessage(v->text) + "'";
      return;
    case PickleKind::kTuple:
      *out += "(";
      RenderList(v->items, depth - 1, out, budget);
      *out += v->items.size() == 1 ? ",)" : ")";
      return;
    case PickleKind::kList:
      *out += "[";
      RenderList(v->items, depth - 1, out, budget);
      *out += "]";
      return;
    case PickleKind::kSet:
      *out += "{";
      RenderList(v->items, depth - 1, out, budget);
      *out += "}";
      return;
    case PickleKind::kDict: {
      *out += v->name.empty() ? "{" : EscapeForMessage(v->name) + "({";
      for (size_t i = 0; i < v->entries.size(); ++i) {
        if (i > 0) *out += ", ";
        if (i == 16 || out->size() > budget) {
          *out += "...";
          break;
        }
        Render(v->entries[i].first, depth - 1, out, budget);
        *out += ": ";
        Render(v->entries[i].second, depth - 1, out, budget);
      }
      *out += v->name.empty() ? "}" : "})";
      return;
    }
    case PickleKind::kGlobal:
      *out += EscapeForMessage(v->text) + "." + EscapeForMessage(v->name);
      return;
    case PickleKind::kObject:
      Render(v->callable, depth - 1, out, budget);
      if (v->args != nullptr && v->args->kind == PickleKind::kTuple) {
        *out += "(";
        RenderList(v->args->items, depth - 1, out, budget);
        *out += ")";
      } else {
        *out += "(*";
        Render(v->args, depth - 1, out, budget);
        *out += ")";
      }
      if (v->state != nullptr) {
        *out += ".__setstate__(";
        Render(v->state, depth - 1, out, budget);
        *out += ")";
      }
      return;
    case PickleKind::kPersistentId:
      *out += "PID(";
      Render(v->args, depth - 1, out, budget);
      *out += ")";
      return;
  }
}

}  // namespace

std::string PickleDebugString(const PickleValue& value, int max_depth) {
  constexpr size_t kBudget = 4096;
  constexpr int kMaxDepth = 200;  // native recursion: keep it shallow whatever the caller asks
  std::string out;
  Render(&value, std::clamp(max_depth, 0, kMaxDepth), &out, kBudget);
  if (out.size() > kBudget) {
    out.resize(kBudget);
    out += "...";
  }
  return out;
}

}  // namespace test3r::io
