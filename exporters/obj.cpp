#include "exporters/obj.h"

#include <string>

#include "exporters/detail_write.h"

namespace ctmesh::exporters {

void write_obj(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params) {
  detail::check_mesh(mesh, "write_obj " + path.string());
  std::string out = "# ctmesh mesh, units mm\n";
  const std::string src = detail::one_line(params.source_description);
  if (!src.empty()) out += "# source " + src + "\n";
  out += "# " + std::to_string(mesh.vertices.size()) + " vertices, " + std::to_string(mesh.triangles.size()) +
         " triangles\n";
  out.reserve(out.size() + 40 * mesh.vertices.size() + 24 * mesh.triangles.size());
  for (const auto& p : mesh.vertices) {
    out += 'v';
    for (int d = 0; d < 3; ++d) {
      out += ' ';
      detail::append_number(out, p[d]);
    }
    out += '\n';
  }
  for (const auto& t : mesh.triangles) {
    out += 'f';
    for (int c = 0; c < 3; ++c) {
      out += ' ';
      detail::append_number(out, static_cast<long long>(t[c]) + 1);
    }
    out += '\n';
  }
  detail::write_bytes_atomically(path, out);
}

}  // namespace ctmesh::exporters
