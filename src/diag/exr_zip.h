// EXR's ZIP compression of one chunk (the file format's ZIP and ZIPS: 16-row and 1-row chunks), for the
// diagnostics writer and reader (diag/exr.cpp), which hand the packed chunks to and take them from
// OpenEXRCore's exr_write_scanline_chunk and exr_read_chunk. OpenEXRCore's own coding pipelines count a
// chunk's channels in an int16_t: a 10,000-node file (80,000 channels) failed to write and to read with
// "Mismatch in channel counts: stored 14464, incoming 80000".
//
// The format (OpenEXR's ImfZipCompressor, OpenEXRCore's internal_zip.c): the chunk's uncompressed bytes
// (its scanlines, each its channels in name order, little-endian) are split into the bytes at even and at
// odd offsets, the even ones first; each byte but the first is replaced by its difference from the one
// before plus 128 (mod 256); the result is deflated into a zlib stream. A chunk that would not shrink
// is stored as it is: a reader takes a chunk as large as its raw data for uncompressed.
//
// OpenEXRCore 3.1 also does the split and the differences a byte and a branch at a time, in two passes,
// and sets up and tears down a deflate state (~270 KB, its hash table cleared) for every chunk. This does
// both in one pass and resets one deflate state; the bytes are the same as OpenEXRCore's (zlib's
// compress2 is deflate with these parameters).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include <zlib.h>

namespace pinnbake::diag {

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
