#include "exporters/export_tets.h"

#include <algorithm>
#include <cctype>

#include "core/errors.h"
#include "exporters/inp.h"
#include "exporters/msh.h"
#include "exporters/vtu.h"

namespace ctmesh::exporters {
namespace {

using Writer = void (*)(const TetMesh&, const std::filesystem::path&, const FeExportParams&);
struct Entry {
  const char* extension;
  Writer write;
};
constexpr Entry kWriters[] = {{".inp", &write_inp}, {".vtu", &write_vtu}, {".msh", &write_msh}};

}  // namespace

std::vector<std::string> supported_tet_extensions() {
  std::vector<std::string> out;
  for (const auto& e : kWriters) out.emplace_back(e.extension);
  return out;
}

void write_tet_mesh(const TetMesh& mesh, const std::filesystem::path& path, const FeExportParams& params) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  for (const auto& e : kWriters)
    if (ext == e.extension) return e.write(mesh, path, params);
  std::string list;
  for (const auto& e : kWriters) list += std::string(list.empty() ? "" : ", ") + e.extension;
  throw InvalidParameter(path.string() + ": unsupported volume-mesh format '" + ext + "' (supported: " + list + ")");
}

}  // namespace ctmesh::exporters
