// File helpers shared by every writer: atomic replace and whole-file reads.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace pinnbake {

// Writes bytes to a temporary file in path's folder and renames it over path, so readers (and a
// pinnbake that fails half-way) see either the old file or the complete new one; the temporary is
// fsynced before the rename, so that holds after a power loss too. An existing path that already holds
// exactly these bytes (and is what the rename would make: a regular 0644 file of ours with one link) is
// kept and only gets its times set to now: a re-bake of an unchanged input rewrites nothing but its
// report. Throws Error(io) naming path.
void write_file_atomic(const std::string& path, std::string_view bytes);

// The same for an output too large to hold in memory (a 10,000-node EXR): written piecewise at offsets
// into the temporary, which commit() fsyncs and renames over path (or drops, when path already holds its
// bytes, as above); destroyed uncommitted (an error on the way), the temporary is removed. Throws
// Error(io) naming path.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  void write_at(std::uint64_t offset, const char* data, std::size_t n);
  void commit();
  const std::string& path() const { return path_; }

 private:
  std::string path_, tmp_;
  int fd_ = -1;
};

// All n bytes at offset through pwrite / pread, resuming short transfers and EINTR. False on failure,
// errno set (0 for a read that reached the end of the file first).
bool write_all_at(int fd, const char* data, std::size_t n, std::uint64_t offset);
bool read_all_at(int fd, char* out, std::size_t n, std::uint64_t offset);

// Throws Error(io) naming path.
std::string read_file(const std::string& path);

// True when both paths name the same file, also when neither exists yet (compared canonically).
bool same_file(const std::string& a, const std::string& b);

// Lower-case hex SHA-256 of bytes / of a file's contents (reports name inputs and outputs by it).
std::string sha256_hex(std::string_view bytes);

}  // namespace pinnbake
