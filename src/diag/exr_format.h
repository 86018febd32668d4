// The pieces of the OpenEXR file format the diagnostics writer (diag/exr.cpp) writes itself: the header of
// a single-part scanline file, and the ZIP compression of one chunk (ZIP: 16-row chunks, ZIPS: 1-row); the
// reader takes ZIP chunks apart here too. OpenEXRCore (3.1) did both, and did not scale: its coding
// pipelines count a chunk's channels in an int16_t, so a 10,000-node file (80,000 channels) failed to
// write and to read ("Mismatch in channel counts: stored 14464, incoming 80000"), and it inserts every
// attribute and channel into its lists by a linear scan of string compares, 25 s of a 35 s 10,000-node
// bake. OpenEXR's C++ library reads what this writes (the tests), and OpenEXRCore still reads it.
//
// Header (OpenEXR's "OpenEXR File Layout"): the magic number, the version (2) with the long-names flag,
// then attributes, each its name, NUL, its type name, NUL, its size (int32) and its value, in the order
// they are added; a NUL ends the header. After it, the chunks' offset table, then the chunks.
//
// ZIP (OpenEXR's ImfZipCompressor, OpenEXRCore's internal_zip.c): the chunk's uncompressed bytes (its
// scanlines, each its channels in name order, little-endian) are split into the bytes at even and at
// odd offsets, the even ones first; each byte but the first is replaced by its difference from the one
// before plus 128 (mod 256); the result is deflated into a zlib stream. A chunk that would not shrink
// is stored as it is: a reader takes a chunk as large as its raw data for uncompressed. Done here in one
// pass with one reset deflate state, where OpenEXRCore takes two passes a byte and a branch at a time and
// sets up a deflate state (~270 KB, its hash table cleared) per chunk; the bytes are the same as
// OpenEXRCore's (zlib's compress2 is deflate with these parameters).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <zlib.h>

namespace pinnbake::diag {

// A single-part scanline file's header, attribute after attribute. Throws std::runtime_error for a name
// the format cannot hold (empty, with a NUL, or over 255 bytes).
class ExrHeaderWriter {
 public:
  ExrHeaderWriter();
  void string(const std::string& name, std::string_view value);
  void string_vector(const std::string& name, const std::vector<std::string>& values);
  void float_vector(const std::string& name, const std::vector<float>& values);
  void integer(const std::string& name, std::int32_t value);
  void real(const std::string& name, float value);
  void v2f(const std::string& name, float x, float y);
  void box2i(const std::string& name, std::int32_t x_min, std::int32_t y_min, std::int32_t x_max, std::int32_t y_max);
  // compression: the format's code (ZIPS 2, ZIP 3); line order increasing y.
  void compression(std::uint8_t code);
  void increasing_y();
  // "channels": FLOAT channels without subsampling, pLinear 0, in the order given, which
  // must be the names' sorted (byte) order.
  void float_channels(const std::vector<std::string>& sorted_names);
  // The header's bytes, ended.
  std::string finish();

 private:
  void attribute(const std::string& name, const char* type, std::string_view value);
  std::string bytes_;
};

inline constexpr std::uint8_t kExrZips = 2, kExrZip = 3;

// Split and difference n bytes of src into out (n bytes), as above.
void zip_predict(const std::uint8_t* src, std::size_t n, std::uint8_t* out);

// A reader's side: a chunk's bytes as stored (packed) into its n raw bytes, out. A chunk of n bytes is
// stored as it is; otherwise packed must inflate to exactly n bytes. scratch is reused between calls.
// False for a chunk that is not that (corrupt or truncated).
bool zip_unpack(std::string_view packed, std::size_t n, std::vector<std::uint8_t>& scratch, std::uint8_t* out);

class ZipChunkPacker {
 public:
  // level: zlib's 1 (fastest) to 9. Throws std::runtime_error if zlib cannot set up.
  explicit ZipChunkPacker(int level);
  ~ZipChunkPacker();
  ZipChunkPacker(const ZipChunkPacker&) = delete;
  ZipChunkPacker& operator=(const ZipChunkPacker&) = delete;
  // The chunk's bytes as the file stores them; valid until the next call. Throws std::runtime_error on a
  // zlib failure.
  std::string_view pack(const std::uint8_t* raw, std::size_t n);

 private:
  z_stream z_{};
  std::vector<std::uint8_t> predicted_, out_;
};

}  // namespace pinnbake::diag
