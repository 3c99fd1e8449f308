#include "defects.h"

#include <gtest/gtest.h>

#include "support/shapes.h"

#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <limits>

namespace ctmesh::test {

TriangleMesh compact(const TriangleMesh& mesh) {
  std::vector<int> map(mesh.vertices.size(), -1);
  TriangleMesh out;
  for (const auto& t : mesh.triangles)
    for (int v : t)
      if (map[v] < 0) {
        map[v] = static_cast<int>(out.vertices.size());
        out.vertices.push_back(mesh.vertices[v]);
      }
  for (const auto& t : mesh.triangles) out.triangles.push_back({map[t[0]], map[t[1]], map[t[2]]});
  return out;
}

void write_ascii_stl(const std::string& path, const TriangleMesh& mesh) {
  FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw std::runtime_error("cannot write " + path);
  std::fprintf(f, "solid test\n");
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3d &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
    Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.norm() > 0) n.normalize();
    std::fprintf(f, "facet normal %.9g %.9g %.9g\n outer loop\n", n.x(), n.y(), n.z());
    for (const Eigen::Vector3d* p : {&a, &b, &c}) std::fprintf(f, "  vertex %.9g %.9g %.9g\n", p->x(), p->y(), p->z());
    std::fprintf(f, " endloop\nendfacet\n");
  }
  std::fprintf(f, "endsolid test\n");
  std::fclose(f);
}

bool fails_print_gate(const DefectCase& c) {
  for (const auto& e : c.expected)
    if (e != "near_contacts" && e != "near_folds") return true;
  return false;
}

bool not_representable_in_stl(const DefectCase& c) { return c.name == "nan_vertex" || c.name == "empty"; }

TriangleMesh defect_mesh(const std::string& name) {
  for (auto& c : defect_corpus())
    if (c.name == name) return std::move(c.mesh);
  ADD_FAILURE() << "no defect case named " << name;
  return {};
}

std::vector<DefectCase> defect_corpus() {
  std::vector<DefectCase> c;
  const TriangleMesh sphere = icosphere(10.0, 4);  // 320 faces, 162 vertices, r = 10 mm

  c.push_back({"clean_sphere", sphere, {}});
  c.push_back({"clean_torus", torus(10, 3, 32, 16), {}});
  // A sphere with a correctly oriented (inverted) cavity of radius 5.
  c.push_back({"clean_cavity", concat(sphere, flipped(icosphere(5.0, 4))), {}});

  {  // One face removed: a triangular hole.
    TriangleMesh m = sphere;
    m.triangles.erase(m.triangles.begin() + 17);
    c.push_back({"hole", m, {"boundary_edges"}});
  }
  {  // The fan of vertex 0 (5 faces) flipped: 5 rim edges disagree.
    TriangleMesh m = sphere;
    for (auto& t : m.triangles)
      if (t[0] == 0 || t[1] == 0 || t[2] == 0) std::swap(t[1], t[2]);
    c.push_back({"flipped_patch", m, {"inconsistent_edges"}});
  }
  {  // Face 5 appended again.
    TriangleMesh m = sphere;
    m.triangles.push_back(m.triangles[5]);
    c.push_back({"duplicate_face", m, {"duplicate_faces"}});
  }
  {  // Cubes [0,2]³ and [2,4]³ sharing the vertex (2,2,2).
    TriangleMesh m = concat(cube(2.0), cube(2.0, {2, 2, 2}));
    for (auto& t : m.triangles)
      for (int& i : t)
        if (i == 8) i = 7;
    c.push_back({"bow_tie", compact(m), {"non_manifold_vertices"}});
  }
  {  // A third face on the cube edge (0,0,0)–(3,0,0), apex (1.5,−3,1.5) outside: the edge has
     // three faces; the fin's two free edges are boundary edges by necessity.
    TriangleMesh m = cube(3.0);
    m.vertices.emplace_back(1.5, -3, 1.5);
    m.triangles.push_back({0, 1, 8});
    c.push_back({"fin", m, {"non_manifold_edges", "boundary_edges"}});
  }
  // Two spheres of radius 10 whose centres are about 10 mm apart (offset off-axis so that no
  // vertex of one coincides with a vertex of the other).
  c.push_back({"overlapping_shells", concat(sphere, icosphere(10.0, 4, {10, 0.3, 0.2})), {"self_intersections"}});
  {  // Vertex 0 pushed through the sphere to the far side: its fan crosses the surface.
    TriangleMesh m = sphere;
    m.vertices[0] = -1.3 * m.vertices[0] + Eigen::Vector3d(0.37, 0.21, 0.11);
    c.push_back({"fold", m, {"self_intersections"}});
  }
  {  // Cube [0,2]³: face (0,2,3) split at the midpoint m of its edge 0–3 into (0,2,m), (m,2,3)
     // while the neighbour (0,3,1) keeps the edge: a crack of three collinear boundary edges.
     // m touches the neighbour's edge, which is also a (touching) self-intersection.
    TriangleMesh m = cube(2.0);
    const int mid = static_cast<int>(m.vertices.size());
    m.vertices.push_back(0.5 * (m.vertices[0] + m.vertices[3]));
    m.triangles[0] = {0, 2, mid};
    m.triangles.push_back({mid, 2, 3});
    c.push_back({"t_junction", m, {"boundary_edges", "t_junctions", "self_intersections"}});
  }
  // A sphere of radius 0.3 mm (an icosahedron, 0.09 mm³) 30 mm away from the main sphere.
  c.push_back({"tiny_shell", concat(sphere, icosphere(0.3, 1, {30, 0, 0})), {"tiny_shells"}});
  c.push_back({"inward_shell", flipped(sphere), {"inward_shells"}});
  // A cavity with the outward winding (positive volume inside a shell).
  c.push_back({"cavity_wrong_way", concat(sphere, icosphere(5.0, 4)), {"inward_shells"}});
  {
    TriangleMesh m = sphere;
    m.vertices[7] = Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0);
    c.push_back({"nan_vertex", m, {"non_finite_vertices"}});
  }
  c.push_back({"empty", TriangleMesh{}, {"empty"}});
  // Two cubes [0,2]³ and [2 + 2e-6, 4]×[0.5,1.5]×[0.5,1.5]: 2 µm apart, below the near-contact
  // distance 1e-6 × the 4.5 mm diagonal, no shared vertex, no intersection. TetGen's own
  // tolerance is tighter, so this one is only what the fem gate refuses.
  c.push_back({"near_contact", concat(cube(2.0), box({2.0 + 2e-6, 0.5, 0.5}, {4, 1.5, 1.5})), {"near_contacts"}});
  return c;
}

}  // namespace ctmesh::test
