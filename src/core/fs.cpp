#include "core/fs.h"

// The low-level SHA256_* calls are deprecated in OpenSSL 3 in favour of EVP, but EVP_Digest (and
// SHA256(), which wraps it) pull the whole provider machinery out of the static libcrypto: 4.4 MB of
// code and ~100 more page faults at every start. These pull only the hash.
#define OPENSSL_SUPPRESS_DEPRECATED
#include <openssl/sha.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>
#include <utility>

#include "core/error.h"

namespace pinnbake {

namespace fs = std::filesystem;

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {
  const fs::path target(path_);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  tmp_ = (dir / ("." + target.filename().string() + ".tmp-XXXXXX")).string();
  fd_ = ::mkstemp(tmp_.data());
  if (fd_ < 0) fail(Exit::io, path_ + ": cannot create a temporary file: " + std::strerror(errno));
}

AtomicFile::~AtomicFile() {
  if (fd_ < 0) return;
  ::close(fd_);
  ::unlink(tmp_.c_str());
}

bool write_all_at(int fd, const char* p, std::size_t left, std::uint64_t offset) {
  while (left > 0) {
    const ssize_t n = ::pwrite(fd, p, left, static_cast<off_t>(offset));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    offset += static_cast<std::uint64_t>(n);
    left -= static_cast<std::size_t>(n);
  }
  return true;
}

bool read_all_at(int fd, char* out, std::size_t left, std::uint64_t offset) {
  while (left > 0) {
    const ssize_t n = ::pread(fd, out, left, static_cast<off_t>(offset));
    if (n < 0 && errno == EINTR) continue;
    if (n == 0) errno = 0;
    if (n <= 0) return false;
    out += n;
    offset += static_cast<std::uint64_t>(n);
    left -= static_cast<std::size_t>(n);
  }
  return true;
}

void AtomicFile::write_at(std::uint64_t offset, const char* p, std::size_t n) {
  if (!write_all_at(fd_, p, n, offset)) fail(Exit::io, path_ + ": cannot write: " + std::strerror(errno));
}

namespace {

// An existing output that already holds the new bytes stays: no temporary renamed over it, no fsync of
// one, no freeing of its blocks (on the test machines' ext4, without a journal and mounted with discard,
// that is a synchronous discard: 0.2-0.4 ms per file, besides the fsync's 0.3-1 ms). A re-bake of an
// unchanged input writes identical glTF and EXR bytes (bakes are deterministic), so only its report,
// whose timings change, is replaced. Only a file a replacement would make again is kept: a regular file
// (not a symlink), one link, mode 0644, ours; its times are set to now, as a replacement's would be, so
// make-style tools see it as new. matches(offset, old, n) says whether the new bytes at offset are the n
// old ones; false for "write them": any difference or doubt.
template <class Matches>
bool keep_identical(const std::string& path, std::uint64_t size, const Matches& matches) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) return false;
  struct stat st{};
  bool same = ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_nlink == 1 && (st.st_mode & 07777) == 0644 &&
              st.st_uid == ::geteuid() && static_cast<std::uint64_t>(st.st_size) == size;
  constexpr std::size_t kBlock = std::size_t{1} << 16;
  std::string old(same ? static_cast<std::size_t>(std::min<std::uint64_t>(size, kBlock)) : 0, '\0');
  for (std::uint64_t at = 0; same && at < size; at += kBlock) {
    const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(kBlock, size - at));
    same = read_all_at(fd, old.data(), n, at) && matches(at, old.data(), n);
  }
  same = same && ::futimens(fd, nullptr) == 0;
  ::close(fd);
  return same;
}

}  // namespace

void AtomicFile::commit() {
  struct stat st{};
  std::string now;
  const bool kept = ::fstat(fd_, &st) == 0 &&
                    keep_identical(path_, static_cast<std::uint64_t>(st.st_size), [&](std::uint64_t at, const char* old, std::size_t n) {
                      now.resize(n);
                      return read_all_at(fd_, now.data(), n, at) && std::memcmp(now.data(), old, n) == 0;
                    });
  if (kept) {
    ::close(fd_);
    fd_ = -1;
    ::unlink(tmp_.c_str());
    return;
  }
  // The data must be on disk before the rename is: otherwise a power loss can leave the new name
  // pointing at a file whose blocks never arrived, and an existing output replaced by an empty one. It
  // costs time per file (bench/README.md); durability of outputs is worth it.
  bool ok = ::fsync(fd_) == 0;
  // mkstemp creates 0600; outputs are ordinary files.
  ok = ok && ::fchmod(fd_, 0644) == 0;
  const int saved = errno;
  ok = (::close(fd_) == 0) && ok;
  fd_ = -1;
  if (!ok || std::rename(tmp_.c_str(), path_.c_str()) != 0) {
    const int err = errno ? errno : saved;
    ::unlink(tmp_.c_str());
    fail(Exit::io, path_ + ": cannot write: " + std::strerror(err));
  }
}

void write_file_atomic(const std::string& path, std::string_view bytes) {
  if (keep_identical(path, bytes.size(),
                     [&](std::uint64_t at, const char* old, std::size_t n) { return std::memcmp(bytes.data() + at, old, n) == 0; }))
    return;
  AtomicFile file(path);
  file.write_at(0, bytes.data(), bytes.size());
  file.commit();
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(Exit::io, path + ": cannot open: " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) fail(Exit::io, path + ": read error");
  return ss.str();
}

std::string sha256_hex(std::string_view bytes) {
  unsigned char digest[SHA256_DIGEST_LENGTH];
  SHA256_CTX ctx;
  SHA256_Init(&ctx);
  SHA256_Update(&ctx, bytes.data(), bytes.size());
  SHA256_Final(digest, &ctx);
  static const char* hex = "0123456789abcdef";
  std::string s;
  for (int i = 0; i < SHA256_DIGEST_LENGTH; ++i) {
    s += hex[digest[i] >> 4];
    s += hex[digest[i] & 15];
  }
  return s;
}

namespace {

// Canonical form for "is this the same file" checks on paths that may not exist yet.
fs::path canonical_or_self(const fs::path& p) {
  std::error_code ec;
  fs::path c = fs::weakly_canonical(fs::absolute(p, ec), ec);
  return ec ? p : c;
}

}  // namespace

bool same_file(const std::string& a, const std::string& b) {
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec) && fs::equivalent(a, b, ec)) return true;
  return canonical_or_self(a) == canonical_or_self(b);
}

}  // namespace pinnbake
