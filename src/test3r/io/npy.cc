#include "test3r/io/npy.h"

#include <torch/torch.h>

#include <cstring>
#include <fstream>
#include <regex>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace test3r::io {

namespace {

const char* Descr(at::ScalarType t) {
  switch (t) {
    case torch::kFloat32:
      return "<f4";
    case torch::kFloat64:
      return "<f8";
    case torch::kUInt8:
      return "|u1";
    case torch::kInt64:
      return "<i8";
    case torch::kInt32:
      return "<i4";
    case torch::kBool:
      return "|b1";
    default:
      return nullptr;
  }
}

// CRC-32 (zip's polynomial), for the npz container.
uint32_t Crc32(const std::string& data) {
  static uint32_t table[256];
  static bool init = false;
  if (!init) {
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      table[i] = c;
    }
    init = true;
  }
  uint32_t crc = 0xFFFFFFFFu;
  for (unsigned char ch : data) crc = table[(crc ^ ch) & 0xFF] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFu;
}

void Put16(std::string& s, uint32_t v) {
  s.push_back(static_cast<char>(v & 0xff));
  s.push_back(static_cast<char>((v >> 8) & 0xff));
}
void Put32(std::string& s, uint32_t v) {
  Put16(s, v & 0xffff);
  Put16(s, v >> 16);
}

}  // namespace

std::string NpyBytes(const at::Tensor& tensor_in) {
  at::Tensor t = tensor_in.detach().to(torch::kCPU).contiguous();
  if (t.scalar_type() == torch::kFloat16 || t.scalar_type() == torch::kBFloat16)
    t = t.to(torch::kFloat32);
  const char* descr = Descr(t.scalar_type());
  if (!descr) Fail("cannot write dtype ", c10::toString(t.scalar_type()), " to .npy");
  std::string shape = "(";
  for (int64_t i = 0; i < t.dim(); ++i)
    shape += std::to_string(t.size(i)) + (t.dim() == 1 ? "," : (i + 1 < t.dim() ? ", " : ""));
  shape += ")";
  std::string header =
      std::string("{'descr': '") + descr + "', 'fortran_order': False, 'shape': " + shape + ", }";
  // Pad so that the data starts on a 64-byte boundary, header ends with '\n'.
  const size_t preamble = 10;
  while ((preamble + header.size() + 1) % 64 != 0) header.push_back(' ');
  header.push_back('\n');
  std::string out = "\x93NUMPY";
  out.push_back(1);
  out.push_back(0);
  Put16(out, static_cast<uint32_t>(header.size()));
  out += header;
  out.append(static_cast<const char*>(t.data_ptr()), t.nbytes());
  return out;
}

void SaveNpy(const std::string& path, const at::Tensor& tensor) {
  WriteFileAtomic(path, NpyBytes(tensor));
}

at::Tensor LoadNpy(const std::string& path) {
  const std::string bytes = ReadFile(path);
  if (bytes.size() < 10 || bytes.compare(0, 6, "\x93NUMPY") != 0) Fail(path, ": not a .npy file");
  const int major = static_cast<unsigned char>(bytes[6]);
  size_t header_len = 0, offset = 0;
  if (major == 1) {
    header_len = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) Fail(path, ": truncated .npy header");
    for (int i = 0; i < 4; ++i)
      header_len |= static_cast<size_t>(static_cast<unsigned char>(bytes[8 + i])) << (8 * i);
    offset = 12;
  } else {
    Fail(path, ": unsupported .npy version ", major);
  }
  if (offset + header_len > bytes.size()) Fail(path, ": truncated .npy header");
  const std::string header = bytes.substr(offset, header_len);
  std::smatch m;
  if (!std::regex_search(header, m, std::regex(R"('descr':\s*'([<|>]?[a-z]\d+)')")))
    Fail(path, ": no descr in .npy header");
  const std::string descr = m[1].str();
  if (std::regex_search(header, std::regex(R"('fortran_order':\s*True)")))
    Fail(path, ": Fortran-order .npy not supported");
  if (!std::regex_search(header, m, std::regex(R"('shape':\s*\(([^)]*)\))")))
    Fail(path, ": no shape in .npy header");
  std::vector<int64_t> shape;
  const std::string dims = m[1].str();
  std::regex num(R"(\d+)");
  for (auto it = std::sregex_iterator(dims.begin(), dims.end(), num); it != std::sregex_iterator();
       ++it) {
    shape.push_back(std::stoll(it->str()));
  }
  at::ScalarType type;
  if (descr == "<f4")
    type = torch::kFloat32;
  else if (descr == "<f8")
    type = torch::kFloat64;
  else if (descr == "|u1" || descr == "u1")
    type = torch::kUInt8;
  else if (descr == "<i8")
    type = torch::kInt64;
  else if (descr == "<i4")
    type = torch::kInt32;
  else if (descr == "|b1")
    type = torch::kBool;
  else
    Fail(path, ": unsupported .npy dtype ", descr);
  at::Tensor t = torch::empty(shape, torch::TensorOptions().dtype(type));
  const size_t data_offset = offset + header_len;
  if (bytes.size() - data_offset != t.nbytes())
    Fail(path, ": .npy data size does not match its shape");
  std::memcpy(t.data_ptr(), bytes.data() + data_offset, t.nbytes());
  return t;
}

void SaveNpz(const std::string& path, const std::map<std::string, at::Tensor>& arrays) {
  std::string zip, central;
  uint32_t count = 0;
  for (const auto& [name, tensor] : arrays) {
    const std::string member = name + ".npy";
    const std::string data = NpyBytes(tensor);
    const uint32_t crc = Crc32(data);
    const uint32_t local_offset = static_cast<uint32_t>(zip.size());
    if (zip.size() + data.size() > 0xFFFFFFF0u)
      Fail(path, ": arrays too large for a non-zip64 .npz");
    // Local file header, stored (no compression).
    Put32(zip, 0x04034b50);
    Put16(zip, 20);
    Put16(zip, 0);
    Put16(zip, 0);
    Put16(zip, 0);
    Put16(zip, 0x21);
    Put32(zip, crc);
    Put32(zip, static_cast<uint32_t>(data.size()));
    Put32(zip, static_cast<uint32_t>(data.size()));
    Put16(zip, static_cast<uint32_t>(member.size()));
    Put16(zip, 0);
    zip += member;
    zip += data;
    Put32(central, 0x02014b50);
    Put16(central, 20);
    Put16(central, 20);
    Put16(central, 0);
    Put16(central, 0);
    Put16(central, 0);
    Put16(central, 0x21);
    Put32(central, crc);
    Put32(central, static_cast<uint32_t>(data.size()));
    Put32(central, static_cast<uint32_t>(data.size()));
    Put16(central, static_cast<uint32_t>(member.size()));
    Put16(central, 0);
    Put16(central, 0);
    Put16(central, 0);
    Put16(central, 0);
    Put32(central, 0);
    Put32(central, local_offset);
    central += member;
    ++count;
  }
  const uint32_t central_offset = static_cast<uint32_t>(zip.size());
  zip += central;
  Put32(zip, 0x06054b50);
  Put16(zip, 0);
  Put16(zip, 0);
  Put16(zip, count);
  Put16(zip, count);
  Put32(zip, static_cast<uint32_t>(central.size()));
  Put32(zip, central_offset);
  Put16(zip, 0);
  WriteFileAtomic(path, zip);
}

}  // namespace test3r::io
