#include "test3r/io/python_literal.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string_view>
#include <system_error>

#include "test3r/util/error.h"

namespace test3r::io {

namespace {

using nlohmann::json;

constexpr int kMaxDepth = 64;

bool IsIdentStart(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_'; }
bool IsIdentChar(char c) { return IsIdentStart(c) || (c >= '0' && c <= '9'); }
bool IsDigit(char c) { return c >= '0' && c <= '9'; }

// Offset of the first byte of `s` that is not part of a well-formed UTF-8 sequence (no overlong
// forms, surrogates or code points above U+10FFFF), or npos.
size_t InvalidUtf8At(std::string_view s) {
  for (size_t i = 0; i < s.size();) {
    const auto b = static_cast<unsigned char>(s[i]);
    size_t len = 0;
    uint32_t min = 0, cp = 0;
    if (b < 0x80) {
      ++i;
      continue;
    } else if ((b & 0xe0) == 0xc0) {
      len = 2, min = 0x80, cp = b & 0x1f;
    } else if ((b & 0xf0) == 0xe0) {
      len = 3, min = 0x800, cp = b & 0x0f;
    } else if ((b & 0xf8) == 0xf0) {
      len = 4, min = 0x10000, cp = b & 0x07;
    } else {
      return i;
    }
    if (i + len > s.size()) return i;
    for (size_t k = 1; k < len; ++k) {
      const auto c = static_cast<unsigned char>(s[i + k]);
      if ((c & 0xc0) != 0x80) return i;
      cp = cp << 6 | (c & 0x3f);
    }
    if (cp < min || cp > 0x10ffff || (cp >= 0xd800 && cp < 0xe000)) return i;
    i += len;
  }
  return std::string_view::npos;
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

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

class LiteralParser {
 public:
  LiteralParser(std::string_view text, const char* what) : s_(text), what_(what) {}

  json ParseWholeValue() {
    json v = Value(0);
    ExpectEnd();
    return v;
  }

  json ParseCall(std::string* class_name) {
    SkipSpace();
    const std::string name = DottedName();
    if (name.empty()) Error("expected a class name");
    if (class_name != nullptr) *class_name = name;
    Expect('(');
    json kwargs = json::object();
    while (true) {
      SkipSpace();
      if (Peek() == ')') break;
      const size_t start = pos_;
      std::string key = Identifier();
      SkipSpace();
      if (key.empty() || Peek() != '=' || PeekAt(1) == '=') {
        pos_ = start;
        Error("expected keyword=value (positional arguments are not supported)");
      }
      ++pos_;
      if (kwargs.contains(key)) {
        pos_ = start;
        Error("keyword argument '" + Printable(key) + "' repeated");
      }
      kwargs[key] = Value(1);
      SkipSpace();
      if (Peek() == ',') {
        ++pos_;
        continue;
      }
      if (Peek() != ')') Error("expected ',' or ')'");
    }
    ++pos_;
    ExpectEnd();
    return kwargs;
  }

 private:
  [[noreturn]] void Error(const std::string& message) const {
    Fail(what_, ": ", message, " at column ", pos_ + 1, " of '", Printable(s_, 160), "'");
  }

  char Peek() const { return pos_ < s_.size() ? s_[pos_] : '\0'; }
  char PeekAt(size_t k) const { return pos_ + k < s_.size() ? s_[pos_ + k] : '\0'; }
  bool AtEnd() const { return pos_ >= s_.size(); }

  void SkipSpace() {
    while (!AtEnd()) {
      const char c = s_[pos_];
      if (c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v') {
        ++pos_;
      } else if (c == '\\' && PeekAt(1) == '\n') {
        pos_ += 2;  // line continuation
      } else {
        break;
      }
    }
  }
  void Expect(char c) {
    SkipSpace();
    if (Peek() != c) Error(std::string("expected '") + c + "'");
    ++pos_;
  }
  void ExpectEnd() {
    SkipSpace();
    if (!AtEnd()) Error("unexpected text after the end");
  }

  std::string Identifier() {
    if (AtEnd() || !IsIdentStart(s_[pos_])) return "";
    const size_t start = pos_;
    while (!AtEnd() && IsIdentChar(s_[pos_])) ++pos_;
    return std::string(s_.substr(start, pos_ - start));
  }
  std::string DottedName() {
    std::string name = Identifier();
    while (!name.empty() && Peek() == '.' && IsIdentStart(PeekAt(1))) {
      ++pos_;
      name += "." + Identifier();
    }
    return name;
  }

  json Value(int depth) {
    if (depth > kMaxDepth) Error("nesting too deep");
    SkipSpace();
    if (AtEnd()) Error("expected a value");
    const char c = s_[pos_];
    if (c == '-' || c == '+') {
      ++pos_;
      json v = Value(depth + 1);
      if (v.is_number_integer()) {
        if (c == '-') v = -v.get<int64_t>();
        return v;
      }
      if (v.is_number_float()) {
        if (c == '-') v = -v.get<double>();
        return v;
      }
      Error("unary sign applied to a non-number");
    }
    if (IsDigit(c) || (c == '.' && IsDigit(PeekAt(1)))) return Number();
    if (c == '\'' || c == '"') return Strings();
    if (c == '(' || c == '[') return Sequence(depth);
    if (c == '{') return Dict(depth);
    if (IsIdentStart(c)) {
      // String prefixes r/u (raw, unicode), then names.
      const char n = PeekAt(1);
      if ((c == 'r' || c == 'R' || c == 'u' || c == 'U') && (n == '\'' || n == '"'))
        return Strings();
      const size_t start = pos_;
      const std::string name = DottedName();
      if (name == "True") return true;
      if (name == "False") return false;
      if (name == "None") return nullptr;
      const size_t dot = name.rfind('.');
      const std::string last = dot == std::string::npos ? name : name.substr(dot + 1);
      if (last == "inf") return std::numeric_limits<double>::infinity();
      if (last == "nan") return std::numeric_limits<double>::quiet_NaN();
      SkipSpace();
      const bool call = Peek() == '(';
      pos_ = start;
      if (call) Error("calls ('" + Printable(name) + "(...)') are not supported as values");
      Error("unsupported name '" + Printable(name) + "'");
    }
    Error(std::string("unexpected character '") + Printable(std::string_view(&s_[pos_], 1)) + "'");
  }

  json Number() {
    const size_t start = pos_;
    std::string digits;
    bool is_float = false;
    int base = 10;
    if (Peek() == '0' && (PeekAt(1) == 'x' || PeekAt(1) == 'X' || PeekAt(1) == 'o' ||
                          PeekAt(1) == 'O' || PeekAt(1) == 'b' || PeekAt(1) == 'B')) {
      const char b = static_cast<char>(PeekAt(1) | 0x20);
      base = b == 'x' ? 16 : (b == 'o' ? 8 : 2);
      pos_ += 2;
      while (!AtEnd() && (HexValue(s_[pos_]) >= 0 || s_[pos_] == '_')) {
        if (s_[pos_] != '_') digits.push_back(s_[pos_]);
        ++pos_;
      }
    } else {
      while (!AtEnd()) {
        const char c = s_[pos_];
        if (IsDigit(c)) {
          digits.push_back(c);
        } else if (c == '_') {
          // digit separator
        } else if (c == '.') {
          is_float = true;
          digits.push_back(c);
        } else if (c == 'e' || c == 'E') {
          is_float = true;
          digits.push_back(c);
          if (PeekAt(1) == '+' || PeekAt(1) == '-') digits.push_back(s_[++pos_]);
        } else {
          break;
        }
        ++pos_;
      }
    }
    if (!AtEnd() && (IsIdentChar(s_[pos_]) || s_[pos_] == '.')) {
      Error("invalid number '" + Printable(s_.substr(start, pos_ - start + 1)) + "'");
    }
    const char* b = digits.data();
    const char* e = digits.data() + digits.size();
    if (!is_float) {
      int64_t v = 0;
      const auto [end, ec] = std::from_chars(b, e, v, base);
      if (ec == std::errc() && end == e && !digits.empty()) return v;
      if (ec != std::errc::result_out_of_range || base != 10) {
        pos_ = start;
        Error("invalid integer");
      }
      // Wider than int64: keep it as a double, as JSON would.
    }
    double v = 0;
    const auto [end, ec] = std::from_chars(b, e, v);
    if ((ec != std::errc() && ec != std::errc::result_out_of_range) || end != e) {
      pos_ = start;
      Error("invalid number");
    }
    if (ec == std::errc::result_out_of_range && std::fabs(v) < 1) v = 0.0;  // underflow
    return v;
  }

  // One or more adjacent string literals, concatenated.
  json Strings() {
    std::string out;
    do {
      StringLiteral(&out);
      SkipSpace();
    } while (Peek() == '\'' || Peek() == '"' ||
             ((Peek() == 'r' || Peek() == 'R' || Peek() == 'u' || Peek() == 'U') &&
              (PeekAt(1) == '\'' || PeekAt(1) == '"')));
    return out;
  }

  void StringLiteral(std::string* out) {
    bool raw = false;
    if (Peek() == 'r' || Peek() == 'R') {
      raw = true;
      ++pos_;
    } else if (Peek() == 'u' || Peek() == 'U') {
      ++pos_;
    }
    const char quote = s_[pos_];
    if (PeekAt(1) == quote && PeekAt(2) == quote) Error("triple-quoted strings are not supported");
    const size_t open = pos_++;
    while (true) {
      if (AtEnd() || s_[pos_] == '\n') {
        pos_ = open;
        Error("unterminated string");
      }
      const char c = s_[pos_++];
      if (c == quote) {
        // Python's str is text: bytes that are not UTF-8 would make the JSON value undumpable.
        if (InvalidUtf8At(*out) != std::string_view::npos) {
          pos_ = open;
          Error("string is not valid UTF-8");
        }
        return;
      }
      if (c != '\\') {
        out->push_back(c);
        continue;
      }
      if (AtEnd()) continue;  // reported as unterminated on the next turn
      const char e = s_[pos_++];
      if (raw) {
        out->push_back('\\');
        out->push_back(e);
        continue;
      }
      switch (e) {
        case '\n':
          break;
        case '\\':
        case '\'':
        case '"':
          out->push_back(e);
          break;
        case 'n':
          out->push_back('\n');
          break;
        case 't':
          out->push_back('\t');
          break;
        case 'r':
          out->push_back('\r');
          break;
        case 'a':
          out->push_back('\a');
          break;
        case 'b':
          out->push_back('\b');
          break;
        case 'f':
          out->push_back('\f');
          break;
        case 'v':
          out->push_back('\v');
          break;
        case 'x':
        case 'u':
        case 'U': {
          const size_t n = e == 'x' ? 2 : (e == 'u' ? 4 : 8);
          uint32_t cp = 0;
          for (size_t k = 0; k < n; ++k) {
            const int d = HexValue(Peek());
            if (d < 0) Error(std::string("truncated \\") + e + " escape");
            cp = cp * 16 + static_cast<uint32_t>(d);
            ++pos_;
          }
          if (cp > 0x10ffff || (cp >= 0xd800 && cp < 0xe000)) Error("invalid code point");
          AppendUtf8(cp, out);
          break;
        }
        default:
          if (e >= '0' && e <= '7') {
            uint32_t cp = static_cast<uint32_t>(e - '0');
            for (int k = 0; k < 2 && Peek() >= '0' && Peek() <= '7'; ++k) {
              cp = cp * 8 + static_cast<uint32_t>(s_[pos_++] - '0');
            }
            AppendUtf8(cp, out);
          } else {
            out->push_back('\\');  // unknown escapes are kept, as Python does
            out->push_back(e);
          }
      }
    }
  }

  // (a, b), (a,), (), (a) == a, [a, b], [].
  json Sequence(int depth) {
    const char open = s_[pos_++];
    const char close = open == '(' ? ')' : ']';
    json items = json::array();
    bool saw_comma = false;
    while (true) {
      SkipSpace();
      if (Peek() == close) break;
      items.push_back(Value(depth + 1));
      SkipSpace();
      if (Peek() == ',') {
        ++pos_;
        saw_comma = true;
        continue;
      }
      if (Peek() != close) Error(std::string("expected ',' or '") + close + "'");
    }
    ++pos_;
    if (open == '(' && items.size() == 1 && !saw_comma) return items[0];
    return items;
  }

  json Dict(int depth) {
    ++pos_;
    json object = json::object();
    while (true) {
      SkipSpace();
      if (Peek() == '}') break;
      const json key = Value(depth + 1);
      if (!key.is_string()) Error("dict keys must be strings");
      Expect(':');
      object[key.get<std::string>()] = Value(depth + 1);
      SkipSpace();
      if (Peek() == ',') {
        ++pos_;
        continue;
      }
      if (Peek() != '}') Error("expected ',' or '}'");
    }
    ++pos_;
    return object;
  }

  std::string_view s_;
  const char* what_;
  size_t pos_ = 0;
};

}  // namespace

std::string Printable(std::string_view s, size_t max_len) {
  std::string out;
  for (size_t i = 0; i < s.size() && i < max_len; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
  }
  if (s.size() > max_len) out += "...";
  return out;
}

nlohmann::json ParsePythonLiteral(const std::string& text) {
  return LiteralParser(text, "python literal").ParseWholeValue();
}

nlohmann::json ParseModelString(const std::string& model_string, std::string* class_name) {
  return LiteralParser(model_string, "model string").ParseCall(class_name);
}

}  // namespace test3r::io
