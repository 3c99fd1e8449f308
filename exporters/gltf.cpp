#include "exporters/gltf.h"

// The Debian library (libtinygltf2d) is compiled with TINYGLTF_IMPLEMENTATION and links the
// system stb_image, so this file only includes the declarations; the default image callbacks
// are left as the library was built (no images are ever written), which keeps the inline
// parts of the class identical to the library's (no ODR mismatch).
#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

#include "core/atomic_file.h"
#include "core/errors.h"

namespace ctmesh::exporters {
namespace {

static_assert(sizeof(float) == 4, "glTF buffers are float32");
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "glTF buffers are little endian; this writer copies host memory"
#endif

constexpr double kMetresPerMm = 0.001;
constexpr int kArrayBuffer = 34962;         // bufferView.target for vertex attributes
constexpr int kElementArrayBuffer = 34963;  // bufferView.target for indices

std::string lower_extension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

/// Appends raw bytes of `n` values to the buffer, then pads it to a multiple of 4 bytes so the
/// next view starts aligned for float32 / uint32 (accessor offsets must be multiples of the
/// component size).
template <class T>
std::size_t append_view(std::vector<unsigned char>& buf, const T* data, std::size_t n) {
  const std::size_t offset = buf.size();
  buf.resize(offset + n * sizeof(T));
  std::memcpy(buf.data() + offset, data, n * sizeof(T));
  while (buf.size() % 4) buf.push_back(0);
  return offset;
}

int add_view(tinygltf::Model& model, std::size_t offset, std::size_t bytes, int target) {
  tinygltf::BufferView v;
  v.buffer = 0;
  v.byteOffset = offset;
  v.byteLength = bytes;
  v.target = target;
  model.bufferViews.push_back(v);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

int add_vec3_accessor(tinygltf::Model& model, int view, std::size_t count, const std::vector<float>& xyz,
                      bool with_bounds) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.byteOffset = 0;
  a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  a.count = count;
  a.type = TINYGLTF_TYPE_VEC3;
  if (with_bounds) {
    // Exactly the float32 values in the buffer (float -> double is exact).
    a.minValues.assign(3, std::numeric_limits<double>::infinity());
    a.maxValues.assign(3, -std::numeric_limits<double>::infinity());
    for (std::size_t i = 0; i < count; ++i)
      for (int c = 0; c < 3; ++c) {
        a.minValues[c] = std::min(a.minValues[c], static_cast<double>(xyz[3 * i + c]));
        a.maxValues[c] = std::max(a.maxValues[c], static_cast<double>(xyz[3 * i + c]));
      }
  }
  model.accessors.push_back(a);
  return static_cast<int>(model.accessors.size()) - 1;
}

}  // namespace

Eigen::Matrix3d lps_to_gltf_rotation() {
  Eigen::Matrix3d m;
  m << 1, 0, 0,  //
      0, 0, 1,   //
      0, -1, 0;
  return m;
}

void GltfParams::validate() const {
  for (std::size_t i = 0; i < vertex_colors.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const float v = vertex_colors[i][c];
      if (!(v >= 0.0f && v <= 1.0f))
        throw InvalidParameter("GltfParams.vertex_colors[" + std::to_string(i) + "][" + std::to_string(c) +
                               "] = " + std::to_string(v) + " is outside [0, 1]");
    }
}

GltfReport write_gltf(const TriangleMesh& mesh, const std::filesystem::path& path, const GltfParams& params) {
  params.validate();
  const std::string what = "write_gltf(" + path.string() + ")";
  const std::size_t nv = mesh.vertices.size();
  if (mesh.triangles.empty()) throw InvalidInput(what + ": the mesh has no triangles");
  if (nv >= 0xffffffffULL) throw InvalidInput(what + ": too many vertices (" + std::to_string(nv) + ")");
  if (!params.vertex_colors.empty() && params.vertex_colors.size() != nv)
    throw InvalidInput(what + ": vertex_colors has " + std::to_string(params.vertex_colors.size()) +
                       " entries for " + std::to_string(nv) + " vertices");

  GltfReport report;
  report.binary = lower_extension(path) != ".gltf";
  report.vertices = nv;
  report.has_colors = !params.vertex_colors.empty();

  // Positions in the glTF frame, metres, as float32; normals are computed from these floats.
  const Eigen::Matrix3d rot = kMetresPerMm * lps_to_gltf_rotation();
  std::vector<float> pos(3 * nv);
  std::vector<Eigen::Vector3d> p(nv);
  for (std::size_t v = 0; v < nv; ++v) {
    const Eigen::Vector3d g = rot * mesh.vertices[v];
    for (int c = 0; c < 3; ++c) {
      pos[3 * v + c] = static_cast<float>(g[c]);
      if (!std::isfinite(pos[3 * v + c]))
        throw InvalidInput(what + ": vertex " + std::to_string(v) + " has a non-finite coordinate");
      p[v][c] = pos[3 * v + c];
    }
  }
  std::vector<std::uint32_t> idx;
  idx.reserve(3 * mesh.triangles.size());
  std::vector<Eigen::Vector3d> acc(nv, Eigen::Vector3d::Zero());
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    for (int c = 0; c < 3; ++c)
      if (t[c] < 0 || static_cast<std::size_t>(t[c]) >= nv)
        throw InvalidInput(what + ": triangle " + std::to_string(f) + " has vertex index " + std::to_string(t[c]) +
                           " out of range [0, " + std::to_string(nv) + ")");
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
      ++report.degenerate_dropped;
      continue;
    }
    // Twice the area times the unit normal: summing these weights each face by its area.
    const Eigen::Vector3d n = (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]);
    for (int c = 0; c < 3; ++c) {
      acc[t[c]] += n;
      idx.push_back(static_cast<std::uint32_t>(t[c]));
    }
  }
  if (idx.empty()) throw InvalidInput(what + ": every triangle repeats a vertex index");
  report.triangles = idx.size() / 3;

  std::vector<float> nrm(3 * nv);
  for (std::size_t v = 0; v < nv; ++v) {
    Eigen::Vector3d n = acc[v];
    const double len = n.norm();
    // Isolated vertices and vertices of zero-area triangles only have no defined normal; +Y
    // keeps the accessor valid (glTF requires unit normals).
    n = (len > 0.0 && std::isfinite(len)) ? Eigen::Vector3d(n / len) : Eigen::Vector3d(0, 1, 0);
    for (int c = 0; c < 3; ++c) nrm[3 * v + c] = static_cast<float>(n[c]);
  }

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "ctmesh";
  {
    tinygltf::Value::Object extras;
    extras["unit_scale"] = tinygltf::Value(std::string("1 glTF unit = 1 m; source coordinates in mm, LPS"));
    extras["source_frame"] = tinygltf::Value(std::string("LPS patient frame (x left, y posterior, z superior), mm"));
    tinygltf::Value::Array rows;
    const Eigen::Matrix3d m = lps_to_gltf_rotation();
    for (int r = 0; r < 3; ++r) {
      tinygltf::Value::Array row;
      for (int c = 0; c < 3; ++c) row.emplace_back(static_cast<int>(m(r, c)));
      rows.emplace_back(row);
    }
    extras["lps_to_gltf_rotation"] = tinygltf::Value(rows);
    extras["scale_m_per_mm"] = tinygltf::Value(kMetresPerMm);
    if (!params.source.empty()) extras["source"] = tinygltf::Value(params.source);
    model.asset.extras = tinygltf::Value(extras);
  }

  tinygltf::Buffer buffer;
  auto& buf = buffer.data;
  const std::size_t attr_bytes = 3 * nv * sizeof(float);
  const std::size_t pos_off = append_view(buf, pos.data(), pos.size());
  const std::size_t nrm_off = append_view(buf, nrm.data(), nrm.size());
  std::size_t col_off = 0;
  std::vector<float> col;
  if (report.has_colors) {
    col.resize(3 * nv);
    for (std::size_t v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) col[3 * v + c] = params.vertex_colors[v][c];
    col_off = append_view(buf, col.data(), col.size());
  }
  // uint16 only when no index can equal 65535, the primitive-restart value glTF forbids.
  const bool small = nv <= 0xffff;
  report.index_bits = small ? 16 : 32;
  std::size_t idx_off = 0, idx_bytes = 0;
  if (small) {
    std::vector<std::uint16_t> i16(idx.begin(), idx.end());
    idx_off = append_view(buf, i16.data(), i16.size());
    idx_bytes = i16.size() * sizeof(std::uint16_t);
  } else {
    idx_off = append_view(buf, idx.data(), idx.size());
    idx_bytes = idx.size() * sizeof(std::uint32_t);
  }
  model.buffers.push_back(std::move(buffer));

  const int pos_acc = add_vec3_accessor(model, add_view(model, pos_off, attr_bytes, kArrayBuffer), nv, pos, true);
  const int nrm_acc = add_vec3_accessor(model, add_view(model, nrm_off, attr_bytes, kArrayBuffer), nv, nrm, false);
  int col_acc = -1;
  if (report.has_colors)
    col_acc = add_vec3_accessor(model, add_view(model, col_off, attr_bytes, kArrayBuffer), nv, col, false);
  tinygltf::Accessor ia;
  ia.bufferView = add_view(model, idx_off, idx_bytes, kElementArrayBuffer);
  ia.byteOffset = 0;
  ia.componentType = small ? TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT : TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
  ia.count = idx.size();
  ia.type = TINYGLTF_TYPE_SCALAR;
  model.accessors.push_back(ia);
  const int idx_acc = static_cast<int>(model.accessors.size()) - 1;
  for (int c = 0; c < 3; ++c) {
    report.min_m[c] = model.accessors[pos_acc].minValues[c];
    report.max_m[c] = model.accessors[pos_acc].maxValues[c];
  }

  tinygltf::Material mat;
  mat.name = report.has_colors ? "vertex colour" : "bone";
  // Linear RGB of a light bone tone; white when COLOR_0 carries the colour.
  mat.pbrMetallicRoughness.baseColorFactor =
      report.has_colors ? std::vector<double>{1.0, 1.0, 1.0, 1.0} : std::vector<double>{0.80, 0.72, 0.60, 1.0};
  mat.pbrMetallicRoughness.metallicFactor = 0.0;
  mat.pbrMetallicRoughness.roughnessFactor = 0.6;
  model.materials.push_back(mat);

  const std::string name = params.name.empty() ? path.stem().string() : params.name;
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = pos_acc;
  prim.attributes["NORMAL"] = nrm_acc;
  if (col_acc >= 0) prim.attributes["COLOR_0"] = col_acc;
  prim.indices = idx_acc;
  prim.material = 0;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  tinygltf::Mesh gmesh;
  gmesh.name = name;
  gmesh.primitives.push_back(prim);
  model.meshes.push_back(gmesh);
  tinygltf::Node node;
  node.name = name;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.name = name;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  std::ostringstream out(std::ios::binary);
  tinygltf::TinyGLTF gltf;
  if (!gltf.WriteGltfSceneToStream(&model, out, /*prettyPrint=*/!report.binary, /*writeBinary=*/report.binary))
    throw ExternalToolError(what + ": tinygltf could not serialise the model");
  const std::string bytes = out.str();
  write_file_atomically(path, [&](const std::filesystem::path& temp) {
    std::FILE* f = std::fopen(temp.c_str(), "wb");
    if (!f) throw IoError(path.string() + ": cannot open for writing (" + std::strerror(errno) + ")");
    const std::size_t n = std::fwrite(bytes.data(), 1, bytes.size(), f);
    const bool ok = n == bytes.size() && std::fflush(f) == 0;
    const int err = errno;
    if (std::fclose(f) != 0 || !ok)
      throw IoError(path.string() + ": write failed (" + std::strerror(ok ? errno : err) + ")");
  });
  report.file_bytes = bytes.size();
  return report;
}

void write_gltf(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params) {
  GltfParams p;
  p.source = params.source_description;
  p.name = params.title;
  p.vertex_colors = params.vertex_colors;
  write_gltf(mesh, path, p);
}

nlohmann::json to_json(const GltfReport& r) {
  return nlohmann::json{{"format", r.binary ? "glb" : "gltf"},
                        {"vertices", r.vertices},
                        {"triangles", r.triangles},
                        {"degenerate_dropped", r.degenerate_dropped},
                        {"index_bits", r.index_bits},
                        {"has_colors", r.has_colors},
                        {"min_m", r.min_m},
                        {"max_m", r.max_m},
                        {"file_bytes", r.file_bytes}};
}

}  // namespace ctmesh::exporters
