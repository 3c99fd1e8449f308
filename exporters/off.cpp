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
  detail::append_ascii_vertices_and_faces(out, mesh);
  detail::write_bytes_atomically(path, out);
}

}  // namespace ctmesh::exporters
