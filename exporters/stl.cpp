#include "exporters/stl.h"

#include <Eigen/Geometry>
#include <cstdint>
#include <limits>
#include <string>

#include "core/errors.h"
#include "exporters/detail_write.h"

namespace ctmesh::exporters {
namespace {

Eigen::Vector3f facet_normal(const TriangleMesh& mesh, const std::array<int, 3>& t) {
  const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(t[0])];
  const Eigen::Vector3d& b = mesh.vertices[static_cast<std::size_t>(t[1])];
  const Eigen::Vector3d& c = mesh.vertices[static_cast<std::size_t>(t[2])];
  Eigen::Vector3d n = (b - a).cross(c - a);
  const double len = n.norm();
  if (!(len > 0.0)) return Eigen::Vector3f::Zero();
  return (n / len).cast<float>();
}

}  // namespace

void write_stl(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params) {
  detail::check_mesh(mesh, "write_stl " + path.string());
  std::string out;
  const std::string src = detail::one_line(params.source_description);
  if (!params.ascii) {
    if (mesh.triangles.size() > std::numeric_limits<std::uint32_t>::max())
      throw InvalidInput("write_stl " + path.string() + ": more triangles than binary STL can count");
    std::string header = "ctmesh STL, units mm";
    if (!src.empty()) header += ", source: " + src;
    header.resize(80, '\0');
    out.reserve(84 + 50 * mesh.triangles.size());
    out += header;
    detail::append_le<std::uint32_t>(out, static_cast<std::uint32_t>(mesh.triangles.size()));
    for (const auto& t : mesh.triangles) {
      const Eigen::Vector3f n = facet_normal(mesh, t);
      for (int d = 0; d < 3; ++d) detail::append_le<float>(out, n[d]);
      for (int c = 0; c < 3; ++c)
        for (int d = 0; d < 3; ++d)
          detail::append_le<float>(out, static_cast<float>(mesh.vertices[static_cast<std::size_t>(t[c])][d]));
      detail::append_le<std::uint16_t>(out, 0);
    }
  } else {
    // The solid name is one token; the source goes into the rest of the line, which readers ignore.
    out += "solid ctmesh_mm";
    if (!src.empty()) out += " units mm, source: " + src;
    out += '\n';
    out.reserve(out.size() + 200 * mesh.triangles.size());
    for (const auto& t : mesh.triangles) {
      const Eigen::Vector3f n = facet_normal(mesh, t);
      out += "  facet normal ";
      for (int d = 0; d < 3; ++d) {
        if (d) out += ' ';
        detail::append_number(out, n[d]);
      }
      out += "\n    outer loop\n";
      for (int c = 0; c < 3; ++c) {
        out += "      vertex ";
        for (int d = 0; d < 3; ++d) {
          if (d) out += ' ';
          detail::append_number(out, static_cast<float>(mesh.vertices[static_cast<std::size_t>(t[c])][d]));
        }
        out += '\n';
      }
      out += "    endloop\n  endfacet\n";
    }
    out += "endsolid ctmesh_mm\n";
  }
  detail::write_bytes_atomically(path, out);
}

}  // namespace ctmesh::exporters
