#include "core/mesh.h"

#include <algorithm>
#include <utility>

#include "core/errors.h"
#include "core/volume.h"

namespace ctmesh {

HalfedgeMesh to_halfedge(const TriangleMesh& mesh) {
  HalfedgeMesh out;
  std::vector<HalfedgeMesh::VertexHandle> handles;
  handles.reserve(mesh.vertices.size());
  for (const auto& p : mesh.vertices) handles.push_back(out.add_vertex(HalfedgeMesh::Point(p.x(), p.y(), p.z())));
  const int nv = static_cast<int>(mesh.vertices.size());
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    for (int c = 0; c < 3; ++c)
      if (t[c] < 0 || t[c] >= nv)
        throw InvalidInput("to_halfedge: triangle " + std::to_string(f) + " has vertex index " +
                           std::to_string(t[c]) + " out of range");
    const auto fh = out.add_face(handles[t[0]], handles[t[1]], handles[t[2]]);
    if (!fh.is_valid())
      throw InvalidInput("to_halfedge: triangle " + std::to_string(f) +
                         " cannot be added (non-manifold edge or vertex, or repeated vertex); run 'ctmesh repair' first");
  }
  return out;
}

TriangleMesh to_triangle_mesh(const HalfedgeMesh& mesh) {
  TriangleMesh out;
  std::vector<int> index(mesh.n_vertices(), -1);
  out.vertices.reserve(mesh.n_vertices());
  for (auto vh : mesh.vertices()) {
    if (mesh.status(vh).deleted()) continue;
    index[vh.idx()] = static_cast<int>(out.vertices.size());
    const auto& p = mesh.point(vh);
    out.vertices.emplace_back(p[0], p[1], p[2]);
  }
  out.triangles.reserve(mesh.n_faces());
  for (auto fh : mesh.faces()) {
    if (mesh.status(fh).deleted()) continue;
    std::array<int, 3> t{};
    int c = 0;
    for (auto vh : mesh.fv_range(fh)) {
      if (c < 3) t[c] = index[vh.idx()];
      ++c;
    }
    if (c == 3) out.triangles.push_back(t);
  }
  return out;
}

TriangleMesh to_patient_frame(TriangleMesh mesh, const Grid& grid) {
  for (auto& p : mesh.vertices) p = grid.to_lps(p);
  if (grid.mirrored())
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
  return mesh;
}

TriangleMesh to_grid_frame(TriangleMesh mesh, const Grid& grid) {
  for (auto& p : mesh.vertices) p = grid.to_grid(p);
  if (grid.mirrored())
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
  return mesh;
}

}  // namespace ctmesh
