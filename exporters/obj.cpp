#include "exporters/obj.h"

#include <cstdio>
#include <string>

#include "core/errors.h"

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
  const bool colours = !params.vertex_colors.empty();
  if (colours && params.vertex_colors.size() != mesh.vertices.size())
    throw InvalidParameter("write_obj " + path.string() + ": vertex_colors has " +
                           std::to_string(params.vertex_colors.size()) + " entries for " +
                           std::to_string(mesh.vertices.size()) + " vertices");
  if (colours) out += "# vertex colours: v x y z r g b, sRGB in [0, 1]\n";
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    out += 'v';
    for (int d = 0; d < 3; ++d) {
      out += ' ';
      detail::append_number(out, mesh.vertices[v][d]);
    }
    if (colours)
      for (int c = 0; c < 3; ++c) {
        out += ' ';
        // Three decimals (1/1000 steps) are finer than 8-bit colour.
        char buf[16];
        std::snprintf(buf, sizeof buf, "%.3f", detail::linear_to_srgb(params.vertex_colors[v][c]));
        out += buf;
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
