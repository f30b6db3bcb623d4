#include "test3r/io/ply.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <sstream>
#include <utility>

#include "test3r/io/pickle.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace test3r::io {

std::string PlyBytes(const PointCloud& c) {
  const size_t n = c.size();
  const bool has_rgb = c.rgb.size() == 3 * n && n > 0;
  const bool has_conf = c.confidence.size() == n && n > 0;
  const bool has_normals = c.normals.size() == 3 * n && n > 0;
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\ncomment written by test3r\nelement vertex " << n
    << "\n"
    << "property float x\nproperty float y\nproperty float z\n";
  if (has_normals) h << "property float nx\nproperty float ny\nproperty float nz\n";
  if (has_rgb) h << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (has_conf) h << "property float confidence\n";
  h << "end_header\n";
  std::string out = h.str();
  const size_t stride = 12 + (has_normals ? 12 : 0) + (has_rgb ? 3 : 0) + (has_conf ? 4 : 0);
  const size_t start = out.size();
  out.resize(start + stride * n);
  char* p = out.data() + start;
  for (size_t i = 0; i < n; ++i) {
    std::memcpy(p, &c.xyz[3 * i], 12);
    p += 12;
    if (has_normals) {
      std::memcpy(p, &c.normals[3 * i], 12);
      p += 12;
    }
    if (has_rgb) {
      std::memcpy(p, &c.rgb[3 * i], 3);
      p += 3;
    }
    if (has_conf) {
      std::memcpy(p, &c.confidence[i], 4);
      p += 4;
    }
  }
  return out;
}

void WritePly(const std::string& path, const PointCloud& cloud) {
  WriteFileAtomic(path, PlyBytes(cloud));
}

namespace {

enum class PlyFormat { kAscii, kBinaryLittle, kBinaryBig };
enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

constexpr size_t kMaxHeaderBytes = 1 << 20;
constexpr size_t kMaxProperties = 1024;
// A list longer than this is not a face or a feature vector but a corrupt count.
constexpr uint64_t kMaxListLength = 1 << 20;

bool ParseType(const std::string& s, PlyType* type) {
  static const std::pair<const char*, PlyType> kTypes[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},    {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},  {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},    {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [name, t] : kTypes) {
    if (s == name) {
      *type = t;
      return true;
    }
  }
  return false;
}

size_t TypeSize(PlyType t) {
  switch (t) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

bool IsFloatType(PlyType t) { return t == PlyType::kFloat32 || t == PlyType::kFloat64; }

// Double -> float without the undefined behaviour of an out-of-range conversion.
float ToFloat(double v) {
  if (std::isnan(v)) return std::numeric_limits<float>::quiet_NaN();
  if (v > std::numeric_limits<float>::max()) return std::numeric_limits<float>::infinity();
  if (v < -std::numeric_limits<float>::max()) return -std::numeric_limits<float>::infinity();
  return static_cast<float>(v);
}

uint8_t ToColour(double v, bool unit_range) {
  if (unit_range) v *= 255.0;
  if (!(v > 0)) return 0;  // also NaN
  if (v >= 255) return 255;
  return static_cast<uint8_t>(std::lround(v));
}

struct Header {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
  size_t body_offset = 0;
};

Header ParseHeader(const std::string& bytes, const std::string& source) {
  Header h;
  size_t pos = 0;
  bool have_format = false;
  for (int line_no = 1;; ++line_no) {
    if (pos >= bytes.size() || pos > kMaxHeaderBytes) {
      if (line_no == 1) Fail(source, ": not a PLY file (no 'ply' magic line)");
      Fail(source, ": PLY header has no end_header line");
    }
    size_t end = bytes.find('\n', pos);
    if (end == std::string::npos) end = bytes.size();
    std::string line = bytes.substr(pos, std::min(end - pos, kMaxHeaderBytes));
    pos = end + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream in(line);
    std::string word;
    in >> word;
    if (line_no == 1) {
      if (word != "ply" || in >> word) Fail(source, ": not a PLY file (no 'ply' magic line)");
      continue;
    }
    if (word.empty() || word == "comment" || word == "obj_info") continue;
    if (word == "end_header") {
      if (!have_format) Fail(source, ": PLY header has no format line");
      h.body_offset = std::min(pos, bytes.size());
      return h;
    }
    if (word == "format") {
      std::string fmt, version;
      in >> fmt >> version;
      if (fmt == "ascii") {
        h.format = PlyFormat::kAscii;
      } else if (fmt == "binary_little_endian") {
        h.format = PlyFormat::kBinaryLittle;
      } else if (fmt == "binary_big_endian") {
        h.format = PlyFormat::kBinaryBig;
      } else {
        Fail(source, ": unknown PLY format '", EscapeForMessage(fmt), "'");
      }
      if (version != "1.0")
        Fail(source, ": unsupported PLY version '", EscapeForMessage(version), "'");
      have_format = true;
    } else if (word == "element") {
      PlyElement e;
      std::string count;
      in >> e.name >> count;
      if (e.name.empty() || count.empty() ||
          count.find_first_not_of("0123456789") != std::string::npos || count.size() > 18) {
        Fail(source, ": bad PLY element line ", line_no, ": '", EscapeForMessage(line), "'");
      }
      e.count = std::stoull(count);
      h.elements.push_back(std::move(e));
    } else if (word == "property") {
      if (h.elements.empty())
        Fail(source, ": PLY property before any element (line ", line_no, ")");
      PlyElement& e = h.elements.back();
      if (e.properties.size() >= kMaxProperties) Fail(source, ": too many PLY properties");
      PlyProperty p;
      std::string type;
      in >> type;
      bool ok = true;
      if (type == "list") {
        std::string count_type, item_type;
        in >> count_type >> item_type;
        p.is_list = true;
        ok = ParseType(count_type, &p.count_type) && !IsFloatType(p.count_type) &&
             ParseType(item_type, &p.type);
      } else {
        ok = ParseType(type, &p.type);
      }
      in >> p.name;
      if (!ok || p.name.empty()) {
        Fail(source, ": bad PLY property line ", line_no, ": '", EscapeForMessage(line), "'");
      }
      e.properties.push_back(std::move(p));
    } else {
      Fail(source, ": unknown PLY header keyword '", EscapeForMessage(word), "' (line ", line_no,
           ")");
    }
  }
}

// Reads values one at a time from the body, with bounds checks on every read.
class BodyReader {
 public:
  BodyReader(const std::string& bytes, size_t offset, PlyFormat format, const std::string& source)
      : bytes_(bytes), pos_(offset), format_(format), source_(source) {}

  double Read(PlyType type) {
    return format_ == PlyFormat::kAscii ? ReadAscii() : ReadBinary(type);
  }

  // A list length, validated.
  uint64_t ReadCount(PlyType type) {
    const double v = Read(type);
    if (!(v >= 0) || v > static_cast<double>(kMaxListLength) || v != std::floor(v)) {
      Fail(source_, ": bad PLY list length ", v, " at byte ", pos_);
    }
    return static_cast<uint64_t>(v);
  }

  // Skips `n` fixed-size binary records of `stride` bytes.
  void SkipBinary(uint64_t n, size_t stride) {
    if (stride != 0 && n > (bytes_.size() - pos_) / stride) Truncated();
    pos_ += static_cast<size_t>(n) * stride;
  }

  size_t remaining() const { return bytes_.size() - pos_; }

 private:
  [[noreturn]] void Truncated() const {
    Fail(source_, ": PLY data is truncated (at byte ", pos_, " of ", bytes_.size(), ")");
  }

  double ReadBinary(PlyType type) {
    const size_t n = TypeSize(type);
    if (n > remaining()) Truncated();
    unsigned char b[8];
    std::memcpy(b, bytes_.data() + pos_, n);
    pos_ += n;
    const bool little = format_ == PlyFormat::kBinaryLittle;
    uint64_t u = 0;
    for (size_t i = 0; i < n; ++i) u |= uint64_t{b[little ? i : n - 1 - i]} << (8 * i);
    switch (type) {
      case PlyType::kInt8:
        return static_cast<int8_t>(static_cast<uint8_t>(u));
      case PlyType::kUint8:
        return static_cast<uint8_t>(u);
      case PlyType::kInt16:
        return static_cast<int16_t>(static_cast<uint16_t>(u));
      case PlyType::kUint16:
        return static_cast<uint16_t>(u);
      case PlyType::kInt32:
        return static_cast<int32_t>(static_cast<uint32_t>(u));
      case PlyType::kUint32:
        return static_cast<uint32_t>(u);
      case PlyType::kFloat32: {
        const uint32_t u32 = static_cast<uint32_t>(u);
        float f;
        std::memcpy(&f, &u32, 4);
        return f;
      }
      case PlyType::kFloat64: {
        double d;
        std::memcpy(&d, &u, 8);
        return d;
      }
    }
    return 0;
  }

  double ReadAscii() {
    while (pos_ < bytes_.size() && std::isspace(static_cast<unsigned char>(bytes_[pos_]))) ++pos_;
    const size_t start = pos_;
    while (pos_ < bytes_.size() && !std::isspace(static_cast<unsigned char>(bytes_[pos_]))) ++pos_;
    if (pos_ == start) Truncated();
    const std::string token = bytes_.substr(start, std::min<size_t>(pos_ - start, 64));
    char* end = nullptr;
    const double v = std::strtod(token.c_str(), &end);
    if (pos_ - start > 64 || end != token.c_str() + token.size()) {
      Fail(source_, ": bad PLY number '", EscapeForMessage(token), "' at byte ", start);
    }
    return v;
  }

  const std::string& bytes_;
  size_t pos_;
  PlyFormat format_;
  const std::string& source_;
};

int FindProperty(const PlyElement& e, const char* name) {
  for (size_t i = 0; i < e.properties.size(); ++i) {
    if (!e.properties[i].is_list && e.properties[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

void SkipElement(const PlyElement& e, PlyFormat format, BodyReader* in) {
  if (e.properties.empty()) return;  // holds no data, whatever its count
  bool fixed = format != PlyFormat::kAscii;
  size_t stride = 0;
  for (const PlyProperty& p : e.properties) {
    fixed = fixed && !p.is_list;
    stride += TypeSize(p.type);
  }
  if (fixed) {
    in->SkipBinary(e.count, stride);
    return;
  }
  for (uint64_t r = 0; r < e.count; ++r) {
    for (const PlyProperty& p : e.properties) {
      const uint64_t n = p.is_list ? in->ReadCount(p.count_type) : 1;
      for (uint64_t k = 0; k < n; ++k) in->Read(p.type);
    }
  }
}

}  // namespace

PointCloud ParsePly(const std::string& bytes, const std::string& source) {
  const Header h = ParseHeader(bytes, source);
  BodyReader in(bytes, h.body_offset, h.format, source);
  for (const PlyElement& e : h.elements) {
    if (e.name != "vertex") {
      SkipElement(e, h.format, &in);
      continue;
    }
    const int x = FindProperty(e, "x"), y = FindProperty(e, "y"), z = FindProperty(e, "z");
    if (x < 0 || y < 0 || z < 0) Fail(source, ": PLY vertex element has no x, y, z properties");
    const int nx = FindProperty(e, "nx"), ny = FindProperty(e, "ny"), nz = FindProperty(e, "nz");
    const int r = FindProperty(e, "red"), g = FindProperty(e, "green"), b = FindProperty(e, "blue");
    const int conf = FindProperty(e, "confidence");
    const bool has_normals = nx >= 0 && ny >= 0 && nz >= 0;
    const bool has_rgb = r >= 0 && g >= 0 && b >= 0;
    // A record takes at least its fixed-size bytes (binary) or two per value (ascii), so a count
    // the data cannot hold fails before anything is allocated.
    size_t min_record = 0;
    for (const PlyProperty& p : e.properties) {
      min_record += h.format == PlyFormat::kAscii ? 2 : TypeSize(p.is_list ? p.count_type : p.type);
    }
    if (min_record == 0 || e.count > (in.remaining() + 1) / min_record) {
      Fail(source, ": PLY declares ", e.count, " vertices but holds ", in.remaining(),
           " bytes of data");
    }
    PointCloud cloud;
    const size_t n = static_cast<size_t>(e.count);
    cloud.xyz.resize(3 * n);
    if (has_normals) cloud.normals.resize(3 * n);
    if (has_rgb) cloud.rgb.resize(3 * n);
    if (conf >= 0) cloud.confidence.resize(n);
    std::vector<double> values(e.properties.size());
    for (size_t i = 0; i < n; ++i) {
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const PlyProperty& p = e.properties[k];
        if (!p.is_list) {
          values[k] = in.Read(p.type);
          continue;
        }
        const uint64_t len = in.ReadCount(p.count_type);
        for (uint64_t j = 0; j < len; ++j) in.Read(p.type);
      }
      for (int c = 0; c < 3; ++c)
        cloud.xyz[3 * i + c] = ToFloat(values[(c == 0 ? x : c == 1 ? y : z)]);
      if (has_normals) {
        cloud.normals[3 * i] = ToFloat(values[nx]);
        cloud.normals[3 * i + 1] = ToFloat(values[ny]);
        cloud.normals[3 * i + 2] = ToFloat(values[nz]);
      }
      if (has_rgb) {
        const int ch[3] = {r, g, b};
        for (int c = 0; c < 3; ++c) {
          cloud.rgb[3 * i + c] = ToColour(values[ch[c]], IsFloatType(e.properties[ch[c]].type));
        }
      }
      if (conf >= 0) cloud.confidence[i] = ToFloat(values[conf]);
    }
    return cloud;
  }
  Fail(source, ": PLY has no vertex element");
}

PointCloud ReadPly(const std::string& path) { return ParsePly(ReadFile(path), path); }

}  // namespace test3r::io
