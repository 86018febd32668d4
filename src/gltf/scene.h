// Scene-graph helpers over a loaded model: parents, local and world matrices at rest, node lookup by name,
// and single-child chains (the rope's fit unit). Every walk is bounded by the node count, so a malformed
// graph (a loop in children) cannot hang a caller.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include <tiny_gltf.h>

namespace pinnbake::gltf {

// Parent of every node, -1 for roots (the last parent listed wins for a node listed twice).
std::vector<int> parents(const tinygltf::Model& model);

// A node's local matrix from its matrix or TRS (glTF column-major matrices).
Eigen::Matrix4d local_matrix(const tinygltf::Node& node);

// Rest (non-animated) world matrix of a node: the product of its and its ancestors' local matrices.
Eigen::Matrix4d rest_world_matrix(const tinygltf::Model& model, int node);

// The first node with this name, -1 when there is none.
// The shortest rotation taking direction u onto direction d (neither zero), as a glTF rotation
// (x, y, z, w). A half turn about an axis orthogonal to u when d = -u.
Eigen::Vector4d shortest_arc(const Eigen::Vector3d& u, const Eigen::Vector3d& d);

int find_node(const tinygltf::Model& model, const std::string& name);

// The chain from `top` down single-child paths: top, its only child, that child's only child, ... It stops
// at a node with no child, or with several children unless one of them is named `end` (or leads to it);
// `end`, when given, is the chain's last node.
std::vector<int> chain_from(const tinygltf::Model& model, int top, const std::string& end = "");

}  // namespace pinnbake::gltf
