#include "exporters/msh.h"

#include <array>
#include <cmath>

#include "core/errors.h"
#include "exporters/detail_write.h"
#include "exporters/fe_common.h"

namespace ctmesh::exporters {
namespace {

// Gmsh's 10-node tetrahedron orders its edges (01, 12, 20, 30, 32, 31); ours are
// (ab, bc, ca, ad, bd, cd), so the last two swap.
constexpr std::array<int, 6> kGmshEdgeOrder = {0, 1, 2, 3, 5, 4};

void append_tet_nodes(std::string& out, const TetMesh& mesh, std::size_t t) {
  for (int v : mesh.tets[t]) {
    out += " ";
    detail::append_number(out, static_cast<long long>(v + 1));
  }
  if (!mesh.tet_mid_nodes.empty())
    for (int e : kGmshEdgeOrder) {
      out += " ";
      detail::append_number(out, static_cast<long long>(mesh.tet_mid_nodes[t][static_cast<std::size_t>(e)] + 1));
    }
  out += "\n";
}

}  // namespace

void write_msh(const TetMesh& mesh, const std::filesystem::path& path, const FeExportParams& params) {
  const std::string what = "write_msh " + path.string();
  detail::check_tet_mesh(mesh, what);
  const bool v22 = std::abs(params.msh_version - 2.2) < 1e-9;
  if (!v22 && std::abs(params.msh_version - 4.1) > 1e-9)
    throw InvalidParameter("FeExportParams.msh_version must be 4.1 or 2.2");
  const int type = mesh.tet_mid_nodes.empty() ? 4 : 11;  // Gmsh element types: 4-node / 10-node tetrahedron
  const int regions = detail::region_count(mesh);
  std::string out;
  out.reserve(mesh.nodes.size() * 60 + mesh.tets.size() * 50);
  out += v22 ? "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n" : "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n";
  out += "$PhysicalNames\n" + std::to_string(regions) + "\n";
  for (int r = 1; r <= regions; ++r) out += "3 " + std::to_string(r) + " \"REGION_" + std::to_string(r) + "\"\n";
  out += "$EndPhysicalNames\n";

  if (v22) {
    out += "$Nodes\n" + std::to_string(mesh.nodes.size()) + "\n";
    for (std::size_t i = 0; i < mesh.nodes.size(); ++i) {
      detail::append_number(out, static_cast<long long>(i + 1));
      for (int c = 0; c < 3; ++c) {
        out += " ";
        detail::append_number(out, mesh.nodes[i][c]);
      }
      out += "\n";
    }
    out += "$EndNodes\n$Elements\n" + std::to_string(mesh.tets.size()) + "\n";
    for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
      const std::string r = std::to_string(detail::region_of(mesh, t));
      out += std::to_string(t + 1) + " " + std::to_string(type) + " 2 " + r + " " + r;  // tags: physical, elementary
      append_tet_nodes(out, mesh, t);
    }
    out += "$EndElements\n";
    detail::write_bytes_atomically(path, out);
    return;
  }

  // MSH 4.1: one volume entity per region (bounding boxes are optional: written as 0).
  out += "$Entities\n0 0 0 " + std::to_string(regions) + "\n";
  for (int r = 1; r <= regions; ++r) out += std::to_string(r) + " 0 0 0 0 0 0 1 " + std::to_string(r) + " 0\n";
  out += "$EndEntities\n";
  // All nodes in one block attached to the first volume entity.
  out += "$Nodes\n1 " + std::to_string(mesh.nodes.size()) + " 1 " + std::to_string(mesh.nodes.size()) + "\n";
  out += "3 1 0 " + std::to_string(mesh.nodes.size()) + "\n";
  for (std::size_t i = 0; i < mesh.nodes.size(); ++i) {
    detail::append_number(out, static_cast<long long>(i + 1));
    out += "\n";
  }
  for (const auto& p : mesh.nodes) {
    for (int c = 0; c < 3; ++c) {
      detail::append_number(out, p[c]);
      out += c < 2 ? " " : "\n";
    }
  }
  out += "$EndNodes\n";
  std::vector<std::vector<std::size_t>> by_region(static_cast<std::size_t>(regions) + 1);
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) by_region[static_cast<std::size_t>(detail::region_of(mesh, t))].push_back(t);
  std::size_t blocks = 0;
  for (int r = 1; r <= regions; ++r) blocks += by_region[static_cast<std::size_t>(r)].empty() ? 0 : 1;
  out += "$Elements\n" + std::to_string(blocks) + " " + std::to_string(mesh.tets.size()) + " 1 " +
         std::to_string(mesh.tets.size()) + "\n";
  for (int r = 1; r <= regions; ++r) {
    const auto& tets = by_region[static_cast<std::size_t>(r)];
    if (tets.empty()) continue;
    out += "3 " + std::to_string(r) + " " + std::to_string(type) + " " + std::to_string(tets.size()) + "\n";
    for (std::size_t t : tets) {
      detail::append_number(out, static_cast<long long>(t + 1));
      append_tet_nodes(out, mesh, t);
    }
  }
  out += "$EndElements\n";
  detail::write_bytes_atomically(path, out);
}

}  // namespace ctmesh::exporters
