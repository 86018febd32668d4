#include "diag/exr_format.h"

#include <algorithm>
#include <bit>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace pinnbake::diag {

namespace {

template <class T>
void put(std::string& out, T v) {
  static_assert(std::endian::native == std::endian::little, "EXR is little-endian");
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

// The values' bytes, one after the other.
template <class... T>
std::string packed(T... values) {
  std::string out;
  (put(out, values), ...);
  return out;
}

void put_name(std::string& out, const std::string& name) {
  if (name.empty() || name.size() > 255 || name.find('\0') != std::string::npos)
    throw std::runtime_error("EXR: cannot name an attribute or channel \"" + name + "\"");
  out += name;
  out += '\0';
}

}  // namespace

ExrHeaderWriter::ExrHeaderWriter() {
  put<std::uint32_t>(bytes_, 20000630);  // the magic number: 76 2f 31 01
  // Version 2, single-part scanline; bit 10: names may be up to 255 bytes ("pinnbake.<layer>.iterations"
  // passes 31 for a layer of 48).
  put<std::uint32_t>(bytes_, 2 | (1u << 10));
}

void ExrHeaderWriter::attribute(const std::string& name, const char* type, std::string_view value) {
  put_name(bytes_, name);
  bytes_ += type;
  bytes_ += '\0';
  if (value.size() > static_cast<std::size_t>(INT32_MAX)) throw std::runtime_error("EXR: attribute " + name + " is too large");
  put<std::int32_t>(bytes_, static_cast<std::int32_t>(value.size()));
  bytes_.append(value);
}

void ExrHeaderWriter::string(const std::string& name, std::string_view value) { attribute(name, "string", value); }

void ExrHeaderWriter::string_vector(const std::string& name, const std::vector<std::string>& values) {
  std::string v;
  for (const std::string& s : values) {
    put<std::int32_t>(v, static_cast<std::int32_t>(s.size()));
    v += s;
  }
  attribute(name, "stringvector", v);
}

void ExrHeaderWriter::float_vector(const std::string& name, const std::vector<float>& values) {
  attribute(name, "floatvector", {reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float)});
}

void ExrHeaderWriter::integer(const std::string& name, std::int32_t value) { attribute(name, "int", packed(value)); }

void ExrHeaderWriter::real(const std::string& name, float value) { attribute(name, "float", packed(value)); }

void ExrHeaderWriter::v2f(const std::string& name, float x, float y) { attribute(name, "v2f", packed(x, y)); }

void ExrHeaderWriter::box2i(const std::string& name, std::int32_t x_min, std::int32_t y_min, std::int32_t x_max, std::int32_t y_max) {
  attribute(name, "box2i", packed(x_min, y_min, x_max, y_max));
}

void ExrHeaderWriter::compression(std::uint8_t code) { attribute("compression", "compression", packed(code)); }

void ExrHeaderWriter::increasing_y() { attribute("lineOrder", "lineOrder", packed(std::uint8_t{0})); }

void ExrHeaderWriter::float_channels(const std::vector<std::string>& sorted_names) {
  std::string v;
  for (std::size_t i = 0; i < sorted_names.size(); ++i) {
    if (i > 0 && !(sorted_names[i - 1] < sorted_names[i])) throw std::runtime_error("EXR: channels not sorted: " + sorted_names[i]);
    put_name(v, sorted_names[i]);
    put<std::int32_t>(v, 2);     // FLOAT
    put<std::uint8_t>(v, 0);     // pLinear: 0, losses are not perceptual quantities
    v.append(3, '\0');           // reserved
    put<std::int32_t>(v, 1);     // x sampling
    put<std::int32_t>(v, 1);     // y sampling
  }
  v += '\0';
  attribute("channels", "chlist", v);
}

std::string ExrHeaderWriter::finish() {
  bytes_ += '\0';
  return std::move(bytes_);
}

void zip_predict(const std::uint8_t* src, std::size_t n, std::uint8_t* out) {
  if (n == 0) return;
  // out[k] = src[2k] for the first half, out[half + k] = src[2k + 1] for the second, each then minus its
  // predecessor in out (+128): for k >= 1 that predecessor is src[2k - 2], resp. src[2k - 1], so one pass
  // over src, two bytes at a time, reads nothing it has written.
  const std::size_t half = (n + 1) / 2;
  std::uint8_t* even = out;
  std::uint8_t* odd = out + half;
  even[0] = src[0];
  std::size_t k = 1;
#if defined(__SSE2__)
  // 16 pairs at a time: the pairs' bytes minus the pairs' one before (a 16-bit lane's low byte is the even
  // one), split into evens and odds by packing; + 128 is a flip of the top bit.
  const __m128i low = _mm_set1_epi16(0x00FF), flip = _mm_set1_epi8(static_cast<char>(0x80));
  for (; k + 16 <= n / 2; k += 16) {
    const std::uint8_t* p = src + 2 * k;
    const __m128i d0 = _mm_sub_epi8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)),
                                    _mm_loadu_si128(reinterpret_cast<const __m128i*>(p - 2)));
    const __m128i d1 = _mm_sub_epi8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 16)),
                                    _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 14)));
    const __m128i e = _mm_packus_epi16(_mm_and_si128(d0, low), _mm_and_si128(d1, low));
    const __m128i o = _mm_packus_epi16(_mm_srli_epi16(d0, 8), _mm_srli_epi16(d1, 8));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(even + k), _mm_xor_si128(e, flip));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(odd + k), _mm_xor_si128(o, flip));
  }
#endif
  for (; k < n / 2; ++k) {
    even[k] = static_cast<std::uint8_t>(src[2 * k] - src[2 * k - 2] + 128);
    odd[k] = static_cast<std::uint8_t>(src[2 * k + 1] - src[2 * k - 1] + 128);
  }
  // An odd n has one even byte more than odd ones, the last byte.
  if (n % 2 && n > 1) even[half - 1] = static_cast<std::uint8_t>(src[n - 1] - src[n - 3] + 128);
  // The first odd byte follows the last even one.
  if (n > 1) odd[0] = static_cast<std::uint8_t>(src[1] - src[2 * (half - 1)] + 128);
}

bool zip_unpack(std::string_view packed, std::size_t n, std::vector<std::uint8_t>& scratch, std::uint8_t* out) {
  if (packed.size() == n) {
    std::copy(packed.begin(), packed.end(), out);
    return true;
  }
  if (n > std::numeric_limits<uLong>::max() || packed.size() > std::numeric_limits<uLong>::max()) return false;
  scratch.resize(n);
  uLongf got = static_cast<uLongf>(n);
  if (uncompress(scratch.data(), &got, reinterpret_cast<const Bytef*>(packed.data()), static_cast<uLong>(packed.size())) != Z_OK ||
      got != n)
    return false;
  // Undo the differences (a running sum), then merge the halves: out[2k] = t[k], out[2k + 1] = t[half + k].
  std::uint8_t* t = scratch.data();
  for (std::size_t i = 1; i < n; ++i) t[i] = static_cast<std::uint8_t>(t[i] + t[i - 1] - 128);
  const std::size_t half = (n + 1) / 2;
  for (std::size_t k = 0; k < n / 2; ++k) {
    out[2 * k] = t[k];
    out[2 * k + 1] = t[half + k];
  }
  if (n % 2) out[n - 1] = t[half - 1];
  return true;
}

ZipChunkPacker::ZipChunkPacker(int level) {
  // compress2's parameters: a 32 KB window (15 bits), memory level 8, the default strategy.
  if (deflateInit2(&z_, level, Z_DEFLATED, 15, 8, Z_DEFAULT_STRATEGY) != Z_OK)
    throw std::runtime_error("zlib: cannot set up deflate" + std::string(z_.msg ? std::string(": ") + z_.msg : ""));
}

ZipChunkPacker::~ZipChunkPacker() { deflateEnd(&z_); }

std::string_view ZipChunkPacker::pack(const std::uint8_t* raw, std::size_t n) {
  if (n > std::numeric_limits<uInt>::max() / 2) throw std::runtime_error("zlib: chunk of " + std::to_string(n) + " bytes");
  predicted_.resize(n);
  zip_predict(raw, n, predicted_.data());
  out_.resize(deflateBound(&z_, static_cast<uLong>(n)));
  if (deflateReset(&z_) != Z_OK) throw std::runtime_error("zlib: cannot reset deflate");
  z_.next_in = predicted_.data();
  z_.avail_in = static_cast<uInt>(n);
  z_.next_out = out_.data();
  z_.avail_out = static_cast<uInt>(out_.size());
  if (deflate(&z_, Z_FINISH) != Z_STREAM_END)
    throw std::runtime_error("zlib: deflate failed" + std::string(z_.msg ? std::string(": ") + z_.msg : ""));
  if (z_.total_out >= n) return {reinterpret_cast<const char*>(raw), n};
  return {reinterpret_cast<const char*>(out_.data()), static_cast<std::size_t>(z_.total_out)};
}

}  // namespace pinnbake::diag
