#include "exporters/export.h"

#include <algorithm>
#include <cctype>

#include "core/errors.h"
#include "exporters/gltf.h"
#include "exporters/obj.h"
#include "exporters/off.h"
#include "exporters/ply.h"
#include "exporters/stl.h"
#include "exporters/threemf.h"

namespace ctmesh::exporters {
namespace {

static_assert(sizeof(float) == 4 && sizeof(double) == 8, "binary writers assume IEEE float32/float64");
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the binary writers (detail::append_le) assume a little-endian host"
#endif

using Writer = void (*)(const TriangleMesh&, const std::filesystem::path&, const ExportParams&);

struct WriterEntry {
  const char* extension;  ///< lower case, with the dot
  Writer write;
};

// The one place to register a format.
constexpr WriterEntry kWriters[] = {
    {".stl", &write_stl},
    {".ply", &write_ply},
    {".obj", &write_obj},
    {".off", &write_off},
    {".3mf", &write_3mf},   // the ExportParams overload
    {".glb", &write_gltf},   // binary glTF
    {".gltf", &write_gltf},  // JSON glTF, buffer embedded as a data URI
};

std::string lower_ext(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

const WriterEntry* find_writer(const std::filesystem::path& path) {
  const std::string ext = lower_ext(path);
  for (const auto& w : kWriters)
    if (ext == w.extension) return &w;
  return nullptr;
}

}  // namespace

void write_mesh(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params) {
  const WriterEntry* w = find_writer(path);
  if (!w) {
    std::string list;
    for (const auto& e : supported_mesh_extensions()) list += (list.empty() ? "" : ", ") + e;
    const std::string ext = lower_ext(path);
    throw InvalidParameter("write_mesh: " + path.string() + ": unsupported mesh format '" +
                           (ext.empty() ? std::string("(no extension)") : ext) + "' (supported: " + list + ")");
  }
  w->write(mesh, path, params);
}

std::vector<std::string> supported_mesh_extensions() {
  std::vector<std::string> out;
  for (const auto& w : kWriters) out.emplace_back(w.extension);
  return out;
}

bool is_supported_mesh_path(const std::filesystem::path& path) { return find_writer(path) != nullptr; }

}  // namespace ctmesh::exporters
