#include "gltf/extract.h"

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstring>
#include <limits>

#include "core/error.h"

namespace pinnbake::gltf {

static_assert(std::endian::native == std::endian::little, "glTF buffers are little-endian; add byte swapping");

namespace {

std::string accessor_name(int i) { return "accessors[" + std::to_string(i) + "]"; }

int matrix_rows(int type) {
  switch (type) {
    case TINYGLTF_TYPE_MAT2: return 2;
    case TINYGLTF_TYPE_MAT3: return 3;
    case TINYGLTF_TYPE_MAT4: return 4;
    default: return 0;
  }
}

// Byte offset of component k inside an element: matrix columns start on 4-byte boundaries.
std::size_t component_offset(int type, int component_type, int k) {
  const std::size_t cb = static_cast<std::size_t>(component_byte_size(component_type));
  const int rows = matrix_rows(type);
  if (rows == 0) return cb * static_cast<std::size_t>(k);
  const std::size_t column_bytes = (cb * static_cast<std::size_t>(rows) + 3) / 4 * 4;
  return column_bytes * static_cast<std::size_t>(k / rows) + cb * static_cast<std::size_t>(k % rows);
}

template <typename T>
T load_as(const unsigned char* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

// glTF 2.0 spec 3.11 (animation) / 3.6.2.1: signed values use max(c / (2^(n-1) - 1), -1).
double decode(const unsigned char* p, int component_type, bool normalized) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      const double c = load_as<std::int8_t>(p);
      return normalized ? std::max(c / 127.0, -1.0) : c;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
      const double c = load_as<std::uint8_t>(p);
      return normalized ? c / 255.0 : c;
    }
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      const double c = load_as<std::int16_t>(p);
      return normalized ? std::max(c / 32767.0, -1.0) : c;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      const double c = load_as<std::uint16_t>(p);
      return normalized ? c / 65535.0 : c;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
      const double c = load_as<std::uint32_t>(p);
      return normalized ? c / 4294967295.0 : c;
    }
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return load_as<float>(p);
    default: return 0.0;
  }
}

// [begin, begin + bytes) of buffer data viewed through bufferView `view`, or a bad_input error.
struct Span {
  const unsigned char* data = nullptr;
  std::size_t size = 0;
};

Span view_span(const tinygltf::Model& m, int view, const std::string& where) {
  if (view < 0 || static_cast<std::size_t>(view) >= m.bufferViews.size())
    fail(Exit::bad_input, where + ": bufferView " + std::to_string(view) + " does not resolve");
  const auto& bv = m.bufferViews[static_cast<std::size_t>(view)];
  if (bv.buffer < 0 || static_cast<std::size_t>(bv.buffer) >= m.buffers.size())
    fail(Exit::bad_input, where + ": bufferViews[" + std::to_string(view) + "].buffer does not resolve");
  const auto& data = m.buffers[static_cast<std::size_t>(bv.buffer)].data;
  if (bv.byteOffset > data.size() || bv.byteLength > data.size() - bv.byteOffset)
    fail(Exit::bad_input, where + ": bufferViews[" + std::to_string(view) + "] runs past its buffer");
  return Span{data.data() + bv.byteOffset, bv.byteLength};
}

// True when `count` elements of `elem` bytes, `stride` apart, starting at `offset`, fit in `size`.
bool fits(std::size_t offset, std::size_t stride, std::size_t count, std::size_t elem, std::size_t size) {
  if (count == 0) return offset <= size;
  if (offset > size || elem > size - offset) return false;
  const std::size_t room = size - offset - elem;
  return stride == 0 || (count - 1) <= room / stride;
}

}  // namespace

int component_count(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return 1;
    case TINYGLTF_TYPE_VEC2: return 2;
    case TINYGLTF_TYPE_VEC3: return 3;
    case TINYGLTF_TYPE_VEC4: return 4;
    case TINYGLTF_TYPE_MAT2: return 4;
    case TINYGLTF_TYPE_MAT3: return 9;
    case TINYGLTF_TYPE_MAT4: return 16;
    default: return 0;
  }
}

int component_byte_size(int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: return 0;
  }
}

std::size_t element_byte_size(int type, int component_type) {
  const int n = component_count(type);
  if (n == 0 || component_byte_size(component_type) == 0) return 0;
  const int rows = matrix_rows(type);
  if (rows == 0) return static_cast<std::size_t>(n * component_byte_size(component_type));
  return component_offset(type, component_type, n - rows) +
         (static_cast<std::size_t>(component_byte_size(component_type) * rows) + 3) / 4 * 4;
}

int path_components(const tinygltf::Model& model, Path path, int node) {
  switch (path) {
    case Path::translation:
    case Path::scale: return 3;
    case Path::rotation: return 4;
    case Path::weights: break;
  }
  return morph_target_count(model, node);
}

int morph_target_count(const tinygltf::Model& model, int node) {
  if (node < 0 || static_cast<std::size_t>(node) >= model.nodes.size()) return -1;
  const int mesh = model.nodes[static_cast<std::size_t>(node)].mesh;
  if (mesh < 0) return 0;
  if (static_cast<std::size_t>(mesh) >= model.meshes.size()) return -1;
  const auto& prims = model.meshes[static_cast<std::size_t>(mesh)].primitives;
  return prims.empty() ? 0 : static_cast<int>(prims.front().targets.size());
}

std::vector<double> read_accessor(const tinygltf::Model& model, int index) {
  const std::string where = accessor_name(index);
  if (index < 0 || static_cast<std::size_t>(index) >= model.accessors.size())
    fail(Exit::bad_input, where + ": does not resolve");
  const auto& acc = model.accessors[static_cast<std::size_t>(index)];
  const int n = component_count(acc.type);
  const std::size_t elem = element_byte_size(acc.type, acc.componentType);
  if (n == 0 || elem == 0) fail(Exit::bad_input, where + ": unknown type or componentType");
  const std::size_t count = acc.count;
  if (count > std::numeric_limits<std::size_t>::max() / 16) fail(Exit::bad_input, where + ": count too large");
  std::vector<double> out(count * static_cast<std::size_t>(n), 0.0);

  const auto read_element = [&](const unsigned char* p, double* dst) {
    for (int k = 0; k < n; ++k)
      dst[k] = decode(p + component_offset(acc.type, acc.componentType, k), acc.componentType, acc.normalized);
  };

  // Without a bufferView the accessor is all zeros (then sparse substitution), glTF 2.0 spec 3.6.2.3.
  if (acc.bufferView >= 0) {
    const Span span = view_span(model, acc.bufferView, where);
    const std::size_t view_stride = model.bufferViews[static_cast<std::size_t>(acc.bufferView)].byteStride;
    const std::size_t stride = view_stride != 0 ? view_stride : elem;
    if (stride < elem) fail(Exit::bad_input, where + ": byteStride is smaller than one element");
    if (!fits(acc.byteOffset, stride, count, elem, span.size))
      fail(Exit::bad_input, where + ": data runs past the end of its bufferView");
    for (std::size_t i = 0; i < count; ++i)
      read_element(span.data + acc.byteOffset + i * stride, out.data() + i * static_cast<std::size_t>(n));
  }

  if (acc.sparse.isSparse) {
    const auto& sp = acc.sparse;
    if (sp.count < 0 || static_cast<std::size_t>(sp.count) > count)
      fail(Exit::bad_input, where + ".sparse.count: out of range");
    const std::size_t scount = static_cast<std::size_t>(sp.count);
    const int icomp = sp.indices.componentType;
    if (icomp != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && icomp != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        icomp != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
      fail(Exit::bad_input, where + ".sparse.indices.componentType: not an unsigned integer type");
    const std::size_t ib = static_cast<std::size_t>(component_byte_size(icomp));
    const Span ispan = view_span(model, sp.indices.bufferView, where + ".sparse.indices");
    const Span vspan = view_span(model, sp.values.bufferView, where + ".sparse.values");
    if (sp.indices.byteOffset < 0 || !fits(static_cast<std::size_t>(sp.indices.byteOffset), ib, scount, ib, ispan.size))
      fail(Exit::bad_input, where + ".sparse.indices: data runs past the end of its bufferView");
    if (sp.values.byteOffset < 0 ||
        !fits(static_cast<std::size_t>(sp.values.byteOffset), elem, scount, elem, vspan.size))
      fail(Exit::bad_input, where + ".sparse.values: data runs past the end of its bufferView");
    const unsigned char* ip = ispan.data + sp.indices.byteOffset;
    const unsigned char* vp = vspan.data + sp.values.byteOffset;
    for (std::size_t s = 0; s < scount; ++s) {
      const auto target = static_cast<std::size_t>(decode(ip + s * ib, icomp, false));
      if (target >= count)
        fail(Exit::bad_input, where + ".sparse.indices: index " + std::to_string(target) + " at " + std::to_string(s) +
                                  " is not below count " + std::to_string(count));
      read_element(vp + s * elem, out.data() + target * static_cast<std::size_t>(n));
    }
  }
  return out;
}

std::vector<Track> extract_tracks(const Asset& asset) {
  const auto& m = asset.model;
  std::vector<Track> tracks;
  for (std::size_t a = 0; a < m.animations.size(); ++a) {
    const auto& anim = m.animations[a];
    for (std::size_t c = 0; c < anim.channels.size(); ++c) {
      const auto& ch = anim.channels[c];
      // No target.node: the target belongs to an extension (spec 3.11); validate() ignores it too.
      if (ch.target_node < 0) continue;
      Track t;
      t.animation = static_cast<int>(a);
      t.channel = static_cast<int>(c);
      t.sampler = ch.sampler;
      t.node = ch.target_node;
      const auto bad = [&](const std::string& reason) { fail(Exit::bad_input, asset.path + ": " + t.where() + ": " + reason); };
      if (ch.sampler < 0 || static_cast<std::size_t>(ch.sampler) >= anim.samplers.size()) bad("sampler does not resolve");
      const auto& smp = anim.samplers[static_cast<std::size_t>(ch.sampler)];

      const std::optional<Path> path = parse_path(ch.target_path);
      if (!path) bad("unsupported target.path '" + ch.target_path + "'");
      t.path = *path;
      t.components = path_components(m, t.path, t.node);
      if (t.components <= 0) bad("weights target has no morph targets");

      if (smp.interpolation == "LINEAR") t.interpolation = Interpolation::linear;
      else if (smp.interpolation == "STEP") t.interpolation = Interpolation::step;
      else if (smp.interpolation == "CUBICSPLINE") t.interpolation = Interpolation::cubic;
      else bad("unknown interpolation '" + smp.interpolation + "'");

      std::vector<double> out;
      // Only the reads: their errors name the accessor, and this adds the channel to them.
      try {
        t.times = read_accessor(m, smp.input);
        out = read_accessor(m, smp.output);
      } catch (const Error& e) {
        bad(e.what());
      }
      const std::size_t keys = t.times.size(), width = static_cast<std::size_t>(t.components);
      const std::size_t per_key = t.interpolation == Interpolation::cubic ? 3 * width : width;
      if (out.size() != keys * per_key)
        bad("output holds " + std::to_string(out.size()) + " numbers, expected " + std::to_string(keys * per_key));
      if (t.interpolation == Interpolation::cubic) {
        // Each key stores (in-tangent, value, out-tangent), glTF 2.0 spec 3.11.
        t.in_tangents.resize(keys * width);
        t.values.resize(keys * width);
        t.out_tangents.resize(keys * width);
        for (std::size_t k = 0; k < keys; ++k) {
          const double* src = out.data() + k * per_key;
          std::copy_n(src, width, t.in_tangents.data() + k * width);
          std::copy_n(src + width, width, t.values.data() + k * width);
          std::copy_n(src + 2 * width, width, t.out_tangents.data() + k * width);
        }
      } else {
        t.values = std::move(out);
      }
      tracks.push_back(std::move(t));
    }
  }
  return tracks;
}

}  // namespace pinnbake::gltf
