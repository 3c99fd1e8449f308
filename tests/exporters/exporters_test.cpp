// Writers of exporters/: each format is read back by an independent parser (OpenMesh's
// readers) and by ctmesh::meshio; text formats are also compared with golden text.
#include <OpenMesh/Core/IO/MeshIO.hh>  // must precede the mesh kernel headers

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

#include "core/errors.h"
#include "core/mesh.h"
#include "exporters/export.h"
#include "exporters/obj.h"
#include "exporters/off.h"
#include "exporters/ply.h"
#include "exporters/stl.h"
#include "meshio/read_mesh.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

namespace fs = std::filesystem;

/// Regular octahedron of radius 10 mm around (1, 2, 3), outward (counter-clockwise seen from outside),
/// with coordinates that are not exact in float (0.1) to exercise precision.
TriangleMesh octahedron() {
  TriangleMesh m;
  const Eigen::Vector3d c(1.1, 2.2, 3.3);
  m.vertices = {c + Eigen::Vector3d(10, 0, 0),  c + Eigen::Vector3d(-10, 0, 0), c + Eigen::Vector3d(0, 10, 0),
                c + Eigen::Vector3d(0, -10, 0), c + Eigen::Vector3d(0, 0, 10),  c + Eigen::Vector3d(0, 0, -10)};
  m.triangles = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return m;
}

double signed_volume(const TriangleMesh& m) {
  double v = 0;
  for (const auto& t : m.triangles)
    v += m.vertices[t[0]].dot(m.vertices[t[1]].cross(m.vertices[t[2]])) / 6.0;
  return v;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// Same triangles, corner by corner, within `tol` mm.
void expect_same_mesh(const TriangleMesh& a, const TriangleMesh& b, double tol) {
  ASSERT_EQ(a.triangles.size(), b.triangles.size());
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  for (std::size_t f = 0; f < a.triangles.size(); ++f)
    for (int c = 0; c < 3; ++c)
      EXPECT_LE((a.vertices[a.triangles[f][c]] - b.vertices[b.triangles[f][c]]).norm(), tol) << "triangle " << f;
}

HalfedgeMesh openmesh_read(const fs::path& p) {
  HalfedgeMesh m;
  OpenMesh::IO::Options opt;
  EXPECT_TRUE(OpenMesh::IO::read_mesh(m, p.string(), opt)) << p;
  return m;
}

TEST(Exporters, DefaultsAreDocumented) {
  const exporters::ExportParams p;
  EXPECT_FALSE(p.ascii);
  EXPECT_TRUE(p.source_description.empty());
}

TEST(Exporters, BinaryStlLayoutAndHeader) {
  const auto dir = test::scratch_dir();
  const auto mesh = octahedron();
  exporters::ExportParams params;
  params.source_description = "unit test\nline two";
  exporters::write_stl(mesh, dir / "o.stl", params);
  const std::string bytes = slurp(dir / "o.stl");
  ASSERT_EQ(bytes.size(), 84u + 50u * 8u);
  const std::string header = bytes.substr(0, 80);
  EXPECT_NE(header.find("units mm"), std::string::npos);
  EXPECT_NE(header.find("unit test line two"), std::string::npos);
  std::uint32_t n = 0;
  std::memcpy(&n, bytes.data() + 80, 4);
  EXPECT_EQ(n, 8u);
  // First facet normal: outward unit normal of (0, 2, 4), i.e. (1, 1, 1)/sqrt(3).
  float normal[3];
  std::memcpy(normal, bytes.data() + 84, 12);
  for (float c : normal) EXPECT_NEAR(c, 1.0 / std::sqrt(3.0), 1e-6);
  // Independent reader: OpenMesh's STL reader.
  const HalfedgeMesh om = openmesh_read(dir / "o.stl");
  EXPECT_EQ(om.n_vertices(), 6u);
  EXPECT_EQ(om.n_faces(), 8u);
}

TEST(Exporters, RoundTripEveryFormatThroughOwnAndOpenMeshReaders) {
  const auto dir = test::scratch_dir();
  const auto mesh = octahedron();
  const double vol = signed_volume(mesh);
  ASSERT_GT(vol, 0);
  struct Case { const char* name; bool ascii; double tol; };
  // STL stores float32: 1.1 + 10 in float differs by < 1e-6 mm; the other formats are exact.
  for (const Case c : {Case{"a.stl", false, 2e-6}, Case{"b.stl", true, 2e-6}, Case{"c.ply", false, 0.0},
                       Case{"d.ply", true, 0.0}, Case{"e.obj", false, 0.0}, Case{"f.off", false, 0.0},
                       Case{"G.STL", false, 2e-6}}) {
    SCOPED_TRACE(c.name);
    exporters::ExportParams params;
    params.ascii = c.ascii;
    params.source_description = "octahedron";
    exporters::write_mesh(mesh, dir / c.name, params);
    const TriangleMesh back = meshio::read_mesh(dir / c.name);
    expect_same_mesh(mesh, back, c.tol);
    EXPECT_NEAR(signed_volume(back), vol, 1e-4);
    const HalfedgeMesh om = openmesh_read(dir / c.name);
    EXPECT_EQ(om.n_vertices(), 6u);
    ASSERT_EQ(om.n_faces(), 8u);
    const TriangleMesh omt = to_triangle_mesh(om);
    EXPECT_NEAR(signed_volume(omt), vol, 1e-3);  // orientation kept
  }
}

TEST(Exporters, AsciiAndBinaryStlReadBackIdentically) {
  const auto dir = test::scratch_dir();
  const auto mesh = octahedron();
  exporters::ExportParams ascii;
  ascii.ascii = true;
  exporters::write_stl(mesh, dir / "b.stl");
  exporters::write_stl(mesh, dir / "a.stl", ascii);
  const auto b = meshio::read_mesh(dir / "b.stl");
  const auto a = meshio::read_mesh(dir / "a.stl");
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  for (std::size_t v = 0; v < a.vertices.size(); ++v) EXPECT_EQ(a.vertices[v], b.vertices[v]);
  EXPECT_EQ(a.triangles, b.triangles);
}

TEST(Exporters, GoldenTextOfObjOffAndAsciiPly) {
  const auto dir = test::scratch_dir();
  TriangleMesh tri;
  tri.vertices = {{0, 0, 0}, {1.5, 0, 0}, {0, 0.1, -2}};
  tri.triangles = {{0, 1, 2}};
  exporters::ExportParams params;
  params.ascii = true;
  params.source_description = "golden";
  exporters::write_mesh(tri, dir / "t.obj", params);
  exporters::write_mesh(tri, dir / "t.off", params);
  exporters::write_mesh(tri, dir / "t.ply", params);
  EXPECT_EQ(slurp(dir / "t.obj"),
            "# ctmesh mesh, units mm\n# source golden\n# 3 vertices, 1 triangles\n"
            "v 0 0 0\nv 1.5 0 0\nv 0 0.1 -2\nf 1 2 3\n");
  EXPECT_EQ(slurp(dir / "t.off"), "OFF\n3 1 0\n0 0 0\n1.5 0 0\n0 0.1 -2\n3 0 1 2\n");
  EXPECT_EQ(slurp(dir / "t.ply"),
            "ply\nformat ascii 1.0\ncomment ctmesh mesh, units mm\ncomment source golden\nelement vertex 3\n"
            "property double x\nproperty double y\nproperty double z\nelement face 1\n"
            "property list uchar int vertex_indices\nend_header\n0 0 0\n1.5 0 0\n0 0.1 -2\n3 0 1 2\n");
}

TEST(Exporters, UnknownExtensionThrowsAndWritesNothing) {
  const auto dir = test::scratch_dir();
  try {
    exporters::write_mesh(octahedron(), dir / "x.xyz");
    FAIL() << "no exception";
  } catch (const InvalidParameter& e) {
    EXPECT_NE(std::string(e.what()).find(".xyz"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find(".stl"), std::string::npos);
  }
  EXPECT_THROW(exporters::write_mesh(octahedron(), dir / "noext"), InvalidParameter);
  EXPECT_TRUE(fs::is_empty(dir));
  EXPECT_TRUE(exporters::is_supported_mesh_path("A.PLY"));
  EXPECT_FALSE(exporters::is_supported_mesh_path("a.3ds"));
}

TEST(Exporters, BadMeshIsRefusedWithoutPartialFile) {
  const auto dir = test::scratch_dir();
  TriangleMesh bad = octahedron();
  bad.triangles.push_back({0, 1, 6});
  for (const char* name : {"a.stl", "a.ply", "a.obj", "a.off"}) {
    EXPECT_THROW(exporters::write_mesh(bad, dir / name), InvalidInput) << name;
  }
  TriangleMesh nan = octahedron();
  nan.vertices[2].x() = std::nan("");
  EXPECT_THROW(exporters::write_mesh(nan, dir / "n.stl"), InvalidInput);
  EXPECT_TRUE(fs::is_empty(dir));
}

TEST(Exporters, UnwritableTargetThrowsIoError) {
  const auto dir = test::scratch_dir();
  EXPECT_THROW(exporters::write_mesh(octahedron(), dir / "missing_dir" / "a.stl"), IoError);
}

}  // namespace
}  // namespace ctmesh
