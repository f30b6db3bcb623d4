#include "test3r/util/fs.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include "test3r/util/error.h"

namespace test3r {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("cannot open ", path, ": ", std::strerror(errno));
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) Fail("cannot read ", path);
  return bytes;
}

static std::string TempNameFor(const std::string& path) {
  std::random_device rd;
  return path + ".tmp" + std::to_string(::getpid()) + "_" + std::to_string(rd() % 100000);
}

void WriteFileAtomic(const std::string& path,
                     const std::function<void(const std::string& tmp_path)>& writer) {
  const std::string tmp = TempNameFor(path);
  try {
    writer(tmp);
  } catch (...) {
    std::remove(tmp.c_str());
    throw;
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    Fail("cannot write ", path, ": ", ec.message());
  }
}

void WriteFileAtomic(const std::string& path, const std::string& bytes) {
  WriteFileAtomic(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) Fail("cannot write ", path, ": ", std::strerror(errno));
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) Fail("cannot write ", path, ": write failed");
  });
}

namespace {
// Creates and removes a probe directory: access(W_OK) says yes to root on read-only or virtual
// file systems (/proc, a read-only mount) where the run would fail only at its end.
bool CanCreateIn(const std::filesystem::path& dir) {
  if (::access(dir.c_str(), W_OK | X_OK) != 0) return false;
  std::string probe = (dir / ".test3r-write-check-XXXXXX").string();
  if (::mkdtemp(probe.data()) == nullptr) return false;
  ::rmdir(probe.c_str());
  return true;
}
}  // namespace

void CheckOutputDirectory(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path p = fs::absolute(dir, ec);
  if (ec || dir.empty()) Fail("cannot create output directory ", dir);
  if (fs::exists(p, ec) && !fs::is_directory(p, ec)) Fail("cannot create output directory ", dir);
  while (!fs::exists(p, ec) && p.has_parent_path() && p.parent_path() != p) p = p.parent_path();
  if (!fs::is_directory(p, ec)) Fail("cannot create output directory ", dir);
  if (!CanCreateIn(p)) Fail("output directory ", dir, " is not writable");
}

void CheckOutputFile(const std::string& path, const std::string& what) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path p = fs::absolute(path, ec);
  if (ec || path.empty()) Fail(what, " ", path, ": not a file path");
  if (fs::is_directory(p, ec)) Fail(what, " ", path, ": is a directory");
  const fs::path dir = p.parent_path();
  if (!fs::is_directory(dir, ec)) Fail(what, " ", path, ": no directory ", dir.string());
  if (!CanCreateIn(dir)) Fail(what, " ", path, ": directory ", dir.string(), " is not writable");
}

MappedFile::MappedFile(const std::string& path) : path_(path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) Fail("cannot open ", path, ": ", std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    Fail("cannot open ", path, ": not a regular file");
  }
  size_ = static_cast<size_t>(st.st_size);
  if (size_ > 0) {
    void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
    if (p == MAP_FAILED) {
      ::close(fd);
      Fail("cannot map ", path, ": ", std::strerror(errno));
    }
    data_ = static_cast<const char*>(p);
  }
  ::close(fd);
}

MappedFile::~MappedFile() {
  if (data_) ::munmap(const_cast<char*>(data_), size_);
}

}  // namespace test3r
