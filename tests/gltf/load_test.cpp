#include "gltf/load.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <functional>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "synthetic.h"
#include "test_util.h"

namespace pinnbake::gltf {
namespace {

namespace fs = std::filesystem;
using test::Gltf;

// A one-channel translation animation over three keys; the bytes are known to the test.
Gltf simple() {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f, 2.f});
  const int out = g.accessor(g.view_of(std::vector<float>{0, 0, 0, 1, 2, 3, 4, 5, 6}), test::FLOAT, "VEC3", 3);
  g.animate(n, "translation", in, out);
  return g;
}

TEST(Load, EmbeddedExternalAndGlbCarryTheSameBytes) {
  test::TempDir dir;
  const Gltf g = simple();
  g.write_embedded(dir / "embedded.gltf");
  g.write_external(dir / "external.gltf");
  g.write_glb(dir / "binary.glb");
  for (const char* name : {"embedded.gltf", "external.gltf", "binary.glb"}) {
    SCOPED_TRACE(name);
    const Asset a = load((dir / name).string());
    EXPECT_EQ(a.path, (dir / name).string());
    EXPECT_EQ(fs::path(a.dir), dir.path);
    EXPECT_EQ(a.binary, std::string(name) == "binary.glb");
    ASSERT_EQ(a.model.buffers.size(), 1u);
    EXPECT_EQ(std::string(a.model.buffers[0].data.begin(), a.model.buffers[0].data.end()), g.bin);
    ASSERT_EQ(a.model.animations.size(), 1u);
    EXPECT_EQ(a.model.animations[0].channels[0].target_path, "translation");
  }
}

// The report's input hash: of the whole file as read, trailing bytes after a GLB's declared length
// included (the loader trims those off before parsing). Checked against sha256sum(1).
TEST(Load, FileBytesAndSha256AreTheWholeFileAsRead) {
  test::TempDir dir;
  simple().write_glb(dir / "binary.glb");
  { std::ofstream(dir / "binary.glb", std::ios::binary | std::ios::app) << "trailing"; }
  simple().write_embedded(dir / "embedded.gltf");
  for (const char* name : {"binary.glb", "embedded.gltf"}) {
    SCOPED_TRACE(name);
    const fs::path p = dir / name;
    const Asset a = load(p.string());
    EXPECT_EQ(a.file_bytes, fs::file_size(p));
    const test::RunResult r = test::run("sha256sum " + test::quote(p.string()));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(a.file_sha256, r.out.substr(0, 64));
  }
}

TEST(Load, GlbIsRecognisedByItsMagicWhateverTheExtension) {
  test::TempDir dir;
  simple().write_glb(dir / "actually_binary.gltf");
  const Asset a = load((dir / "actually_binary.gltf").string());
  EXPECT_TRUE(a.binary);
  EXPECT_EQ(a.model.accessors.size(), 2u);
}

TEST(Load, RelativePathHasDotAsFolder) {
  test::TempDir dir;
  simple().write_embedded(dir / "a.gltf");
  const fs::path old = fs::current_path();
  fs::current_path(dir.path);
  Asset a;
  EXPECT_NO_THROW(a = load("a.gltf"));
  fs::current_path(old);
  EXPECT_EQ(a.dir, ".");
}

TEST(Load, ImagesKeepTheirJsonUriAndMimeTypeAndAreNotDecoded) {
  test::TempDir dir;
  Gltf g = simple();
  const std::string png_data_uri = "data:image/png;base64," + test::base64("\x89PNG not really a png");
  const std::size_t at = g.append(std::string("jpeg bytes").data(), 10);
  const int view = g.view(at, 10);
  g.doc["images"] = {{{"uri", png_data_uri}},
                     {{"uri", "tex%20ture.png"}, {"mimeType", "image/png"}},
                     {{"bufferView", view}, {"mimeType", "image/jpeg"}},
                     {{"uri", "missing.png"}}};
  test::write_bytes(dir / "tex ture.png", "not a png either");
  g.write_external(dir / "a.gltf");
  const Asset a = load((dir / "a.gltf").string());
  ASSERT_EQ(a.model.images.size(), 4u);
  EXPECT_EQ(a.model.images[0].uri, png_data_uri);
  EXPECT_EQ(a.model.images[0].mimeType, "");  // absent in the JSON, so absent here
  EXPECT_EQ(a.model.images[1].uri, "tex%20ture.png");
  EXPECT_EQ(a.model.images[1].mimeType, "image/png");
  EXPECT_EQ(a.model.images[2].uri, "");
  EXPECT_EQ(a.model.images[2].bufferView, view);
  EXPECT_EQ(a.model.images[2].mimeType, "image/jpeg");
  EXPECT_EQ(a.model.images[3].uri, "missing.png");
  for (const auto& img : a.model.images) EXPECT_TRUE(img.image.empty());
}

TEST(Load, RefusesUrisOutsideTheAssetFolder) {
  test::TempDir root;
  fs::create_directories(root / "asset/sub");
  const fs::path dir = root / "asset";
  test::write_bytes(root / "x.bin", simple().bin);  // exists, so only the path check can refuse it
  const std::vector<std::string> uris = {"/etc/passwd",  (root / "x.bin").string(), "../x.bin", "sub/../../x.bin",
                                         "%2e%2e/x.bin", "%2E%2E%2Fx.bin",          "..%5cx.bin", "http://example.com/x.bin",
                                         "file:///etc/passwd", "C:\\x.bin",          "C:/x.bin", "\\\\server\\share\\x.bin"};
  for (const std::string& uri : uris) {
    SCOPED_TRACE(uri);
    nlohmann::json d = simple().with_buffer(uri);
    test::write_bytes(dir / "a.gltf", d.dump());
    const std::string msg = test::error_message([&] { load((dir / "a.gltf").string()); }, Exit::bad_input);
    EXPECT_NE(msg.find((dir / "a.gltf").string() + ": buffers[0].uri: refers outside the asset folder: " + uri),
              std::string::npos)
        << msg;
  }
  for (const char* uri : {"../x.png", "https://example.com/x.png", "/x.png"}) {
    SCOPED_TRACE(uri);
    nlohmann::json d = simple().with_buffer("data:application/octet-stream;base64," + test::base64(simple().bin));
    d["images"] = {{{"uri", std::string(uri)}}};
    test::write_bytes(dir / "a.gltf", d.dump());
    const std::string msg = test::error_message([&] { load((dir / "a.gltf").string()); }, Exit::bad_input);
    EXPECT_NE(msg.find(std::string("images[0].uri: refers outside the asset folder: ") + uri), std::string::npos) << msg;
  }
}

TEST(Load, RefusesASymlinkThatLeavesTheFolder) {
  test::TempDir root;
  fs::create_directories(root / "asset");
  test::write_bytes(root / "x.bin", simple().bin);
  fs::create_symlink(root / "x.bin", root / "asset/link.bin");
  test::write_bytes(root / "asset/a.gltf", simple().with_buffer("link.bin").dump());
  const std::string msg = test::error_message([&] { load((root / "asset/a.gltf").string()); }, Exit::bad_input);
  EXPECT_NE(msg.find("buffers[0].uri: refers outside the asset folder: link.bin"), std::string::npos) << msg;
}

TEST(Load, SubfolderAndDotSegmentsInsideTheFolderAreFine) {
  test::TempDir dir;
  fs::create_directories(dir / "sub");
  test::write_bytes(dir / "sub/d.bin", simple().bin);
  test::write_bytes(dir / "a.gltf", simple().with_buffer("./sub/../sub/d.bin").dump());
  EXPECT_EQ(load((dir / "a.gltf").string()).model.buffers[0].data.size(), simple().bin.size());
}

TEST(Load, MissingFilesAreIoErrors) {
  test::TempDir dir;
  std::string msg = test::error_message([&] { load((dir / "nope.gltf").string()); }, Exit::io);
  EXPECT_NE(msg.find((dir / "nope.gltf").string() + ": cannot open"), std::string::npos) << msg;
  test::error_message([&] { load(dir.path.string()); }, Exit::io);  // a folder
  test::write_bytes(dir / "a.gltf", simple().with_buffer("gone.bin").dump());
  msg = test::error_message([&] { load((dir / "a.gltf").string()); }, Exit::io);
  EXPECT_NE(msg.find("buffers[0].uri: cannot open gone.bin"), std::string::npos) << msg;
}

TEST(Load, EveryTruncationOfAGlbIsABadInputError) {
  test::TempDir dir;
  const std::string glb = simple().glb();
  for (std::size_t n = 0; n < glb.size(); ++n) {
    SCOPED_TRACE(n);
    test::write_bytes(dir / "t.glb", glb.substr(0, n));
    test::error_message([&] { load((dir / "t.glb").string()); }, Exit::bad_input);
  }
}

TEST(Load, GarbageIsABadInputError) {
  test::TempDir dir;
  const std::vector<std::string> inputs = {"", "{", "not json", "[1,2]", "{\"asset\":{\"version\":\"2.0\"}", "\x01\x02\x03",
                                           "{}", "{\"asset\":{\"version\":\"2.0\"},\"accessors\":[{\"count\":\"x\"}]}",
                                           std::string("glTF\x02\0\0\0\xff\xff\xff\xff", 12)};
  for (const std::string& bytes : inputs) {
    SCOPED_TRACE(bytes);
    test::write_bytes(dir / "g.gltf", bytes);
    const std::string msg = test::error_message([&] { load((dir / "g.gltf").string()); }, Exit::bad_input);
    EXPECT_EQ(msg.rfind((dir / "g.gltf").string() + ": ", 0), 0u) << msg;
  }
  test::write_bytes(dir / "g.glb", "{\"asset\":{\"version\":\"2.0\"}}");
  test::error_message([&] { load((dir / "g.glb").string()); }, Exit::bad_input);
}

TEST(Load, EnforcesTheFileSizeLimitOnEveryRead) {
  test::TempDir dir;
  Gltf g = simple();
  const std::string padding(4096, 'x');  // unreferenced bytes so the .bin outgrows the .gltf
  g.append(padding.data(), padding.size());
  g.write_external(dir / "a.gltf");
  const auto json_bytes = fs::file_size(dir / "a.gltf");
  LoadLimits limits;
  limits.max_file_bytes = json_bytes - 1;
  test::error_message([&] { load((dir / "a.gltf").string(), limits); }, Exit::bad_input);
  // The .gltf fits, the .bin does not.
  limits.max_file_bytes = json_bytes;
  ASSERT_LT(limits.max_file_bytes, g.bin.size());
  const std::string msg = test::error_message([&] { load((dir / "a.gltf").string(), limits); }, Exit::bad_input);
  EXPECT_NE(msg.find("exceeds the limit"), std::string::npos) << msg;
}

TEST(Load, EnforcesTheElementLimit) {
  test::TempDir dir;
  // 8 keys; no JSON array or object of this file has more than 7 entries.
  Gltf g;
  const int n = g.node();
  const int in = g.times({0, 1, 2, 3, 4, 5, 6, 7});
  const int out = g.accessor(g.view_of(std::vector<float>(24, 0.f)), test::FLOAT, "VEC3", 8);
  g.animate(n, "translation", in, out);
  g.write_embedded(dir / "a.gltf");
  LoadLimits limits;
  limits.max_elements = 7;
  const std::string msg = test::error_message([&] { load((dir / "a.gltf").string(), limits); }, Exit::bad_input);
  EXPECT_NE(msg.find("accessors[0].count: 8 exceeds the limit of 7"), std::string::npos) << msg;
  // JSON objects count their members against the same limit.
  limits.max_elements = 2;
  const std::string obj = test::error_message([&] { load((dir / "a.gltf").string(), limits); }, Exit::bad_input);
  EXPECT_NE(obj.find("exceeds the limit of 2 elements"), std::string::npos) << obj;
}

TEST(Load, ChannelsWithoutANodeKeepTheirPlace) {
  // tinygltf drops such channels; the loader must put them back so channel indices match the JSON.
  test::TempDir dir;
  Gltf g = simple();
  auto& channels = g.doc["animations"][0]["channels"];
  const nlohmann::json pointer_channel = {
      {"sampler", 0},
      {"target", {{"path", "pointer"}, {"extensions", {{"KHR_animation_pointer", {{"pointer", "/x"}}}}}}}};
  channels.insert(channels.begin(), pointer_channel);
  g.write_embedded(dir / "a.gltf");
  const Asset a = load((dir / "a.gltf").string());
  ASSERT_EQ(a.model.animations[0].channels.size(), 2u);
  EXPECT_EQ(a.model.animations[0].channels[0].target_node, -1);
  EXPECT_EQ(a.model.animations[0].channels[0].target_path, "pointer");
  EXPECT_EQ(a.model.animations[0].channels[1].target_node, 0);
  EXPECT_EQ(a.model.animations[0].channels[1].target_path, "translation");
}

TEST(Load, StructuralAnimationErrorsNameTheObject) {
  test::TempDir dir;
  struct Case {
    std::function<void(nlohmann::json&)> edit;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {[](auto& d) { d["animations"] = nlohmann::json::array(); }, "animations: empty array"},
      {[](auto& d) { d["animations"][0].erase("channels"); }, "animations[0]: property 'channels' must be defined"},
      {[](auto& d) { d["animations"][0]["samplers"] = nlohmann::json::array(); }, "animations[0].samplers: empty array"},
      {[](auto& d) { d["animations"][0]["samplers"][0].erase("input"); },
       "animations[0].samplers[0]: property 'input' must be defined"},
      {[](auto& d) { d["animations"][0]["samplers"][0]["output"] = "1"; }, "animations[0].samplers[0].output: not an integer"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.expected);
    nlohmann::json d = simple().with_buffer("data:application/octet-stream;base64," + test::base64(simple().bin));
    c.edit(d);
    test::write_bytes(dir / "a.gltf", d.dump());
    const std::string msg = test::error_message([&] { load((dir / "a.gltf").string()); }, Exit::bad_input);
    EXPECT_EQ(msg.rfind((dir / "a.gltf").string() + ": " + c.expected, 0), 0u) << msg;
  }
}

// Regression: 50,000 nested arrays in extras overflowed the stack inside tinygltf (bake and
// inspect segfaulted); 4,000 levels cost 7.6 s and 1.76 GB. The raw text is scanned first.
TEST(Load, DeepNestingIsABadInputNotACrash) {
  test::TempDir dir;
  const auto nested = [](std::size_t depth) {
    // the glTF object and "asset" are two levels; extras holds the rest
    return R"({"asset":{"version":"2.0"},"extras":)" + std::string(depth - 1, '[') + std::string(depth - 1, ']') + "}";
  };
  test::write_bytes(dir / "deep.gltf", nested(50000));
  const std::string msg = test::error_message([&] { load((dir / "deep.gltf").string()); }, Exit::bad_input);
  EXPECT_EQ(msg, (dir / "deep.gltf").string() + ": JSON nesting at byte 291 exceeds the limit of 256 levels");
  LoadLimits limits;
  test::write_bytes(dir / "edge.gltf", nested(limits.max_depth));
  EXPECT_NO_THROW(load((dir / "edge.gltf").string()));
  test::write_bytes(dir / "over.gltf", nested(limits.max_depth + 1));
  test::error_message([&] { load((dir / "over.gltf").string()); }, Exit::bad_input);
  // Brackets inside strings are text, not nesting.
  test::write_bytes(dir / "text.gltf", R"({"asset":{"version":"2.0","generator":")" + std::string(1000, '[') + R"(\""}})");
  EXPECT_NO_THROW(load((dir / "text.gltf").string()));
}

TEST(Load, KeyStringAndArrayLengthsAreLimited) {
  test::TempDir dir;
  LoadLimits limits;
  limits.max_key_bytes = 8;
  limits.max_string_bytes = 16;
  limits.max_elements = 4;
  const std::string path = (dir / "a.gltf").string();
  const auto refused = [&](const std::string& json, const std::string& expected) {
    test::write_bytes(path, json);
    const std::string msg = test::error_message([&] { load(path, limits); }, Exit::bad_input);
    EXPECT_NE(msg.find(expected), std::string::npos) << msg;
  };
  refused(R"({"asset":{"version":"2.0"},"extras":{"123456789":1}})", "JSON object key at byte 46 exceeds the limit of 8 bytes");
  refused(R"({"asset":{"version":"2.0"},"extras":"12345678901234567"})", "JSON string at byte 53 exceeds the limit of 16 bytes");
  refused(R"({"asset":{"version":"2.0"},"extras":[[1,2,3,4,5]]})", "JSON array at byte 45 exceeds the limit of 4 elements");
  test::write_bytes(path, R"({"asset":{"version":"2.0"},"extras":{"12345678":"1234567890123456","k":[1,2,3,4]}})");
  EXPECT_NO_THROW(load(path, limits));
}

// Regression: node 4294967297 animated node 1, sampler 2^32 became sampler 0, node 2^31 was
// written as -2147483648: tinygltf narrows to int. Every index is checked in 64 bits first.
TEST(Load, IndicesAreCheckedIn64BitsBeforeNarrowing) {
  test::TempDir dir;
  struct Case {
    std::function<void(nlohmann::json&)> edit;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {[](auto& d) { d["animations"][0]["channels"][0]["target"]["node"] = 4294967297ull; },
       "animations[0].channels[0].target.node: index 4294967297 is out of range [0, 2147483647]"},
      {[](auto& d) { d["animations"][0]["channels"][0]["sampler"] = 4294967296ull; },
       "animations[0].channels[0].sampler: index 4294967296 is out of range"},
      {[](auto& d) { d["animations"][0]["channels"][0]["target"]["node"] = 2147483648ull; },
       "animations[0].channels[0].target.node: index 2147483648 is out of range"},
      {[](auto& d) { d["accessors"][0]["bufferView"] = -1; }, "accessors[0].bufferView: index -1 is out of range"},
      {[](auto& d) { d["animations"][0]["samplers"][0]["input"] = 0.5; }, "animations[0].samplers[0].input: 0.5 is not an index"},
      {[](auto& d) { d["nodes"][0]["children"] = {4294967296ull}; }, "nodes[0].children[0]: index 4294967296 is out of range"},
      {[](auto& d) { d["meshes"] = {{{"primitives", {{{"attributes", {{"POSITION", 1ull << 40}}}}}}}}; },
       "meshes[0].primitives[0].attributes.POSITION: index 1099511627776 is out of range"},
      // Regression: "target": 0 was accepted and written as node -1.
      {[](auto& d) { d["animations"][0]["channels"][0]["target"] = 0; }, "animations[0].channels[0].target: not an object"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.expected);
    nlohmann::json d = simple().with_buffer("data:application/octet-stream;base64," + test::base64(simple().bin));
    c.edit(d);
    test::write_bytes(dir / "a.gltf", d.dump());
    const std::string msg = test::error_message([&] { load((dir / "a.gltf").string()); }, Exit::bad_input);
    EXPECT_EQ(msg.rfind((dir / "a.gltf").string() + ": " + c.expected, 0), 0u) << msg;
  }
  // Extras are not glTF's to type: a huge "node" there is data.
  nlohmann::json d = simple().with_buffer("data:application/octet-stream;base64," + test::base64(simple().bin));
  d["extras"] = {{"node", 1ull << 40}};
  test::write_bytes(dir / "a.gltf", d.dump());
  EXPECT_NO_THROW(load((dir / "a.gltf").string()));
}

// Regression: asset.version "1.0", "3.0", "AAAA" and minVersion "2.1" baked with exit 0.
TEST(Load, AssetVersionMustBe2xAndMinVersionAtMost20) {
  test::TempDir dir;
  const auto with = [&](nlohmann::json asset) {
    nlohmann::json d = simple().with_buffer("data:application/octet-stream;base64," + test::base64(simple().bin));
    d["asset"] = std::move(asset);
    test::write_bytes(dir / "v.gltf", d.dump());
    return (dir / "v.gltf").string();
  };
  for (const char* v : {"1.0", "3.0", "AAAA", "2", "2.", "2.0.1", "-2.0", ""}) {
    SCOPED_TRACE(v);
    const std::string p = with({{"version", v}});
    EXPECT_EQ(test::error_message([&] { load(p); }, Exit::bad_input),
              p + ": asset.version: " + nlohmann::json(v).dump() + " is not glTF 2.x");
  }
  const std::string p = with({{"version", "2.0"}, {"minVersion", "2.1"}});
  EXPECT_EQ(test::error_message([&] { load(p); }, Exit::bad_input),
            p + ": asset.minVersion: \"2.1\" needs a newer reader than glTF 2.0");
  const std::string q = with({{"version", 2.0}});
  EXPECT_EQ(test::error_message([&] { load(q); }, Exit::bad_input), q + ": asset.version: must be defined as a string");
  for (const nlohmann::json& ok : {nlohmann::json{{"version", "2.0"}}, nlohmann::json{{"version", "2.1"}},
                                   nlohmann::json{{"version", "2.0"}, {"minVersion", "2.0"}},
                                   nlohmann::json{{"version", "2.5"}, {"minVersion", "1.9"}}}) {
    SCOPED_TRACE(ok.dump());
    const std::string r = with(ok);
    EXPECT_NO_THROW(load(r));
  }
}

TEST(Load, FromMemoryMatchesTheFileAndRefusesExternalUris) {
  test::TempDir dir;
  const Gltf g = simple();
  const Asset a = load_memory(g.glb(), "mem.glb");
  EXPECT_EQ(a.path, "mem.glb");
  ASSERT_EQ(a.model.buffers.size(), 1u);
  EXPECT_EQ(std::string(a.model.buffers[0].data.begin(), a.model.buffers[0].data.end()), g.bin);
  g.write_external(dir / "x.gltf");
  const std::string msg =
      test::error_message([&] { load_memory(test::slurp(dir / "x.gltf"), "mem.gltf"); }, Exit::bad_input);
  EXPECT_EQ(msg.rfind("mem.gltf: buffers[0].uri: refers outside the asset folder: data.bin", 0), 0u) << msg;
}

TEST(Load, EveryRealAssetLoads) {
  PINNBAKE_SKIP_UNLESS(test::have_assets(), "no assets at " << test::assets_dir());
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(test::assets_dir())) {
    const std::string ext = e.path().extension().string();
    if ((ext != ".gltf" && ext != ".glb") || e.path().parent_path().filename() == "ValidatorTests-animation") continue;
    SCOPED_TRACE(e.path().string());
    ++files;
    Asset a;
    ASSERT_NO_THROW(a = load(e.path().string())) << e.path();
    EXPECT_EQ(a.binary, ext == ".glb");
    // Image URIs come back exactly as written (compared with the JSON, read independently).
    if (ext == ".gltf") {
      const auto j = nlohmann::json::parse(test::slurp(e.path()));
      ASSERT_EQ(a.model.images.size(), j.value("images", nlohmann::json::array()).size());
      for (std::size_t i = 0; i < a.model.images.size(); ++i)
        EXPECT_EQ(a.model.images[i].uri, j["images"][i].value("uri", ""));
      ASSERT_EQ(a.model.animations.size(), j.value("animations", nlohmann::json::array()).size());
      for (std::size_t i = 0; i < a.model.animations.size(); ++i)
        EXPECT_EQ(a.model.animations[i].channels.size(), j["animations"][i]["channels"].size());
    }
  }
  EXPECT_EQ(files, 16) << "MANIFEST.md lists 16 sample-model files";
}

}  // namespace
}  // namespace pinnbake::gltf

namespace pinnbake::gltf {
namespace {

// Regression: tinygltf 2.7 read accessors[1].byteOffset -4 as 0 and the bake went on from the wrong
// bytes; "count": -1 reached the user as tinygltf's "'count' property is not a positive integer." The
// schema checks (gltf/schema.h) run in load() and name the object and property.
TEST(Load, InvalidPropertiesAreRefusedNotReadAsDefaults) {
  test::TempDir dir;
  const std::string path = (dir / "a.gltf").string();
  const auto message = [&](const std::function<void(nlohmann::json&)>& edit) {
    nlohmann::json d = simple().with_buffer("data:application/octet-stream;base64," + test::base64(simple().bin));
    edit(d);
    test::write_bytes(path, d.dump());
    return test::error_message([&] { load(path); }, Exit::bad_input);
  };
  EXPECT_EQ(message([](auto& d) { d["accessors"][1]["byteOffset"] = -4; }), path + ": accessors[1].byteOffset: -4 is negative");
  EXPECT_EQ(message([](auto& d) { d["accessors"][1]["count"] = -1; }), path + ": accessors[1].count: -1 is less than 1");
  EXPECT_EQ(message([](auto& d) {
              d["accessors"][1]["normalized"] = "yes";
              d["bufferViews"][1]["byteOffset"] = "12";
            }),
            path + ": accessors[1].normalized: \"yes\" is not a boolean (and 1 more)");
}

// tinygltf reads exactly byteLength bytes of an external buffer and at most the BIN chunk of a GLB, and
// refuses misaligned GLB chunks, each with a message that names no buffer.
TEST(Load, BufferSizesAndGlbChunksAreCheckedBeforeTinygltf) {
  test::TempDir dir;
  const Gltf g = simple();
  ASSERT_EQ(g.bin.size(), 48u);  // 3 times, 3 VEC3 values: the patches below rely on it
  g.write_external(dir / "ext.gltf");
  test::write_bytes(dir / "data.bin", g.bin.substr(0, 44));
  EXPECT_EQ(test::error_message([&] { load((dir / "ext.gltf").string()); }, Exit::bad_input),
            (dir / "ext.gltf").string() + ": buffers[0].byteLength: 48 is not the size of data.bin (44 bytes)");

  std::string glb = g.glb();
  const std::size_t at = glb.find("\"byteLength\":48}");
  ASSERT_NE(at, std::string::npos);
  test::write_bytes(dir / "long.glb", glb.substr(0, at) + "\"byteLength\":52}" + glb.substr(at + 16));
  EXPECT_EQ(test::error_message([&] { load((dir / "long.glb").string()); }, Exit::bad_input),
            (dir / "long.glb").string() + ": buffers[0].byteLength: 52 exceeds the 48 bytes of the GLB's BIN chunk");

  std::uint32_t json_length = 0;
  std::memcpy(&json_length, glb.data() + 12, 4);
  --json_length;
  std::memcpy(glb.data() + 12, &json_length, 4);
  test::write_bytes(dir / "odd.glb", glb);
  EXPECT_EQ(test::error_message([&] { load((dir / "odd.glb").string()); }, Exit::bad_input),
            (dir / "odd.glb").string() + ": GLB: JSON chunk length " + std::to_string(json_length) +
                " is not a positive multiple of 4");
}

}  // namespace
}  // namespace pinnbake::gltf
