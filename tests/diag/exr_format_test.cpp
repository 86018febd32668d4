#include "diag/exr_format.h"

#include <ImfFloatAttribute.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIntAttribute.h>
#include <ImfStringAttribute.h>
#include <ImfStringVectorAttribute.h>
#include <ImfVecAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfChannelList.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include "core/fs.h"
#include "test_util.h"

#include <cstdint>
#include <random>
#include <vector>

namespace pinnbake::diag {
namespace {

// The format's two steps as OpenEXR's ImfZipCompressor writes them: split into even and odd offsets, then
// each byte but the first minus its predecessor, + 128.
std::vector<std::uint8_t> two_pass_reference(const std::vector<std::uint8_t>& src) {
  std::vector<std::uint8_t> t;
  for (std::size_t i = 0; i < src.size(); i += 2) t.push_back(src[i]);
  for (std::size_t i = 1; i < src.size(); i += 2) t.push_back(src[i]);
  for (std::size_t i = t.size(); i-- > 1;) t[i] = static_cast<std::uint8_t>(t[i] - t[i - 1] + 128);
  return t;
}

// A reader's side: inflate, undo the differences, merge the halves.
std::vector<std::uint8_t> unpack(std::string_view packed, std::size_t n) {
  if (packed.size() == n) return {packed.begin(), packed.end()};  // stored as it is
  std::vector<std::uint8_t> t(n);
  uLongf got = static_cast<uLongf>(n);
  EXPECT_EQ(uncompress(t.data(), &got, reinterpret_cast<const Bytef*>(packed.data()), static_cast<uLong>(packed.size())), Z_OK);
  EXPECT_EQ(got, n);
  for (std::size_t i = 1; i < n; ++i) t[i] = static_cast<std::uint8_t>(t[i] + t[i - 1] - 128);
  std::vector<std::uint8_t> out(n);
  const std::size_t half = (n + 1) / 2;
  for (std::size_t i = 0; i < n; ++i) out[i] = i % 2 ? t[half + i / 2] : t[i / 2];
  return out;
}

std::vector<std::uint8_t> random_bytes(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<std::uint8_t> v(n);
  for (std::uint8_t& b : v) b = static_cast<std::uint8_t>(rng());
  return v;
}

// Floats of a smooth curve: what a waterfall row looks like, and compressible.
std::vector<std::uint8_t> smooth_floats(std::size_t count) {
  std::vector<float> f(count);
  for (std::size_t i = 0; i < count; ++i) f[i] = 1.0f + 0.001f * static_cast<float>(i % 128);
  const auto* p = reinterpret_cast<const std::uint8_t*>(f.data());
  return {p, p + count * sizeof(float)};
}

// Lengths across the 32-byte steps of the vector loop and its scalar tail, odd and even.
TEST(ZipPredict, MatchesTheTwoPassFormatForEveryLength) {
  for (std::size_t n = 0; n <= 200; ++n) {
    const std::vector<std::uint8_t> src = random_bytes(n, static_cast<unsigned>(n));
    std::vector<std::uint8_t> out(n, 0xAB);
    zip_predict(src.data(), n, out.data());
    EXPECT_EQ(out, two_pass_reference(src)) << "n = " << n;
  }
}

TEST(ZipChunkPacker, PacksWhatCompress2PacksAndAReaderUnpacksTheChunk) {
  ZipChunkPacker packer(1);
  // Chunk after chunk through one deflate state: each must come out as a fresh compress2 gives it.
  for (std::size_t floats : {1u, 7u, 128u * 8u, 16u * 128u * 8u, 3u}) {
    const std::vector<std::uint8_t> raw = smooth_floats(floats);
    const std::string_view packed = packer.pack(raw.data(), raw.size());
    const std::vector<std::uint8_t> predicted = two_pass_reference(raw);
    std::vector<std::uint8_t> expected(compressBound(static_cast<uLong>(raw.size())));
    uLongf size = static_cast<uLongf>(expected.size());
    ASSERT_EQ(compress2(expected.data(), &size, predicted.data(), static_cast<uLong>(predicted.size()), 1), Z_OK);
    expected.resize(size < raw.size() ? size : 0);
    if (size < raw.size())
      EXPECT_EQ(std::vector<std::uint8_t>(packed.begin(), packed.end()), expected) << floats << " floats";
    else
      EXPECT_EQ(packed.size(), raw.size()) << floats << " floats: stored, not grown";
    EXPECT_EQ(unpack(packed, raw.size()), raw) << floats << " floats";
  }
}

TEST(ZipChunkPacker, StoresAChunkThatWouldNotShrinkAsItIs) {
  ZipChunkPacker packer(1);
  const std::vector<std::uint8_t> noise = random_bytes(4096, 7);
  const std::string_view packed = packer.pack(noise.data(), noise.size());
  ASSERT_EQ(packed.size(), noise.size());
  EXPECT_EQ(std::vector<std::uint8_t>(packed.begin(), packed.end()), noise);
}

// The reader's side against compress2 of the format's two passes (an independent packer): every length,
// incompressible chunks stored as they are; corrupt, truncated or wrong-sized data refused.
TEST(ZipUnpack, ReadsWhatTheFormatStoresAndRefusesTheRest) {
  std::vector<std::uint8_t> scratch;
  for (std::size_t n = 1; n <= 200; n += 7) {
    const std::vector<std::uint8_t> raw = n % 2 ? random_bytes(n, static_cast<unsigned>(n)) : smooth_floats(n);
    const std::vector<std::uint8_t> predicted = two_pass_reference(raw);
    std::vector<std::uint8_t> z(compressBound(static_cast<uLong>(raw.size())));
    uLongf size = static_cast<uLongf>(z.size());
    ASSERT_EQ(compress2(z.data(), &size, predicted.data(), static_cast<uLong>(predicted.size()), 6), Z_OK);
    const std::string_view packed = size < raw.size() ? std::string_view(reinterpret_cast<const char*>(z.data()), size)
                                                      : std::string_view(reinterpret_cast<const char*>(raw.data()), raw.size());
    std::vector<std::uint8_t> out(raw.size());
    ASSERT_TRUE(zip_unpack(packed, raw.size(), scratch, out.data())) << n;
    EXPECT_EQ(out, raw) << n;
    if (packed.size() == raw.size()) continue;
    EXPECT_FALSE(zip_unpack(packed.substr(0, packed.size() / 2), raw.size(), scratch, out.data())) << n;  // truncated
    EXPECT_FALSE(zip_unpack(packed, raw.size() + 1, scratch, out.data())) << n;                          // not its size
    std::string bad(packed);
    bad[0] = static_cast<char>(bad[0] ^ 0x40);  // the zlib header's check fails
    EXPECT_FALSE(zip_unpack(bad, raw.size(), scratch, out.data())) << n;
  }
}

// Every attribute type the writer has, in a whole file (one uncompressed 2 x 1 pixel chunk after the
// header and the offset table), read back by OpenEXR's C++ library.
TEST(ExrHeaderWriter, OpenExrReadsEveryAttributeItWrites) {
  ExrHeaderWriter h;
  h.compression(0);  // none: the chunk below is its raw pixels
  h.box2i("dataWindow", 0, 0, 1, 0);
  h.box2i("displayWindow", 0, 0, 1, 0);
  h.increasing_y();
  h.real("pixelAspectRatio", 1.0f);
  h.v2f("screenWindowCenter", 0.5f, -2.0f);
  h.real("screenWindowWidth", 1.0f);
  h.string("note", "a string");
  h.string_vector("table", {"one", "", "three"});
  h.float_vector("values", {1.5f, -0.25f});
  h.float_vector("none", {});
  h.integer("count", -7);
  h.string(std::string(40, 'n'), "a name past 31 bytes");
  h.float_channels({"a.x", "b"});
  std::string file = h.finish();
  const std::uint64_t chunk = file.size() + 8;
  file.append(reinterpret_cast<const char*>(&chunk), 8);
  const std::int32_t y_size[2] = {0, 16};
  file.append(reinterpret_cast<const char*>(y_size), 8);
  const float pixels[4] = {1, 2, 3, 4};  // a.x then b, two pixels each
  file.append(reinterpret_cast<const char*>(pixels), 16);
  test::TempDir dir;
  const std::string path = (dir / "h.exr").string();
  write_file_atomic(path, file);

  Imf::InputFile in(path.c_str());
  const Imf::Header& got = in.header();
  EXPECT_EQ(got.compression(), Imf::NO_COMPRESSION);
  EXPECT_EQ(got.dataWindow().max.x, 1);
  EXPECT_EQ(got.screenWindowCenter(), Imath::V2f(0.5f, -2.0f));
  EXPECT_EQ(got.typedAttribute<Imf::StringAttribute>("note").value(), "a string");
  EXPECT_EQ(got.typedAttribute<Imf::StringVectorAttribute>("table").value(), (std::vector<std::string>{"one", "", "three"}));
  EXPECT_EQ(got.typedAttribute<Imf::FloatVectorAttribute>("values").value(), (std::vector<float>{1.5f, -0.25f}));
  EXPECT_TRUE(got.typedAttribute<Imf::FloatVectorAttribute>("none").value().empty());
  EXPECT_EQ(got.typedAttribute<Imf::IntAttribute>("count").value(), -7);
  EXPECT_EQ(got.typedAttribute<Imf::StringAttribute>(std::string(40, 'n')).value(), "a name past 31 bytes");
  float a[2] = {}, b[2] = {};
  Imf::FrameBuffer fb;
  fb.insert("a.x", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(a), sizeof(float), 2 * sizeof(float)));
  fb.insert("b", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(b), sizeof(float), 2 * sizeof(float)));
  in.setFrameBuffer(fb);
  in.readPixels(0, 0);
  EXPECT_EQ(a[0], 1.0f);
  EXPECT_EQ(a[1], 2.0f);
  EXPECT_EQ(b[0], 3.0f);
  EXPECT_EQ(b[1], 4.0f);
}

TEST(ExrHeaderWriter, RefusesNamesTheFormatCannotHoldAndUnsortedChannels) {
  ExrHeaderWriter h;
  EXPECT_THROW(h.string("", "x"), std::runtime_error);
  EXPECT_THROW(h.string(std::string("a\0b", 3), "x"), std::runtime_error);
  EXPECT_THROW(h.string(std::string(256, 'n'), "x"), std::runtime_error);
  EXPECT_NO_THROW(h.string(std::string(255, 'n'), "x"));
  EXPECT_THROW(h.float_channels({"b", "a"}), std::runtime_error);
  EXPECT_THROW(h.float_channels({"a", "a"}), std::runtime_error);
}

}  // namespace
}  // namespace pinnbake::diag
