// Readers of src/meshio: every format variant on hand-written files with known content,
// and every malformed input refused with InvalidInput naming the file and the reason.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>

#include "core/errors.h"
#include "core/memory.h"
#include "meshio/read_mesh.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

namespace fs = std::filesystem;

fs::path put(const fs::path& dir, const std::string& name, const std::string& bytes) {
  const fs::path p = dir / name;
  std::ofstream(p, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return p;
}

template <class T>
void append(std::string& s, T v, bool big_endian = false) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian) std::reverse(b, b + sizeof(T));
  s.append(b, sizeof(T));
}

/// Expects read_mesh(path) to throw InvalidInput whose message names the file and contains `reason`.
void expect_invalid(const fs::path& path, const std::string& reason) {
  try {
    meshio::read_mesh(path);
    ADD_FAILURE() << path << ": no exception, expected '" << reason << "'";
  } catch (const InvalidInput& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path.string()), std::string::npos) << msg;
    EXPECT_NE(msg.find(reason), std::string::npos) << "message: " << msg << "\nexpected: " << reason;
  }
}

/// Binary STL of `n` facets (corners given), with an optional "solid" header.
std::string binary_stl(const std::vector<std::array<float, 9>>& facets, const std::string& header = "binary") {
  std::string s = header;
  s.resize(80, ' ');
  append<std::uint32_t>(s, static_cast<std::uint32_t>(facets.size()));
  for (const auto& f : facets) {
    for (int k = 0; k < 3; ++k) append<float>(s, 0.0f);
    for (float v : f) append<float>(s, v);
    append<std::uint16_t>(s, 0);
  }
  return s;
}

const std::vector<std::array<float, 9>> kTwoFacets = {
    {0, 0, 0, 1, 0, 0, 0, 1, 0},
    {1, 0, 0, 1, 1, 0, -0.0f, 1, 0},  // -0 welds with +0
};

TEST(ReadMesh, BinaryStlWeldsByExactCoordinates) {
  const auto dir = test::scratch_dir();
  const auto m = meshio::read_mesh(put(dir, "a.stl", binary_stl(kTwoFacets)));
  ASSERT_EQ(m.triangles.size(), 2u);
  EXPECT_EQ(m.vertices.size(), 4u);
  EXPECT_EQ(m.triangles[0], (std::array<int, 3>{0, 1, 2}));
  EXPECT_EQ(m.triangles[1], (std::array<int, 3>{1, 3, 2}));
  EXPECT_EQ(m.vertices[3], Eigen::Vector3d(1, 1, 0));
}

TEST(ReadMesh, BinaryStlStartingWithSolidIsDetectedByContent) {
  const auto dir = test::scratch_dir();
  const auto m = meshio::read_mesh(put(dir, "s.stl", binary_stl(kTwoFacets, "solid exported by some CAD tool")));
  EXPECT_EQ(m.triangles.size(), 2u);
  EXPECT_EQ(m.vertices.size(), 4u);
}

TEST(ReadMesh, AsciiStlAnyCaseAndSeveralSolids) {
  const auto dir = test::scratch_dir();
  const std::string text =
      "solid first part\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n"
      "  endloop\n endfacet\nendsolid first part\n"
      "SOLID two\r\nFACET NORMAL 0 0 1\r\nOUTER LOOP\r\nVERTEX 1 0 0\r\nVERTEX 1 1 0\r\nVERTEX 0 1 0\r\nENDLOOP\r\n"
      "ENDFACET\r\nENDSOLID two\r\n";
  const auto m = meshio::read_mesh(put(dir, "a.STL", text));
  ASSERT_EQ(m.triangles.size(), 2u);
  EXPECT_EQ(m.vertices.size(), 4u);
  EXPECT_EQ(m.triangles[1], (std::array<int, 3>{1, 3, 2}));
}

TEST(ReadMesh, MalformedStl) {
  const auto dir = test::scratch_dir();
  expect_invalid(put(dir, "empty.stl", ""), "empty file");
  std::string trunc = binary_stl(kTwoFacets);
  trunc.resize(trunc.size() - 7);
  expect_invalid(put(dir, "trunc.stl", trunc), "does not match a binary STL of 2 triangles");
  expect_invalid(put(dir, "short.stl", std::string(40, '\x01')), "truncated STL");
  expect_invalid(put(dir, "zero.stl", binary_stl({})), "no triangles");
  std::vector<std::array<float, 9>> nan = kTwoFacets;
  nan[1][4] = std::numeric_limits<float>::quiet_NaN();
  expect_invalid(put(dir, "nan.stl", binary_stl(nan)), "non-finite");
  const std::string facet = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n";
  expect_invalid(put(dir, "cut.stl", facet), "truncated ASCII STL");
  expect_invalid(put(dir, "word.stl", facet + "vertex 0 1 zero\nendloop\nendfacet\nendsolid\n"), "'zero' at line 6 is not a number");
  expect_invalid(put(dir, "noend.stl", facet + "vertex 0 1 0\nendloop\nendfacet\n"), "no 'endsolid'");
  expect_invalid(put(dir, "nan2.stl", facet + "vertex nan 1 0\nendloop\nendfacet\nendsolid\n"), "non-finite");
  expect_invalid(dir / "missing.stl", "no such file");
  expect_invalid(put(dir, "x.3ds", "abc"), "unknown mesh format '.3ds'");
}

/// A square (two vertices extra, one unreferenced) as a quad plus a triangle in PLY; the
/// properties are in unusual order and types, with extra properties and an extra element.
std::string ply_binary(bool big) {
  std::string s = std::string("ply\r\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
                  " 1.0\r\ncomment odd layout\r\nelement vertex 5\r\nproperty uchar red\r\nproperty float z\r\n"
                  "property list uchar int junk\r\nproperty double x\r\nproperty short y\r\n"
                  "element face 2\r\nproperty int flags\r\nproperty list uint ushort vertex_indices\r\n"
                  "element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\nend_header\r\n";
  const double xs[5] = {0, 2, 2, 0, 7}, ys[5] = {0, 0, 2, 2, 7};
  for (int v = 0; v < 5; ++v) {
    append<std::uint8_t>(s, 200, big);
    append<float>(s, 0.5f, big);
    append<std::uint8_t>(s, 2, big);
    append<std::int32_t>(s, 11, big);
    append<std::int32_t>(s, 12, big);
    append<double>(s, xs[v], big);
    append<std::int16_t>(s, static_cast<std::int16_t>(ys[v]), big);
  }
  append<std::int32_t>(s, 0, big);
  append<std::uint32_t>(s, 4, big);
  for (std::uint16_t i : {0, 1, 2, 3}) append<std::uint16_t>(s, i, big);
  append<std::int32_t>(s, 0, big);
  append<std::uint32_t>(s, 3, big);
  for (std::uint16_t i : {0, 2, 4}) append<std::uint16_t>(s, i, big);
  append<std::int32_t>(s, 0, big);
  append<std::int32_t>(s, 1, big);
  return s;
}

void expect_square(const TriangleMesh& m) {
  ASSERT_EQ(m.vertices.size(), 5u);
  ASSERT_EQ(m.triangles.size(), 3u);  // quad fan-triangulated + one triangle
  EXPECT_EQ(m.triangles[0], (std::array<int, 3>{0, 1, 2}));
  EXPECT_EQ(m.triangles[1], (std::array<int, 3>{0, 2, 3}));
  EXPECT_EQ(m.triangles[2], (std::array<int, 3>{0, 2, 4}));
  EXPECT_EQ(m.vertices[2], Eigen::Vector3d(2, 2, 0.5));
  EXPECT_EQ(m.vertices[4], Eigen::Vector3d(7, 7, 0.5));
}

TEST(ReadMesh, PlyBinaryBothEndiansAnyLayout) {
  const auto dir = test::scratch_dir();
  expect_square(meshio::read_mesh(put(dir, "le.ply", ply_binary(false))));
  expect_square(meshio::read_mesh(put(dir, "be.ply", ply_binary(true))));
}

const char* kPlyAscii =
    "ply\nformat ascii 1.0\nelement vertex 5\nproperty float32 y\nproperty float32 x\nproperty float32 z\n"
    "element face 2\nproperty list uint8 int32 vertex_index\nend_header\n"
    "0 0 0.5\n0 2 0.5\n2 2 0.5\n2 0 0.5\n7 7 0.5\n4 0 1 2 3\n3 0 2 4\n";

TEST(ReadMesh, PlyAscii) {
  const auto dir = test::scratch_dir();
  expect_square(meshio::read_mesh(put(dir, "a.ply", kPlyAscii)));
}

TEST(ReadMesh, MalformedPly) {
  const auto dir = test::scratch_dir();
  const std::string good = kPlyAscii;
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    s.replace(s.find(from), from.size(), to);
    return s;
  };
  expect_invalid(put(dir, "notply.ply", "PLY?\n"), "not a PLY file");
  expect_invalid(put(dir, "nohdr.ply", "ply\nformat ascii 1.0\nelement vertex 3\n"), "no end_header");
  expect_invalid(put(dir, "fmt.ply", replaced("ascii 1.0", "utf8 1.0")), "unknown PLY format");
  expect_invalid(put(dir, "type.ply", replaced("float32 y", "float128 y")), "unknown PLY property type");
  expect_invalid(put(dir, "idx.ply", replaced("3 0 2 4", "3 0 2 5")), "vertex index 5 out of range [0, 5)");
  expect_invalid(put(dir, "neg.ply", replaced("3 0 2 4", "3 0 2 -1")), "out of range");
  expect_invalid(put(dir, "two.ply", replaced("3 0 2 4", "2 0 2 4")), "fewer than 3");
  expect_invalid(put(dir, "nan.ply", replaced("7 7 0.5", "7 nan 0.5")), "non-finite");
  expect_invalid(put(dir, "word.ply", replaced("7 7 0.5", "7 seven 0.5")), "'seven' is not a number");
  expect_invalid(put(dir, "short.ply", replaced("3 0 2 4\n", "")), "truncated PLY");
  expect_invalid(put(dir, "extra.ply", good + "3 0 1 2\n"), "counts do not match");
  expect_invalid(put(dir, "noxyz.ply", replaced("property float32 z", "property float32 w")), "lacks x, y or z");
  std::string bin = ply_binary(false);
  bin.resize(bin.size() - 9);
  expect_invalid(put(dir, "trunc.ply", bin), "truncated PLY");
  // A header announcing 10^12 vertices in a small file is refused before allocating.
  std::string huge = ply_binary(false);
  huge.replace(huge.find("vertex 5"), 8, "vertex 1000000000000");
  expect_invalid(put(dir, "huge.ply", huge), "does not fit");
}

TEST(ReadMesh, ObjIndexFormsNegativeIndicesAndPolygons) {
  const auto dir = test::scratch_dir();
  const std::string text =
      "# comment\nmtllib x.mtl\no square\nv 0 0 0.5\nv 2 0 0.5 1.0\nv 2 2 0.5 0.1 0.2 0.3\nv 0 2 0.5\n"
      "vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\ng g1\nusemtl m\ns off\n"
      "f 1/1/1 2/2/1 3/3/1 4//1   # quad\nv 7 7 0.5\nf -5 -3 -1\nl 1 2\n";
  expect_square(meshio::read_mesh(put(dir, "a.obj", text)));
}

TEST(ReadMesh, MalformedObj) {
  const auto dir = test::scratch_dir();
  const std::string v = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  expect_invalid(put(dir, "idx.obj", v + "f 1 2 4\n"), "vertex index 4 out of range");
  expect_invalid(put(dir, "zero.obj", v + "f 0 1 2\n"), "malformed face reference '0'");
  expect_invalid(put(dir, "neg.obj", v + "f -1 -2 -4\n"), "vertex index -4 out of range");
  expect_invalid(put(dir, "vt.obj", v + "vt 0 0\nf 1/1 2/-2 3/1\n"), "texture index -2 out of range");
  expect_invalid(put(dir, "two.obj", v + "f 1 2\n"), "fewer than 3");
  expect_invalid(put(dir, "short.obj", "v 0 0\n"), "fewer than 3 coordinates");
  expect_invalid(put(dir, "nan.obj", "v 0 inf 0\n"), "non-finite");
  expect_invalid(put(dir, "word.obj", v + "f 1 b 3\n"), "malformed face reference 'b'");
  expect_invalid(put(dir, "none.obj", v), "no triangles");
}

TEST(ReadMesh, OffVariants) {
  const auto dir = test::scratch_dir();
  const std::string body = "0 0 0.5\n2 0 0.5\n2 2 0.5\n0 2 0.5\n7 7 0.5 # far\n\n4 0 1 2 3 255 0 0\n3 0 2 4\n";
  expect_square(meshio::read_mesh(put(dir, "a.off", "OFF\n# made by hand\n5 2 0\n" + body)));
  expect_square(meshio::read_mesh(put(dir, "b.off", "OFF 5 2 5\n" + body)));
  expect_square(meshio::read_mesh(put(dir, "c.off", "COFF\n5 2 0\n" + body)));
}

TEST(ReadMesh, MalformedOff) {
  const auto dir = test::scratch_dir();
  const std::string v = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n";
  expect_invalid(put(dir, "hdr.off", "ON\n3 1 0\n"), "not an OFF file");
  expect_invalid(put(dir, "4d.off", "4OFF\n3 1 0\n"), "unsupported OFF variant");
  expect_invalid(put(dir, "bin.off", "OFF BINARY\n"), "binary OFF");
  expect_invalid(put(dir, "cnt.off", "OFF\nthree 1 0\n"), "malformed OFF counts");
  expect_invalid(put(dir, "idx.off", v + "3 0 1 3\n"), "OFF vertex index 3 out of range [0, 3)");
  expect_invalid(put(dir, "few.off", v + "3 0 1\n"), "fewer indices than its count");
  expect_invalid(put(dir, "trunc.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n"), "truncated OFF");
  expect_invalid(put(dir, "extra.off", v + "3 0 1 2\n3 2 1 0\n"), "more lines than its counts");
  expect_invalid(put(dir, "nan.off", "OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n"), "non-finite");
  expect_invalid(put(dir, "huge.off", "OFF\n99999999 1 0\n"), "do not fit the file size");
}

TEST(ReadMesh, RespectsMemoryBudget) {
  const auto dir = test::scratch_dir();
  const auto path = put(dir, "a.stl", binary_stl(kTwoFacets));
  set_memory_budget_bytes(64);
  EXPECT_THROW(meshio::read_mesh(path), InvalidInput);
  set_memory_budget_bytes(0);
  EXPECT_NO_THROW(meshio::read_mesh(path));
}

TEST(ReadMesh, GarbageNeverCrashes) {
  // Seeded random bytes behind every extension and behind every valid prefix: either a mesh or InvalidInput.
  const auto dir = test::scratch_dir();
  std::uint64_t state = 12345;
  auto rnd = [&]() {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<char>(state >> 56);
  };
  const std::string prefixes[] = {"", "solid a\nfacet normal 0 0 1\n", "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n", "OFF\n3 1 0\n", "v 0 0 0\nf "};
  int n = 0;
  for (const auto& prefix : prefixes)
    for (const char* ext : {".stl", ".ply", ".obj", ".off"})
      for (int len : {1, 7, 50, 133, 400}) {
        std::string s = prefix;
        for (int k = 0; k < len; ++k) s += rnd();
        const auto p = put(dir, "g" + std::to_string(n++) + ext, s);
        try {
          const auto m = meshio::read_mesh(p);
          for (const auto& t : m.triangles)
            for (int c : t) EXPECT_TRUE(c >= 0 && c < static_cast<int>(m.vertices.size()));
        } catch (const InvalidInput&) {
        }
      }
}

}  // namespace
}  // namespace ctmesh
