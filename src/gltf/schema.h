// Stage 1, before tinygltf parses: the glTF JSON checked property by property against the glTF 2.0
// schema's types and ranges, because tinygltf 2.7 reads a present but invalid optional property as if it
// were absent (accessor byteOffset -4 reads as 0, "12" as 0, normalized "yes" as false) and answers a
// required one with a message that names no object. Each finding names one object and property and one
// reason, e.g.
//   accessors[1].byteOffset: -4 is negative
// What is judged: every object pinnbake reads or writes back - accessors (sparse included), bufferViews,
// buffers, animations (channels, targets, samplers), nodes, skins, meshes (primitives), scenes, images,
// textures, cameras (tinygltf writes them back from its own fields), the root's scene and extensionsUsed / extensionsRequired, and every object's `extensions`
// (an object of objects). Checked: JSON type, minimum / exclusive minimum, enum, array length and
// required properties. Objects pinnbake only passes through (materials, texture samplers, lights,
// extension contents) are not judged, except for what tinygltf 2.7 cannot read at all (an entry that is
// not an object, a baseColorFactor of numbers that are not 4, a light without its type, ...): those are findings too, so that no tinygltf message ever reaches the user. Linear in
// the size of the document; reads the JSON the loader has parsed already. The reference list is
// docs/input-checks.md.
#pragma once

#include <nlohmann/json.hpp>

#include <vector>

#include "gltf/validate.h"

namespace pinnbake::gltf {

// Every finding, root arrays in the order of docs/input-checks.md, each in index order; empty when the
// document passes. load() runs it after its own structural checks and fails with the first finding.
std::vector<Finding> check_schema(const nlohmann::json& doc);

}  // namespace pinnbake::gltf
