#include "gltf/schema.h"

#include <gtest/gtest.h>

#include <functional>

#include "test_util.h"

namespace pinnbake::gltf {
namespace {

using nlohmann::json;

// A small document with one object of every judged kind, valid as it stands.
json valid() {
  return json::parse(R"({
    "asset": {"version": "2.0"}, "scene": 0, "extensionsUsed": ["X_a"],
    "scenes": [{"nodes": [0]}],
    "nodes": [{"children": [1], "name": "Root"}, {"mesh": 0, "skin": 0, "translation": [0, 1, 0], "rotation": [0, 0, 0, 1]}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 3, "mode": 4}]}],
    "skins": [{"joints": [0], "inverseBindMatrices": 4}],
    "accessors": [
      {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 1]},
      {"bufferView": 1, "byteOffset": 0, "componentType": 5126, "count": 2, "type": "SCALAR"},
      {"componentType": 5126, "count": 2, "type": "VEC3", "normalized": false,
       "sparse": {"count": 1, "indices": {"bufferView": 2, "componentType": 5121}, "values": {"bufferView": 2, "byteOffset": 4}}},
      {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"},
      {"bufferView": 3, "componentType": 5126, "count": 1, "type": "MAT4"}],
    "bufferViews": [{"buffer": 0, "byteLength": 36, "byteStride": 12, "target": 34962}, {"buffer": 0, "byteOffset": 36, "byteLength": 8},
                    {"buffer": 0, "byteOffset": 44, "byteLength": 16}, {"buffer": 0, "byteOffset": 60, "byteLength": 64}],
    "buffers": [{"byteLength": 3, "uri": "data:application/octet-stream;base64,AAAA"}],
    "animations": [{"channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}],
                    "samplers": [{"input": 1, "output": 2, "interpolation": "LINEAR"}]}],
    "images": [{"bufferView": 3, "mimeType": "image/png"}],
    "textures": [{"source": 0, "sampler": 0}],
    "samplers": [{"magFilter": 1}],
    "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}],
    "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}]
  })");
}

std::string findings(const json& doc) {
  std::string s;
  for (const Finding& f : check_schema(doc)) s += (s.empty() ? "" : "\n") + f.object + ": " + f.reason;
  return s;
}

TEST(Schema, AValidDocumentHasNoFindings) { EXPECT_EQ(findings(valid()), ""); }

// One case per rule and property kind: the exact finding, and it alone.
TEST(Schema, EachRuleNamesTheObjectAndProperty) {
  struct Case {
    std::function<void(json&)> edit;
    std::string expected;
  };
  const std::vector<Case> cases = {
      // the examples: tinygltf read these as absent
      {[](json& d) { d["accessors"][1]["byteOffset"] = -4; }, "accessors[1].byteOffset: -4 is negative"},
      {[](json& d) { d["bufferViews"][1]["byteOffset"] = "12"; }, "bufferViews[1].byteOffset: \"12\" is not an integer"},
      {[](json& d) { d["accessors"][1]["normalized"] = "yes"; }, "accessors[1].normalized: \"yes\" is not a boolean"},
      {[](json& d) { d["accessors"][1]["count"] = -1; }, "accessors[1].count: -1 is less than 1"},
      // parsed JSON holds 0 as unsigned: regression, the minimum was not applied to it
      {[](json& d) { d["buffers"][0]["byteLength"] = json::parse("0"); }, "buffers[0].byteLength: 0 is less than 1"},
      {[](json& d) { d["bufferViews"][1]["byteLength"] = -8; }, "bufferViews[1].byteLength: -8 is less than 1"},
      {[](json& d) { d["accessors"][1]["componentType"] = 5126.5; }, "accessors[1].componentType: 5126.5 is not an integer"},
      // accessor
      {[](json& d) { d["accessors"][1]["componentType"] = 5124; },
       "accessors[1].componentType: 5124 is not one of 5120, 5121, 5122, 5123, 5125, 5126"},
      {[](json& d) { d["accessors"][1].erase("count"); }, "accessors[1]: property 'count' must be defined"},
      {[](json& d) { d["accessors"][1]["type"] = "VEC5"; },
       "accessors[1].type: \"VEC5\" is not one of \"SCALAR\", \"VEC2\", \"VEC3\", \"VEC4\", \"MAT2\", \"MAT3\", \"MAT4\""},
      {[](json& d) { d["accessors"][0]["min"] = json::array(); }, "accessors[0].min: empty array"},
      {[](json& d) { d["accessors"][0]["max"][2] = "1"; }, "accessors[0].max[2]: \"1\" is not a number"},
      {[](json& d) { d["accessors"][2]["byteOffset"] = 0; }, "accessors[2].byteOffset: defined without bufferView"},
      {[](json& d) { d["accessors"][2]["sparse"]["count"] = 4294967297ull; }, "accessors[2].sparse.count: 4294967297 exceeds 2147483647"},
      {[](json& d) { d["accessors"][2]["sparse"].erase("values"); }, "accessors[2].sparse: property 'values' must be defined"},
      {[](json& d) { d["accessors"][2]["sparse"]["indices"]["componentType"] = 5126; },
       "accessors[2].sparse.indices.componentType: 5126 is not one of 5121, 5123, 5125"},
      {[](json& d) { d["accessors"][2]["sparse"]["values"]["byteOffset"] = -4; }, "accessors[2].sparse.values.byteOffset: -4 is negative"},
      {[](json& d) { d["accessors"][2]["sparse"]["indices"] = 5; }, "accessors[2].sparse.indices: 5 is not an object"},
      {[](json& d) { d["accessors"][0]["extensions"] = {{"X_a", 1}}; }, "accessors[0].extensions.X_a: 1 is not an object"},
      {[](json& d) { d["accessors"][0]["name"] = 5; }, "accessors[0].name: 5 is not a string"},
      // bufferView, buffer
      {[](json& d) { d["bufferViews"][0]["byteStride"] = 6; }, "bufferViews[0].byteStride: 6 is not a multiple of 4"},
      {[](json& d) { d["bufferViews"][0]["byteStride"] = 256; }, "bufferViews[0].byteStride: 256 is outside [4, 252]"},
      {[](json& d) { d["bufferViews"][0]["target"] = 34964; }, "bufferViews[0].target: 34964 is not one of 34962, 34963"},
      {[](json& d) { d["bufferViews"][0].erase("buffer"); }, "bufferViews[0]: property 'buffer' must be defined"},
      {[](json& d) { d["bufferViews"][0]["buffer"] = "0"; }, "bufferViews[0].buffer: \"0\" is not an index (a non-negative integer)"},
      {[](json& d) { d["buffers"][0]["byteLength"] = 4; }, "buffers[0].byteLength: 4 is not the 3 bytes of its data: URI"},
      {[](json& d) { d["buffers"][0]["uri"] = "data:application/octet-stream;base64,AA*A"; },
       "buffers[0].uri: not a base64 data: URI of type application/octet-stream or application/gltf-buffer"},
      {[](json& d) { d["buffers"][0]["uri"] = "data:text/html;base64,AAAA"; },
       "buffers[0].uri: not a base64 data: URI of type application/octet-stream or application/gltf-buffer"},
      // animation
      {[](json& d) { d["animations"][0]["channels"][0]["target"]["path"] = 1; },
       "animations[0].channels[0].target.path: 1 is not a string"},
      {[](json& d) { d["animations"][0]["channels"][0]["target"].erase("path"); },
       "animations[0].channels[0].target: property 'path' must be defined"},
      {[](json& d) { d["animations"][0]["samplers"][0]["interpolation"] = json::array(); },
       "animations[0].samplers[0].interpolation: an array is not a string"},
      {[](json& d) { d["animations"][0]["channels"] = json::array({5}); }, "animations[0].channels[0]: 5 is not an object"},
      // node
      {[](json& d) { d["nodes"][1]["translation"] = {0, 1}; }, "nodes[1].translation: 2 entries, not 3"},
      {[](json& d) { d["nodes"][1]["rotation"][0] = 1.5; }, "nodes[1].rotation[0]: 1.5 is outside [-1, 1]"},
      {[](json& d) { d["nodes"][1]["scale"] = "big"; }, "nodes[1].scale: \"big\" is not an array"},
      {[](json& d) { d["nodes"][1]["matrix"] = json::array({1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}); },
       "nodes[1].matrix: defined together with translation\nnodes[1].matrix: defined together with rotation"},
      {[](json& d) { d["nodes"][0]["weights"] = {0.5}; }, "nodes[0].weights: defined without mesh"},
      {[](json& d) { d["nodes"][0]["children"] = json::array(); }, "nodes[0].children: empty array"},
      {[](json& d) { d["nodes"][0]["children"][0] = -1; }, "nodes[0].children[0]: index -1 is out of range [0, 2147483647]"},
      // skin, mesh, scene
      {[](json& d) { d["skins"][0].erase("joints"); }, "skins[0]: property 'joints' must be defined"},
      {[](json& d) { d["meshes"][0]["primitives"][0]["mode"] = 7; },
       "meshes[0].primitives[0].mode: 7 is not one of 0, 1, 2, 3, 4, 5, 6"},
      {[](json& d) { d["meshes"][0]["primitives"][0]["attributes"] = json::object(); },
       "meshes[0].primitives[0].attributes: empty object"},
      {[](json& d) { d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = "0"; },
       "meshes[0].primitives[0].attributes.POSITION: \"0\" is not an index (a non-negative integer)"},
      {[](json& d) { d["meshes"][0]["primitives"][0]["indices"] = 9; },
       "meshes[0].primitives[0].indices: unresolved reference 9 (5 accessors)"},
      {[](json& d) { d["meshes"][0]["primitives"][0]["indices"] = 2; }, "meshes[0].primitives[0].indices: accessors[2] has no bufferView"},
      {[](json& d) { d["meshes"][0]["primitives"] = json::array(); }, "meshes[0].primitives: empty array"},
      {[](json& d) { d["scenes"][0]["nodes"] = 0; }, "scenes[0].nodes: 0 is not an array"},
      {[](json& d) { d["scene"] = -1; }, "scene: index -1 is out of range [0, 2147483647]"},
      {[](json& d) { d["extensionsUsed"] = {1}; }, "extensionsUsed[0]: 1 is not a string"},
      {[](json& d) { d["skins"] = json::array(); }, "skins: empty array"},
      // image, texture
      {[](json& d) { d["images"][0]["uri"] = "a.png"; }, "images[0]: both uri and bufferView defined"},
      {[](json& d) { d["images"][0].erase("mimeType"); }, "images[0]: property 'mimeType' must be defined with bufferView"},
      {[](json& d) { d["images"][0] = {{"uri", "data:image/webp;base64,AAAA"}}; },
       "images[0].uri: not a base64 data: URI of type image/png, image/jpeg, image/bmp, image/gif or application/octet-stream"},
      {[](json& d) { d["textures"][0]["source"] = 0.5; }, "textures[0].source: 0.5 is not an index (a non-negative integer)"},
      // passed through: only what tinygltf cannot read (cameras are written back from tinygltf's fields: judged)
      {[](json& d) { d["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = {1, 1, 1}; },
       "materials[0].pbrMetallicRoughness.baseColorFactor: 3 entries, not 4"},
      {[](json& d) { d["materials"][0]["emissiveFactor"] = {1, 1}; }, "materials[0].emissiveFactor: 2 entries, not 3"},
      {[](json& d) { d["materials"][0] = 5; }, "materials[0]: 5 is not an object"},
      {[](json& d) { d["cameras"][0]["perspective"]["yfov"] = json::parse("0"); },
       "cameras[0].perspective.yfov: 0 is not greater than 0"},
      {[](json& d) { d["cameras"][0]["perspective"]["aspectRatio"] = "wide"; },
       "cameras[0].perspective.aspectRatio: \"wide\" is not a number"},
      {[](json& d) { d["cameras"][0] = {{"type", "orthographic"}, {"orthographic", {{"xmag", 1}, {"ymag", 1}, {"zfar", 10}, {"znear", -1}}}}; },
       "cameras[0].orthographic.znear: -1 is negative"},
      {[](json& d) { d["cameras"][0]["type"] = "fisheye"; },
       "cameras[0].type: \"fisheye\" is not one of \"perspective\", \"orthographic\""},
      {[](json& d) { d["cameras"][0]["perspective"].erase("znear"); }, "cameras[0].perspective: property 'znear' must be defined"},
      {[](json& d) { d["cameras"][0] = {{"type", "orthographic"}}; }, "cameras[0]: property 'orthographic' must be defined"},
      {[](json& d) { d["extensions"] = {{"KHR_lights_punctual", {{"lights", {{{"type", "spot"}}}}}}}; },
       "extensions.KHR_lights_punctual.lights[0]: property 'spot' must be defined"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.expected);
    json d = valid();
    c.edit(d);
    EXPECT_EQ(findings(d), c.expected);
  }
}

// What pinnbake passes through unread is not judged beyond what tinygltf needs: these all pass.
TEST(Schema, PassedThroughPropertiesAreNotJudged) {
  json d = valid();
  d["materials"][0]["alphaMode"] = 5;
  d["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = {"red", 1, 1};  // tinygltf ignores it
  d["materials"][0]["doubleSided"] = "yes";
  d["samplers"][0]["wrapS"] = 1.5;
  d["extensions"] = {{"X_a", {{"anything", "at all"}}}};
  d["accessors"][0]["extras"] = {{"count", "not glTF's"}};
  EXPECT_EQ(findings(d), "");
}

// Every finding is collected, in document order.
TEST(Schema, AllFindingsAreReported) {
  json d = valid();
  d["accessors"][0]["byteOffset"] = -1;
  d["nodes"][0]["name"] = 1;
  EXPECT_EQ(findings(d), "accessors[0].byteOffset: -1 is negative\nnodes[0].name: 1 is not a string");
}

}  // namespace
}  // namespace pinnbake::gltf
