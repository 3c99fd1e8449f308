#include "exporters/off.h"

#include <string>

#include "exporters/detail_write.h"

namespace ctmesh::exporters {

void write_off(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params) {
  detail::check_mesh(mesh, "write_off " + path.string());
  // No comment lines: several OFF readers (OpenMesh's among them) do not accept '#'.
  std::string out = "OFF\n";
  out += std::to_string(mesh.vertices.size()) + " " + std::to_string(mesh.triangles.size()) + " 0\n";
  out.reserve(out.size() + 40 * mesh.vertices.size() + 24 * mesh.triangles.size());
  for (const auto& p : mesh.vertices) {
    for (int d = 0; d < 3; ++d) {
      if (d) out += ' ';
      detail::append_number(out, p[d]);
    }
    out += '\n';
  }
  for (const auto& t : mesh.triangles) {
    out += '3';
    for (int c = 0; c < 3; ++c) {
      out += ' ';
      detail::append_number(out, static_cast<long long>(t[c]));
    }
    out += '\n';
  }
  detail::write_bytes_atomically(path, out);
}

}  // namespace ctmesh::exporters
