#include "exporters/ply.h"

#include <cstdint>
#include <string>

#include "core/errors.h"
#include "exporters/detail_write.h"

namespace ctmesh::exporters {

void write_ply(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params) {
  detail::check_mesh(mesh, "write_ply " + path.string());
  std::string out = "ply\n";
  out += params.ascii ? "format ascii 1.0\n" : "format binary_little_endian 1.0\n";
  out += "comment ctmesh mesh, units mm\n";
  const std::string src = detail::one_line(params.source_description);
  if (!src.empty()) out += "comment source " + src + "\n";
  out += "element vertex " + std::to_string(mesh.vertices.size()) + "\n";
  out += "property double x\nproperty double y\nproperty double z\n";
  const bool colours = !params.vertex_colors.empty();
  if (colours && params.vertex_colors.size() != mesh.vertices.size())
    throw InvalidParameter("write_ply " + path.string() + ": vertex_colors has " +
                           std::to_string(params.vertex_colors.size()) + " entries for " +
                           std::to_string(mesh.vertices.size()) + " vertices");
  const auto rgb = detail::srgb8_colors(params.vertex_colors);
  if (colours) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out += "element face " + std::to_string(mesh.triangles.size()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  if (!params.ascii) {
    out.reserve(out.size() + 24 * mesh.vertices.size() + 13 * mesh.triangles.size());
    for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
      for (int d = 0; d < 3; ++d) detail::append_le<double>(out, mesh.vertices[v][d]);
      if (colours)
        for (int c = 0; c < 3; ++c) detail::append_le<std::uint8_t>(out, rgb[v][c]);
    }
    for (const auto& t : mesh.triangles) {
      detail::append_le<std::uint8_t>(out, 3);
      for (int c = 0; c < 3; ++c) detail::append_le<std::int32_t>(out, t[c]);
    }
  } else {
    detail::append_ascii_vertices_and_faces(out, mesh, rgb);
  }
  detail::write_bytes_atomically(path, out);
}

}  // namespace ctmesh::exporters
