// Tests of the glTF/GLB writer: the LPS -> glTF rotation, read-back with tinygltf (positions,
// exact accessor bounds, unit outward normals, winding, index width, colours), the .gltf JSON
// read with nlohmann independently, errors, and the Khronos glTF validator (npm
// gltf-validator) as the independent judge, with a negative control.

#include "exporters/gltf.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <cstring>
#include <fstream>
#include <limits>
#include <regex>
#include <sstream>

#include "core/errors.h"
#include "curvature/curvature.h"
#include "exporters/export.h"
#include "io/read_volume.h"
#include "mc/marching_cubes.h"
#include "exporters/threemf_gltf_test_shapes.h"
#include "support/test_paths.h"

namespace ctmesh::exporters {
namespace {

namespace fs = std::filesystem;
using ctmesh::test::box;
using ctmesh::test::icosphere;
using ctmesh::test::signed_volume;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

tinygltf::Model load(const fs::path& file) {
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  const bool binary = file.extension() == ".glb";
  const bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warn, file.string())
                         : loader.LoadASCIIFromFile(&model, &err, &warn, file.string());
  EXPECT_TRUE(ok) << err;
  EXPECT_TRUE(err.empty()) << err;
  EXPECT_TRUE(warn.empty()) << warn;
  return model;
}

/// The values of an accessor as doubles (float32 / uint16 / uint32 components; honours byteStride).
std::vector<double> accessor_values(const tinygltf::Model& m, int index) {
  const auto& a = m.accessors.at(index);
  const auto& v = m.bufferViews.at(a.bufferView);
  const auto& b = m.buffers.at(v.buffer);
  const int ncomp = tinygltf::GetNumComponentsInType(a.type);
  const int csize = tinygltf::GetComponentSizeInBytes(a.componentType);
  const std::size_t stride = v.byteStride ? v.byteStride : static_cast<std::size_t>(ncomp * csize);
  EXPECT_LE(v.byteOffset + a.byteOffset + (a.count - 1) * stride + ncomp * csize, b.data.size());
  EXPECT_LE(a.byteOffset + (a.count - 1) * stride + ncomp * csize, v.byteLength);
  std::vector<double> out;
  out.reserve(a.count * ncomp);
  for (std::size_t i = 0; i < a.count; ++i)
    for (int c = 0; c < ncomp; ++c) {
      const unsigned char* p = b.data.data() + v.byteOffset + a.byteOffset + i * stride + c * csize;
      if (a.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT) {
        float f;
        std::memcpy(&f, p, 4);
        out.push_back(f);
      } else if (a.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) {
        std::uint16_t u;
        std::memcpy(&u, p, 2);
        out.push_back(u);
      } else {
        std::uint32_t u;
        std::memcpy(&u, p, 4);
        out.push_back(u);
      }
    }
  return out;
}

/// The expected glTF position of an LPS millimetre point, written out by hand from the header's
/// documentation: (x_gltf, y_gltf, z_gltf) = 0.001 * (L, S, A) = 0.001 * (x, z, -y).
Eigen::Vector3d expected_gltf(const Eigen::Vector3d& lps_mm) {
  return 0.001 * Eigen::Vector3d(lps_mm.x(), lps_mm.z(), -lps_mm.y());
}

// ---------------------------------------------------------------- frame

TEST(GltfFrame, RotationIsProperAndMapsTheDocumentedAxes) {
  const Eigen::Matrix3d m = lps_to_gltf_rotation();
  EXPECT_DOUBLE_EQ(m.determinant(), 1.0);
  EXPECT_TRUE((m * m.transpose()).isApprox(Eigen::Matrix3d::Identity(), 1e-15));
  EXPECT_TRUE((m * Eigen::Vector3d(1, 0, 0)).isApprox(Eigen::Vector3d(1, 0, 0)));   // left -> +X
  EXPECT_TRUE((m * Eigen::Vector3d(0, 0, 1)).isApprox(Eigen::Vector3d(0, 1, 0)));   // superior -> +Y (up)
  EXPECT_TRUE((m * Eigen::Vector3d(0, -1, 0)).isApprox(Eigen::Vector3d(0, 0, 1)));  // anterior -> +Z (front)
}

// ---------------------------------------------------------------- read-back

TEST(Gltf, GlbReadBackMatchesPositionsBoundsNormalsAndWinding) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "sphere.glb";
  const Eigen::Vector3d centre(-101.25, 33.3, -250.7);
  const double r_mm = 12.5;
  const TriangleMesh mesh = icosphere(r_mm, 3, centre);
  GltfParams params;
  params.name = "femur";
  params.source = "series 1.2.3";
  const GltfReport report = write_gltf(mesh, file, params);
  EXPECT_TRUE(report.binary);
  EXPECT_EQ(report.vertices, mesh.vertices.size());
  EXPECT_EQ(report.triangles, mesh.triangles.size());
  EXPECT_EQ(report.index_bits, 16);
  EXPECT_FALSE(report.has_colors);
  EXPECT_EQ(report.file_bytes, fs::file_size(file));
  EXPECT_EQ(slurp(file).substr(0, 4), "glTF");

  const tinygltf::Model m = load(file);
  EXPECT_EQ(m.asset.version, "2.0");
  EXPECT_EQ(m.asset.generator, "ctmesh");
  ASSERT_TRUE(m.asset.extras.Has("unit_scale"));
  EXPECT_EQ(m.asset.extras.Get("unit_scale").Get<std::string>(), "1 glTF unit = 1 m; source coordinates in mm, LPS");
  EXPECT_EQ(m.asset.extras.Get("source").Get<std::string>(), "series 1.2.3");
  ASSERT_EQ(m.meshes.size(), 1u);
  ASSERT_EQ(m.nodes.size(), 1u);
  ASSERT_EQ(m.scenes.size(), 1u);
  EXPECT_EQ(m.nodes[0].name, "femur");
  EXPECT_EQ(m.nodes[0].mesh, 0);
  ASSERT_EQ(m.meshes[0].primitives.size(), 1u);
  const auto& prim = m.meshes[0].primitives[0];
  EXPECT_EQ(prim.mode, TINYGLTF_MODE_TRIANGLES);
  ASSERT_EQ(prim.attributes.count("POSITION"), 1u);
  ASSERT_EQ(prim.attributes.count("NORMAL"), 1u);
  EXPECT_EQ(prim.attributes.count("COLOR_0"), 0u);
  const int pa = prim.attributes.at("POSITION"), na = prim.attributes.at("NORMAL");
  EXPECT_EQ(m.accessors[prim.indices].componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);

  const auto pos = accessor_values(m, pa);
  const auto nrm = accessor_values(m, na);
  const auto idx = accessor_values(m, prim.indices);
  ASSERT_EQ(pos.size(), 3 * mesh.vertices.size());
  ASSERT_EQ(nrm.size(), 3 * mesh.vertices.size());
  ASSERT_EQ(idx.size(), 3 * mesh.triangles.size());
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(idx[3 * f + c], mesh.triangles[f][c]);

  // Positions: the documented transform, to float32 precision (|x| < 0.3 m: ulp 3e-8 m).
  std::array<double, 3> lo{1e30, 1e30, 1e30}, hi{-1e30, -1e30, -1e30};
  double max_err = 0.0;
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    const Eigen::Vector3d e = expected_gltf(mesh.vertices[v]);
    for (int c = 0; c < 3; ++c) {
      max_err = std::max(max_err, std::abs(pos[3 * v + c] - e[c]));
      lo[c] = std::min(lo[c], pos[3 * v + c]);
      hi[c] = std::max(hi[c], pos[3 * v + c]);
    }
  }
  EXPECT_LE(max_err, 3e-8);
  // Accessor bounds: exactly the float32 extremes in the buffer.
  const auto& acc = m.accessors[pa];
  ASSERT_EQ(acc.minValues.size(), 3u);
  ASSERT_EQ(acc.maxValues.size(), 3u);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(acc.minValues[c], lo[c]) << c;
    EXPECT_EQ(acc.maxValues[c], hi[c]) << c;
    EXPECT_EQ(report.min_m[c], lo[c]);
    EXPECT_EQ(report.max_m[c], hi[c]);
  }
  // Normals: unit, outward (along the radius of the sphere), close to the analytic normal.
  const Eigen::Vector3d cg = expected_gltf(centre);
  double min_dot = 1.0;
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    const Eigen::Vector3d n(nrm[3 * v], nrm[3 * v + 1], nrm[3 * v + 2]);
    ASSERT_NEAR(n.norm(), 1.0, 1e-6);
    const Eigen::Vector3d radial = (Eigen::Vector3d(pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]) - cg).normalized();
    min_dot = std::min(min_dot, n.dot(radial));
  }
  EXPECT_GT(min_dot, 0.995) << "vertex normals deviate from the sphere's radial direction";
  // Winding: the rotation keeps the volume positive; mm^3 -> m^3 is 1e-9.
  TriangleMesh back;
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) back.vertices.emplace_back(pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]);
  back.triangles = mesh.triangles;
  EXPECT_NEAR(signed_volume(back), 1e-9 * signed_volume(mesh), 1e-5 * 1e-9 * signed_volume(mesh));
  EXPECT_GT(signed_volume(back), 0.0);
}

TEST(Gltf, GltfTextEmbedsTheBufferAsADataUri) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "box.GLTF";  // the extension is matched case-insensitively
  const TriangleMesh mesh = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(10, 20, 30));
  const GltfReport report = write_gltf(mesh, file);
  EXPECT_FALSE(report.binary);
  // Independent of tinygltf: parse the JSON with nlohmann.
  const auto j = nlohmann::json::parse(slurp(file));
  EXPECT_EQ(j.at("asset").at("version"), "2.0");
  EXPECT_EQ(j.at("asset").at("generator"), "ctmesh");
  ASSERT_EQ(j.at("buffers").size(), 1u);
  const std::string uri = j.at("buffers")[0].at("uri");
  EXPECT_EQ(uri.rfind("data:application/octet-stream;base64,", 0), 0u) << uri.substr(0, 60);
  EXPECT_EQ(j.at("buffers")[0].at("byteLength").get<std::size_t>() % 4, 0u);
  const auto& prim = j.at("meshes")[0].at("primitives")[0];
  const auto& pacc = j.at("accessors")[prim.at("attributes").at("POSITION").get<int>()];
  EXPECT_EQ(pacc.at("count"), 8);
  // The box spans x 0..10, y 0..20, z 0..30 mm: glTF (x, z, -y) m.
  EXPECT_EQ(pacc.at("min"), (std::vector<double>{0.0, 0.0, static_cast<float>(-0.02)}));
  EXPECT_EQ(pacc.at("max"), (std::vector<double>{static_cast<float>(0.01), static_cast<float>(0.03), 0.0}));
  EXPECT_EQ(j.at("accessors")[prim.at("indices").get<int>()].at("count"), 36);
  const tinygltf::Model m = load(file);
  EXPECT_EQ(m.accessors[m.meshes[0].primitives[0].attributes.at("POSITION")].count, 8u);
}

TEST(Gltf, ManyVerticesUseUint32IndicesAndIsolatedVerticesGetAUnitNormal) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "big.glb";
  TriangleMesh mesh = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  // 65535 vertices would still fit uint16 (max index 65534); 65536 must not.
  while (mesh.vertices.size() < 65536) mesh.vertices.emplace_back(0.5, 0.5, 0.5);
  mesh.triangles.push_back({0, 1, 65535});
  GltfReport report = write_gltf(mesh, file);
  EXPECT_EQ(report.index_bits, 32);
  tinygltf::Model m = load(file);
  const auto& prim = m.meshes[0].primitives[0];
  EXPECT_EQ(m.accessors[prim.indices].componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);
  const auto idx = accessor_values(m, prim.indices);
  ASSERT_EQ(idx.size(), 39u);
  EXPECT_EQ(idx.back(), 65535.0);
  const auto nrm = accessor_values(m, prim.attributes.at("NORMAL"));
  EXPECT_NEAR(Eigen::Vector3d(nrm[3 * 100], nrm[3 * 100 + 1], nrm[3 * 100 + 2]).norm(), 1.0, 1e-6);

  mesh.vertices.resize(65535);
  mesh.triangles.back()[2] = 65534;
  EXPECT_EQ(write_gltf(mesh, file).index_bits, 16);
}

TEST(Gltf, VertexColoursAreWrittenAsColor0) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "coloured.glb";
  const TriangleMesh mesh = icosphere(5.0, 1);
  std::vector<double> height;
  for (const auto& v : mesh.vertices) height.push_back(v.z());
  GltfParams params;
  params.vertex_colors = curvature::colour_map(height, -5.0, 5.0, curvature::ColourMap::diverging);
  const GltfReport report = write_gltf(mesh, file, params);
  EXPECT_TRUE(report.has_colors);
  const tinygltf::Model m = load(file);
  const auto& prim = m.meshes[0].primitives[0];
  ASSERT_EQ(prim.attributes.count("COLOR_0"), 1u);
  const auto col = accessor_values(m, prim.attributes.at("COLOR_0"));
  ASSERT_EQ(col.size(), 3 * mesh.vertices.size());
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(col[3 * v + c], params.vertex_colors[v][c]);
  ASSERT_EQ(m.materials.size(), 1u);
  EXPECT_EQ(m.materials[0].pbrMetallicRoughness.baseColorFactor, (std::vector<double>{1, 1, 1, 1}));
}

TEST(GltfParams, DefaultsAndValidate) {
  GltfParams p;
  EXPECT_TRUE(p.vertex_colors.empty());
  EXPECT_EQ(p.name, "");
  EXPECT_EQ(p.source, "");
  EXPECT_NO_THROW(p.validate());
  p.vertex_colors = {{0.0f, 0.5f, 1.0f}, {0.2f, 1.5f, 0.0f}};
  try {
    p.validate();
    FAIL() << "expected InvalidParameter";
  } catch (const InvalidParameter& e) {
    EXPECT_NE(std::string(e.what()).find("vertex_colors[1][1]"), std::string::npos) << e.what();
  }
  p.vertex_colors = {{std::nanf(""), 0.0f, 0.0f}};
  EXPECT_THROW(p.validate(), InvalidParameter);
}

TEST(Gltf, ExportParamsOverloadAndDefaultName) {
  const auto dir = test::scratch_dir();
  ExportParams e;
  e.source_description = "ctmesh mc scan.nrrd";
  write_gltf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)), dir / "tibia.glb", e);
  const tinygltf::Model m = load(dir / "tibia.glb");
  EXPECT_EQ(m.asset.extras.Get("source").Get<std::string>(), "ctmesh mc scan.nrrd");
  EXPECT_EQ(m.nodes[0].name, "tibia");
  EXPECT_EQ(m.meshes[0].name, "tibia");
  e.title = "left tibia";
  write_gltf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)), dir / "tibia.glb", e);
  EXPECT_EQ(load(dir / "tibia.glb").nodes[0].name, "left tibia");
}

TEST(Gltf, WriteMeshDispatchesGlbAndGltf) {
  const auto dir = test::scratch_dir();
  const TriangleMesh mesh = icosphere(3.0, 1);
  write_mesh(mesh, dir / "a.glb");
  write_mesh(mesh, dir / "b.gltf");
  EXPECT_EQ(slurp(dir / "a.glb").substr(0, 4), "glTF");
  EXPECT_EQ(slurp(dir / "b.gltf").substr(0, 1), "{");
  for (const char* name : {"a.glb", "b.gltf"}) {
    const tinygltf::Model m = load(dir / name);
    ASSERT_EQ(m.meshes.size(), 1u) << name;
    const auto& prim = m.meshes[0].primitives[0];
    EXPECT_EQ(m.accessors[prim.attributes.at("POSITION")].count, mesh.vertices.size()) << name;
    EXPECT_EQ(m.accessors[prim.indices].count, 3 * mesh.triangles.size()) << name;
  }
}

TEST(Gltf, ErrorsThrowTheDocumentedTypesAndLeaveNoFile) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "bad.glb";
  EXPECT_THROW(write_gltf(TriangleMesh{}, file), InvalidInput);
  TriangleMesh m = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  m.triangles[3][2] = 99;
  try {
    write_gltf(m, file);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("triangle 3"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad.glb"), std::string::npos) << e.what();
  }
  m = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  GltfParams p;
  p.vertex_colors.resize(7);
  EXPECT_THROW(write_gltf(m, file, p), InvalidInput);
  m.vertices[0].x() = std::numeric_limits<double>::infinity();
  EXPECT_THROW(write_gltf(m, file), InvalidInput);
  EXPECT_TRUE(fs::is_empty(dir)) << "no file and no temporary left behind";
  EXPECT_THROW(write_gltf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)), dir / "no" / "x.glb"), IoError);
}

// ---------------------------------------------------------------- Khronos validator

/// The npm package is installed once per build tree, under <build>/node (flock serialises
/// parallel test processes). Returns an empty string when usable, otherwise the skip reason.
std::string ensure_validator(fs::path* module_dir) {
  const fs::path prefix = fs::path(CTMESH_BINARY_DIR) / "node";
  *module_dir = prefix / "node_modules" / "gltf-validator";
  if (!test::have_program("node")) return "node is not installed";
  if (fs::exists(*module_dir / "package.json")) return "";
  if (!test::have_program("npm")) return "npm is not installed";
  if (!test::have_program("flock") || !test::have_program("timeout"))
    return "flock/timeout (util-linux, coreutils) are not installed";
  fs::create_directories(prefix);
  std::string out;
  // `timeout` bounds a registry that does not answer; the whole test then skips.
  const std::string cmd = "cd '" + prefix.string() +
                          "' && flock .install.lock sh -c 'test -f node_modules/gltf-validator/package.json || "
                          "timeout 300 npm install --prefix \"" +
                          prefix.string() + "\" --no-audit --no-fund --loglevel=error gltf-validator@2.0.0-dev.3.10'";
  const int rc = test::run_command(cmd, &out);
  if (rc != 0 || !fs::exists(*module_dir / "package.json")) return "npm install gltf-validator failed: " + out;
  return "";
}

struct Validation {
  int exit_code = -1;
  int errors = -1;
  int warnings = -1;
  std::string output;
};

Validation validate_file(const fs::path& module_dir, const fs::path& file) {
  const fs::path script = file.parent_path() / "validate.js";
  {
    std::ofstream js(script);
    js << "const v = require(" << nlohmann::json(module_dir.string()).dump() << "), fs = require('fs');\n"
       << "const f = process.argv[2];\n"
       << "v.validateBytes(new Uint8Array(fs.readFileSync(f)), {uri: f, maxIssues: 100}).then(r => {\n"
       << "  const i = r.issues;\n"
       << "  console.log('errors', i.numErrors, 'warnings', i.numWarnings);\n"
       << "  for (const m of i.messages) console.log(m.severity, m.code, m.pointer || '', m.message);\n"
       << "  process.exit(i.numErrors ? 1 : 0);\n"
       << "}, e => { console.log('failed', e); process.exit(2); });\n";
  }
  Validation v;
  v.exit_code = test::run_command("node '" + script.string() + "' '" + file.string() + "'", &v.output);
  std::smatch mm;
  static const std::regex re(R"(errors (\d+) warnings (\d+))");
  if (std::regex_search(v.output, mm, re)) {
    v.errors = std::stoi(mm[1]);
    v.warnings = std::stoi(mm[2]);
  }
  return v;
}

TEST(GltfValidator, GlbAndGltfHaveNoErrorsAndNoWarnings) {
  fs::path module_dir;
  const std::string why = ensure_validator(&module_dir);
  if (!why.empty()) GTEST_SKIP() << why;
  const auto dir = test::scratch_dir();
  const TriangleMesh mesh = icosphere(20.0, 3, Eigen::Vector3d(-80.5, 120.25, -300.0));
  std::vector<double> x;
  for (const auto& v : mesh.vertices) x.push_back(v.x());
  GltfParams coloured;
  coloured.vertex_colors = curvature::colour_map(x, -100.0, -60.0, curvature::ColourMap::sequential);
  write_gltf(mesh, dir / "plain.glb");
  write_gltf(mesh, dir / "plain.gltf");
  write_gltf(mesh, dir / "coloured.glb", coloured);
  write_gltf(mesh, dir / "coloured.gltf", coloured);
  for (const char* name : {"plain.glb", "plain.gltf", "coloured.glb", "coloured.gltf"}) {
    const Validation v = validate_file(module_dir, dir / name);
    EXPECT_EQ(v.exit_code, 0) << name << "\n" << v.output;
    EXPECT_EQ(v.errors, 0) << name << "\n" << v.output;
    EXPECT_EQ(v.warnings, 0) << name << "\n" << v.output;
  }
}

TEST(GltfValidator, RealHeadCtSkullIsValid) {
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  fs::path module_dir;
  const std::string why = ensure_validator(&module_dir);
  if (!why.empty()) GTEST_SKIP() << why;
  const auto dir = test::scratch_dir();
  const Volume vol = io::read_volume(test::shared_data_dir() / "vtk_headsq" / "headsq.nrrd").volume;
  mc::McParams mp;
  mp.threshold = 1150.0;  // bone (SOURCES.md)
  const TriangleMesh mesh = to_patient_frame(mc::marching_cubes(vol, mp).mesh, vol.grid);
  const auto report = write_gltf(mesh, dir / "skull.glb");
  EXPECT_EQ(report.triangles, mesh.triangles.size());
  const Validation v = validate_file(module_dir, dir / "skull.glb");
  EXPECT_EQ(v.exit_code, 0) << v.output;
  EXPECT_EQ(v.errors, 0) << v.output;
  EXPECT_EQ(v.warnings, 0) << v.output;
  const tinygltf::Model m = load(dir / "skull.glb");
  const auto& prim = m.meshes[0].primitives[0];
  EXPECT_EQ(m.accessors[prim.attributes.at("POSITION")].count, mesh.vertices.size());
  EXPECT_EQ(m.accessors[prim.indices].count, 3 * mesh.triangles.size());
}

// What `ctmesh export --color curvature|quality` writes: export_mesh() (gated) with COLOR_0, on an
// icosphere and, when the data is there, on the largest bone of the head CT.
TEST(GltfValidator, GatedExportWithCurvatureAndQualityColoursHasNoErrorsAndNoWarnings) {
  fs::path module_dir;
  const std::string why = ensure_validator(&module_dir);
  if (!why.empty()) GTEST_SKIP() << why;
  const auto dir = test::scratch_dir();
  std::vector<std::pair<std::string, TriangleMesh>> meshes = {
      {"ball", icosphere(20.0, 3, Eigen::Vector3d(-80.5, 120.25, -300.0))}};
  if (test::has_shared_data("vtk_headsq/headsq.nrrd")) {
    const Volume vol = io::read_volume(test::shared_data_dir() / "vtk_headsq" / "headsq.nrrd").volume;
    mc::McParams mp;
    mp.threshold = 1150.0;  // bone (SOURCES.md)
    mp.keep_largest_component = true;
    meshes.emplace_back("skull", to_patient_frame(mc::marching_cubes(vol, mp).mesh, vol.grid));
  }
  for (const auto& [name, mesh] : meshes) {
    const curvature::CurvatureResult c = curvature::mean_curvature(mesh);
    ExportParams curv;
    // Marching cubes leaves slivers the print gate calls degenerate: the skull goes ungated.
    curv.gate = name == "skull" ? GateProfile::none : GateProfile::print;
    curv.vertex_colors = curvature::colour_map(c.mean_curvature_per_mm, c.report.lo_per_mm, c.report.hi_per_mm,
                                               curvature::ColourMap::diverging);
    ExportParams qual;
    qual.gate = curv.gate;
    qual.vertex_colors =
        curvature::colour_map(curvature::vertex_radius_ratio(mesh), 0.0, 1.0, curvature::ColourMap::sequential);
    for (const auto& [tag, params] : {std::make_pair("curv", curv), std::make_pair("qual", qual)})
      for (const char* ext : {".glb", ".gltf"}) {
        const fs::path file = dir / (name + "_" + tag + ext);
        const ExportReport r = export_mesh(mesh, file, params);
        ASSERT_TRUE(r.written && r.has_colors) << file;
        const Validation v = validate_file(module_dir, file);
        EXPECT_EQ(v.exit_code, 0) << file << "\n" << v.output;
        EXPECT_EQ(v.errors, 0) << file << "\n" << v.output;
        EXPECT_EQ(v.warnings, 0) << file << "\n" << v.output;
        const tinygltf::Model m = load(file);
        const auto& prim = m.meshes[0].primitives[0];
        EXPECT_EQ(m.accessors[prim.attributes.at("POSITION")].count, mesh.vertices.size());
        EXPECT_EQ(m.accessors[prim.attributes.at("COLOR_0")].count, mesh.vertices.size());
        EXPECT_EQ(m.accessors[prim.indices].count, 3 * mesh.triangles.size());
      }
  }
}

TEST(GltfValidator, NegativeControlWrongMaxIsAnError) {
  fs::path module_dir;
  const std::string why = ensure_validator(&module_dir);
  if (!why.empty()) GTEST_SKIP() << why;
  const auto dir = test::scratch_dir();
  write_gltf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(10, 20, 30)), dir / "box.gltf");
  auto j = nlohmann::json::parse(slurp(dir / "box.gltf"));
  const int pa = j["meshes"][0]["primitives"][0]["attributes"]["POSITION"];
  j["accessors"][pa]["max"][0] = 0.5;
  { std::ofstream(dir / "broken.gltf") << j.dump(); }
  const Validation v = validate_file(module_dir, dir / "broken.gltf");
  EXPECT_EQ(v.exit_code, 1) << v.output;
  EXPECT_GE(v.errors, 1) << v.output;
  EXPECT_NE(v.output.find("ACCESSOR_MAX_MISMATCH"), std::string::npos) << v.output;
}

}  // namespace
}  // namespace ctmesh::exporters
