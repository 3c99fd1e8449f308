// export_mesh(): the gate before writing, the float32 check, --recenter, vertex colours, the
// `ctmesh export` command (exit codes, no file left behind), and the clients of CLIENTS.md on
// exported phantom and real-volume meshes: admesh -e (STL), prusa-slicer --info / --export-gcode (3MF).
#include "exporters/export.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <nlohmann/json.hpp>

#include <cstdio>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

#include "check/measures.h"
#include "core/errors.h"
#include "core/volume.h"
#include "curvature/curvature.h"
#include "io/read_volume.h"
#include "mc/marching_cubes.h"
#include "meshio/read_mesh.h"
#include "phantom/phantom.h"
#include "support/shapes.h"
#include "support/test_paths.h"

namespace ctmesh::exporters {
namespace {

namespace fs = std::filesystem;

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

const Eigen::Vector3d kScanner(-80.5, 120.25, -300.0);  // far from the origin, as a scan is

TriangleMesh open_box() {
  TriangleMesh m = test::box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(10, 10, 10));
  m.triangles.pop_back();
  return m;
}

/// A closed, well-shaped cube of edge 2e-5 mm at (1000, 1000, 1000) mm: it passes the print gate
/// in double precision (ρ = 0.83, face area 2e-10 mm² > 1e-10), but float32 has a spacing of
/// 6.1e-5 mm at 1000, so all eight corners round to the same point.
TriangleMesh sub_float_cube() { return test::cube(2e-5, Eigen::Vector3d(1000, 1000, 1000)); }

TEST(ExportParams, DefaultsAndGateNames) {
  const ExportParams p;
  EXPECT_EQ(p.gate, GateProfile::print);
  EXPECT_FALSE(p.recenter);
  EXPECT_FALSE(p.ascii);
  EXPECT_TRUE(p.vertex_colors.empty());
  for (GateProfile g : {GateProfile::print, GateProfile::fem, GateProfile::none}) EXPECT_EQ(parse_gate_profile(to_string(g)), g);
  EXPECT_THROW(parse_gate_profile("strict"), InvalidParameter);
}

TEST(ExportMesh, EveryFormatIsGatedWrittenAndReported) {
  const auto dir = test::scratch_dir();
  const TriangleMesh mesh = test::icosphere(10.0, 3, kScanner);
  for (const char* name : {"s.stl", "s.3mf", "s.glb", "s.gltf", "s.ply", "s.obj", "s.off"}) {
    const ExportReport r = export_mesh(mesh, dir / name);
    EXPECT_TRUE(r.written) << name;
    EXPECT_TRUE(r.gate_run && r.gate.passed) << name;
    EXPECT_EQ(r.bytes, fs::file_size(dir / name)) << name;
    EXPECT_EQ(r.vertices, mesh.vertices.size());
    EXPECT_EQ(r.triangles, mesh.triangles.size());
    EXPECT_NEAR(r.volume_mm3, check::signed_volume_mm3(mesh), 1e-9 * r.volume_mm3);
    const std::string f = r.format;
    EXPECT_EQ(r.float32.applies, f == "stl" || f == "3mf" || f == "glb" || f == "gltf") << name;
    EXPECT_TRUE(r.float32.passed()) << name;
    if (r.float32.applies) {
      EXPECT_GT(r.float32.max_rounding_error_mm, 0.0) << name;  // the coordinates are not float-exact
      EXPECT_LT(r.float32.max_rounding_error_mm, 1e-4) << name;
    }
    const nlohmann::json j = to_json(r);
    EXPECT_EQ(j.at("format"), f);
    EXPECT_TRUE(j.at("gate").at("passed").get<bool>());
    EXPECT_TRUE(j.at("float32").at("passed").get<bool>());
    EXPECT_NE(format_report(r).find("gate      print passed"), std::string::npos) << format_report(r);
    if (f == "stl" || f == "ply" || f == "obj" || f == "off") {
      EXPECT_EQ(meshio::read_mesh(dir / name).triangles.size(), mesh.triangles.size()) << name;
    }
  }
}

TEST(ExportMesh, GateFailureThrowsAndLeavesNoFile) {
  const auto dir = test::scratch_dir();
  ExportReport r;
  try {
    export_mesh(open_box(), dir / "open.stl", {}, &r);
    FAIL() << "an open box passed the print gate";
  } catch (const GateFailed& e) {
    EXPECT_NE(std::string(e.what()).find("open.stl"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("closed"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(dir / "open.stl"));
  EXPECT_FALSE(r.written);
  EXPECT_FALSE(r.gate.passed);
  EXPECT_EQ(r.gate.violations.front().rule, "closed");
  // An existing file is left as it was.
  { std::ofstream(dir / "keep.3mf") << "old"; }
  EXPECT_THROW(export_mesh(open_box(), dir / "keep.3mf"), GateFailed);
  EXPECT_EQ(slurp(dir / "keep.3mf"), "old");
  // No temporary file either.
  for (const auto& e : fs::directory_iterator(dir)) EXPECT_EQ(e.path().filename(), "keep.3mf");
  // --gate none writes it and says so.
  ExportParams none;
  none.gate = GateProfile::none;
  const ExportReport w = export_mesh(open_box(), dir / "open.stl", none);
  EXPECT_TRUE(w.written);
  EXPECT_FALSE(w.gate_run);
  EXPECT_TRUE(fs::exists(dir / "open.stl"));
}

TEST(ExportMesh, FemGateIsStricterThanPrint) {
  const auto dir = test::scratch_dir();
  // A 100 x 1 x 1 mm bar: closed and clean, but its triangles have 0.57 degree angles.
  const TriangleMesh bar = test::box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(100, 1, 1));
  EXPECT_TRUE(export_mesh(bar, dir / "bar.stl").written);
  ExportParams fem;
  fem.gate = GateProfile::fem;
  ExportReport r;
  EXPECT_THROW(export_mesh(bar, dir / "bar_fem.stl", fem, &r), GateFailed);
  EXPECT_FALSE(fs::exists(dir / "bar_fem.stl"));
  EXPECT_EQ(r.gate.profile, check::Profile::kFem);
  EXPECT_FALSE(r.gate.passed);
}

TEST(Float32Check, SubFloatCubeCollapsesAndIsRefused) {
  const auto dir = test::scratch_dir();
  const TriangleMesh cube = sub_float_cube();
  // In double precision it is a valid print mesh ...
  const check::CheckReport cr = check::check_mesh(cube);
  ASSERT_TRUE(check::apply_gate(cr, check::GateParams::for_profile(check::Profile::kPrint)).passed);
  // ... that float32 destroys: the corners merge, every face collapses.
  const Float32Check f = float32_check(cube, "stl");
  EXPECT_TRUE(f.applies);
  EXPECT_FALSE(f.passed());
  EXPECT_EQ(f.merged_vertices, 7u);
  EXPECT_EQ(f.degenerate_faces_added, 12u);
  EXPECT_FALSE(float32_check(cube, "glb").passed());  // also in metres (spacing 1.2e-4 mm at 1 m)
  EXPECT_FALSE(float32_check(cube, "ply").applies);   // PLY keeps doubles
  // The same cube at the origin is fine in float32.
  EXPECT_TRUE(float32_check(test::cube(2e-5), "stl").passed());

  for (const char* name : {"c.stl", "c.3mf", "c.glb", "c.gltf"}) {
    ExportReport r;
    try {
      export_mesh(cube, dir / name, {}, &r);
      ADD_FAILURE() << name << " was written";
    } catch (const GateFailed& e) {
      EXPECT_NE(std::string(e.what()).find("float32"), std::string::npos) << e.what();
    }
    EXPECT_TRUE(r.gate.passed) << name;
    EXPECT_FALSE(r.float32.passed()) << name;
    EXPECT_FALSE(fs::exists(dir / name)) << name;
  }
  // Double-precision formats keep it.
  EXPECT_TRUE(export_mesh(cube, dir / "c.ply").written);
  EXPECT_EQ(meshio::read_mesh(dir / "c.ply").vertices, cube.vertices);
  // --gate none writes the STL and reports the damage.
  ExportParams none;
  none.gate = GateProfile::none;
  const ExportReport w = export_mesh(cube, dir / "c.stl", none);
  EXPECT_TRUE(w.written);
  EXPECT_FALSE(w.float32.passed());
  EXPECT_NE(format_report(w).find("BROKEN"), std::string::npos);
}

TEST(Float32Check, SmallButResolvableMeshFarFromTheOriginPasses) {
  // Edges of ~0.3 mm at 500 mm, where the float32 spacing is 6.1e-5 mm: nothing may merge, and the
  // rounding error is at most half a spacing.
  const TriangleMesh m = test::icosphere(1.0, 2, Eigen::Vector3d(500, 500, 500));
  const Float32Check f = float32_check(m, "stl");
  EXPECT_TRUE(f.passed());
  EXPECT_LE(f.max_rounding_error_mm, 3.06e-5);
}

TEST(ExportMesh, RecenterMovesTheBoxCentreToTheOriginAndReportsTheOffset) {
  const auto dir = test::scratch_dir();
  const TriangleMesh mesh = test::icosphere(10.0, 3, kScanner);
  const check::BoundingBox before = check::bounding_box(mesh);
  ExportParams p;
  p.recenter = true;
  p.ascii = true;
  const ExportReport r = export_mesh(mesh, dir / "c.ply", p);
  EXPECT_TRUE(r.recentred);
  EXPECT_NEAR((r.offset_mm + before.centre_mm()).norm(), 0.0, 1e-12);
  const TriangleMesh back = meshio::read_mesh(dir / "c.ply");
  EXPECT_NEAR(check::bounding_box(back).centre_mm().norm(), 0.0, 1e-9);
  EXPECT_NEAR((back.vertices[5] - (mesh.vertices[5] + r.offset_mm)).norm(), 0.0, 1e-12);
  EXPECT_NE(slurp(dir / "c.ply").find("recentred"), std::string::npos);
  // Without --recenter the scanner frame is kept exactly.
  export_mesh(mesh, dir / "s.ply");
  EXPECT_EQ(meshio::read_mesh(dir / "s.ply").vertices, mesh.vertices);
}

TEST(ExportMesh, VertexColoursGoToGltfPlyAndObj) {
  const auto dir = test::scratch_dir();
  const TriangleMesh mesh = test::icosphere(10.0, 2, kScanner);
  const curvature::CurvatureResult c = curvature::mean_curvature(mesh);
  ExportParams p;
  p.vertex_colors = curvature::colour_map(c.mean_curvature_per_mm, c.report.lo_per_mm, c.report.hi_per_mm,
                                          curvature::ColourMap::diverging);
  for (const char* name : {"c.glb", "c.ply", "c.obj"}) EXPECT_TRUE(export_mesh(mesh, dir / name, p).has_colors) << name;
  EXPECT_FALSE(export_mesh(mesh, dir / "c.stl", p).has_colors);
  // glTF: COLOR_0 with the linear colours.
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, (dir / "c.glb").string())) << err;
  const auto& prim = model.meshes.at(0).primitives.at(0);
  ASSERT_EQ(prim.attributes.count("COLOR_0"), 1u);
  EXPECT_EQ(model.accessors[prim.attributes.at("COLOR_0")].count, mesh.vertices.size());
  // PLY: uchar red/green/blue after the coordinates; the reader still reads the geometry.
  const std::string ply = slurp(dir / "c.ply");
  EXPECT_NE(ply.find("property uchar red\nproperty uchar green\nproperty uchar blue\n"), std::string::npos);
  EXPECT_EQ(meshio::read_mesh(dir / "c.ply").vertices, mesh.vertices);
  // OBJ: v x y z r g b with sRGB in [0, 1].
  std::istringstream obj(slurp(dir / "c.obj"));
  std::string line;
  std::size_t coloured = 0;
  while (std::getline(obj, line)) {
    if (line.rfind("v ", 0) != 0) continue;
    std::istringstream ls(line.substr(2));
    double x[6];
    int n = 0;
    while (n < 6 && ls >> x[n]) ++n;
    ASSERT_EQ(n, 6) << line;
    for (int k = 3; k < 6; ++k) EXPECT_TRUE(x[k] >= 0.0 && x[k] <= 1.0) << line;
    ++coloured;
  }
  EXPECT_EQ(coloured, mesh.vertices.size());
  EXPECT_EQ(meshio::read_mesh(dir / "c.obj").triangles.size(), mesh.triangles.size());
  // Wrong size or range: refused before anything is written.
  ExportParams bad;
  bad.vertex_colors.assign(3, {0.5f, 0.5f, 0.5f});
  EXPECT_THROW(export_mesh(mesh, dir / "bad.glb", bad), InvalidParameter);
  bad.vertex_colors.assign(mesh.vertices.size(), {0.5f, 1.5f, 0.5f});
  EXPECT_THROW(export_mesh(mesh, dir / "bad.glb", bad), InvalidParameter);
  EXPECT_FALSE(fs::exists(dir / "bad.glb"));
}

// ------------------------------------------------------------------ the `ctmesh export` command

TEST(ExportCli, ExitCodesAndNoFileLeftBehind) {
  const auto dir = test::scratch_dir();
  const std::string exe = q(test::ctmesh_exe());
  write_mesh(open_box(), dir / "open.stl");
  write_mesh(test::icosphere(10.0, 8, kScanner), dir / "ball.ply");
  write_mesh(sub_float_cube(), dir / "tiny.ply");
  std::string out;
  // Gate failure: exit 1, a one-line reason, no file.
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "open.stl") + " -o " + q(dir / "o.stl") + " --quiet", &out), 1) << out;
  EXPECT_NE(out.find("closed"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(dir / "o.stl"));
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "open.stl") + " -o " + q(dir / "o.3mf") + " --gate fem --quiet", &out), 1);
  EXPECT_FALSE(fs::exists(dir / "o.3mf"));
  // Float32 damage: exit 1, no file.
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "tiny.ply") + " -o " + q(dir / "t.stl") + " --quiet", &out), 1) << out;
  EXPECT_NE(out.find("float32"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(dir / "t.stl"));
  // --gate none writes.
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "open.stl") + " -o " + q(dir / "o.stl") + " --gate none --quiet", &out), 0) << out;
  EXPECT_TRUE(fs::exists(dir / "o.stl"));
  // Bad usage: exit 2, nothing written.
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "ball.ply") + " -o " + q(dir / "b.stl") + " --color quality", &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "ball.ply") + " -o " + q(dir / "b.xyz"), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "missing.ply") + " -o " + q(dir / "b.stl"), &out), 2) << out;
  EXPECT_FALSE(fs::exists(dir / "b.stl"));
  // Output folder missing: exit 3.
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "ball.ply") + " -o " + q(dir / "no" / "b.stl") + " --quiet", &out), 3) << out;
  // Success with colours and a JSON report.
  ASSERT_EQ(test::run_command(exe + " export " + q(dir / "ball.ply") + " -o " + q(dir / "b.glb") +
                                  " --color curvature --recenter --quiet --report " + q(dir / "r.json"),
                              &out),
            0)
      << out;
  const nlohmann::json j = nlohmann::json::parse(slurp(dir / "r.json"));
  EXPECT_TRUE(j["export"]["written"].get<bool>());
  EXPECT_TRUE(j["export"]["gate"]["passed"].get<bool>());
  EXPECT_TRUE(j["export"]["has_colors"].get<bool>());
  EXPECT_TRUE(j["export"]["recentred"].get<bool>());
  EXPECT_NEAR(j["export"]["offset_mm"][0].get<double>(), -kScanner.x(), 1e-6);
  EXPECT_NEAR(j["color"]["curvature"]["mean_per_mm"].get<double>(), 0.1, 0.002);  // sphere of radius 10
  EXPECT_EQ(j["export"]["bytes"].get<std::uintmax_t>(), fs::file_size(dir / "b.glb"));
  // The refusal report is emitted too.
  EXPECT_EQ(test::run_command(exe + " export " + q(dir / "open.stl") + " -o " + q(dir / "o2.stl") + " --json", &out), 1);
  EXPECT_NE(out.find("\"written\": false"), std::string::npos) << out;
}

// ------------------------------------------------------------------ clients (CLIENTS.md)

/// admesh -e figures of the "Original" column ("Facets with 1 disconnected edge : 0 0" etc.).
std::map<std::string, long> admesh_original(const fs::path& stl, std::string* text) {
  std::string out;
  test::run_command("admesh -e " + q(stl), &out);
  if (text) *text = out;
  std::map<std::string, long> fig;
  static const std::regex re(R"(^\s*([A-Za-z][A-Za-z0-9 ]*?)\s*:\s*(-?[0-9]+)\b)");
  std::istringstream in(out);
  std::string line;
  std::smatch m;
  while (std::getline(in, line))
    if (std::regex_search(line, m, re)) fig[m[1]] = std::stol(m[2]);
  return fig;
}

void expect_admesh_clean(const fs::path& stl, std::size_t triangles) {
  std::string text;
  auto fig = admesh_original(stl, &text);
  EXPECT_EQ(fig["Number of facets"], static_cast<long>(triangles)) << text;
  for (const char* key : {"Facets with 1 disconnected edge", "Facets with 2 disconnected edges",
                          "Facets with 3 disconnected edges", "Total disconnected facets", "Backwards edges",
                          "Facets reversed", "Degenerate facets"})
    EXPECT_EQ(fig.count(key) ? fig.at(key) : -1, 0) << stl.filename() << ": " << key << "\n" << text;
}

std::vector<std::map<std::string, std::string>> prusa_info(const fs::path& file, std::string* text) {
  std::string out;
  test::run_command("prusa-slicer --info " + q(file), &out);
  if (text) *text = out;
  std::vector<std::map<std::string, std::string>> objs;
  std::istringstream in(out);
  std::string line;
  static const std::regex kv(R"(^\s*([a-z_]+)\s*=\s*(.*?)\s*$)");
  std::smatch m;
  while (std::getline(in, line)) {
    if (line.size() > 2 && line.front() == '[' && line.back() == ']') objs.emplace_back();
    else if (!objs.empty() && std::regex_match(line, m, kv)) objs.back()[m[1]] = m[2];
  }
  return objs;
}

void expect_prusa_accepts(const fs::path& file3mf, double volume_mm3, std::size_t triangles) {
  std::string text;
  const auto objs = prusa_info(file3mf, &text);
  ASSERT_FALSE(objs.empty()) << text.substr(0, 2000);
  double vol = 0.0;
  std::size_t facets = 0;
  for (const auto& o : objs) {
    EXPECT_EQ(o.count("manifold") ? o.at("manifold") : "?", "yes") << text.substr(0, 2000);
    if (o.count("open_edges")) {
      EXPECT_EQ(o.at("open_edges"), "0");
    }
    vol += o.count("volume") ? std::stod(o.at("volume")) : 0.0;
    facets += o.count("number_of_facets") ? std::stoul(o.at("number_of_facets")) : 0;
  }
  EXPECT_EQ(facets, triangles);
  EXPECT_NEAR(vol, volume_mm3, 1e-3 * volume_mm3) << text.substr(0, 2000);
}

struct Case {
  std::string name;
  TriangleMesh mesh;
};

/// Marching cubes of a phantom at the mid value, in the LPS frame.
Case phantom_case(phantom::ShapeKind kind) {
  phantom::PhantomParams pp;
  pp.shape = kind;
  const auto ph = phantom::make_phantom(pp);
  mc::McParams p;
  p.threshold = 0.5 * (pp.bone_hu + pp.tissue_hu);
  p.keep_largest_component = true;
  return {phantom::to_string(kind), to_patient_frame(mc::marching_cubes(ph.volume, p).mesh, ph.volume.grid)};
}

/// The real volumes of ../shared/data with the SOURCES.md bone thresholds, largest component
/// (the print gate refuses the tiny fragments an unfiltered surface carries).
std::vector<Case> real_cases() {
  struct Src {
    const char* name;
    const char* rel;
    double threshold;
  };
  const Src srcs[] = {{"headsq", "vtk_headsq/headsq.nrrd", 1150.0},
                      {"totalseg", "totalseg_abdomen_dicom/dicom_uncompressed", 200.0},
                      {"lidc2", "lidc2_chest/lidc2.nrrd", 120.0}};
  std::vector<Case> out;
  for (const auto& s : srcs) {
    if (!test::has_shared_data(s.rel)) continue;
    const Volume vol = io::read_volume(test::shared_data_dir() / s.rel).volume;
    mc::McParams p;
    p.threshold = s.threshold;
    p.keep_largest_component = true;
    out.push_back({s.name, to_patient_frame(mc::marching_cubes(vol, p).mesh, vol.grid)});
  }
  return out;
}

// Marching-cubes surfaces are closed and oriented but carry a few slivers with radius ratio
// < 1e-3, which the print gate counts as degenerate (measured: 11 on the vertebra phantom), so
// they are exported with --gate none here; the float32 check must still pass, and the clients
// are the judges.
void export_and_check_with_clients(const Case& c, const fs::path& dir) {
  SCOPED_TRACE(c.name);
  ExportParams ep;
  ep.source_description = "test " + c.name;
  ep.gate = GateProfile::none;
  const ExportReport r = export_mesh(c.mesh, dir / (c.name + ".stl"), ep);
  EXPECT_TRUE(r.float32.passed()) << format_report(r);
  const check::CheckReport cr = check::check_mesh(c.mesh);
  EXPECT_TRUE(cr.closed() && cr.manifold() && cr.oriented() && cr.outward()) << c.name;
  std::printf("[ figures  ] %s: %zu triangles, print gate %s, float32 max rounding %.3g mm\n", c.name.c_str(),
              c.mesh.triangles.size(),
              check::apply_gate(cr, check::GateParams::for_profile(check::Profile::kPrint)).passed ? "passed" : "failed",
              r.float32.max_rounding_error_mm);
  expect_admesh_clean(dir / (c.name + ".stl"), c.mesh.triangles.size());
  ep.ascii = true;
  export_mesh(c.mesh, dir / (c.name + "_ascii.stl"), ep);
  expect_admesh_clean(dir / (c.name + "_ascii.stl"), c.mesh.triangles.size());
  // Binary and ASCII read back equal, and equal to the mesh up to float32.
  const TriangleMesh b = meshio::read_mesh(dir / (c.name + ".stl"));
  const TriangleMesh a = meshio::read_mesh(dir / (c.name + "_ascii.stl"));
  EXPECT_EQ(a.vertices, b.vertices);
  EXPECT_EQ(a.triangles, b.triangles);
  EXPECT_EQ(b.vertices.size(), c.mesh.vertices.size());  // no vertex merged by the float32 weld
  if (test::have_program("prusa-slicer")) {
    ep.ascii = false;
    export_mesh(c.mesh, dir / (c.name + ".3mf"), ep);
    expect_prusa_accepts(dir / (c.name + ".3mf"), r.volume_mm3, c.mesh.triangles.size());
  }
}

TEST(ExportClients, AdmeshAndPrusaAcceptExportedPhantoms) {
  CTMESH_REQUIRE_PROGRAM("admesh");
  const auto dir = test::scratch_dir();
  for (auto kind : {phantom::ShapeKind::sphere, phantom::ShapeKind::torus, phantom::ShapeKind::vertebra})
    export_and_check_with_clients(phantom_case(kind), dir);
}

TEST(ExportClients, AdmeshAndPrusaAcceptExportedRealVolumes) {
  CTMESH_REQUIRE_PROGRAM("admesh");
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  const auto dir = test::scratch_dir();
  for (const Case& c : real_cases()) export_and_check_with_clients(c, dir);
}

TEST(ExportClients, PrusaSlicerSlicesAnExported3mf) {
  CTMESH_REQUIRE_PROGRAM("prusa-slicer");
  const auto dir = test::scratch_dir();
  const Case c = phantom_case(phantom::ShapeKind::vertebra);
  ExportParams ep;
  ep.gate = GateProfile::none;  // MC slivers, see export_and_check_with_clients()
  ASSERT_TRUE(export_mesh(c.mesh, dir / "v.3mf", ep).written);
  std::string out;
  ASSERT_EQ(test::run_command("prusa-slicer --export-gcode --output " + q(dir / "v.gcode") + " " + q(dir / "v.3mf"), &out), 0)
      << out;
  const std::string g = slurp(dir / "v.gcode");
  std::size_t layers = 0;
  for (std::size_t pos = 0; (pos = g.find(";LAYER_CHANGE", pos)) != std::string::npos; ++pos) ++layers;
  const double height = check::bounding_box(c.mesh).extent_mm().z();
  EXPECT_GT(layers, static_cast<std::size_t>(0.8 * height / 0.3)) << "layers " << layers << " height " << height;
}

}  // namespace
}  // namespace ctmesh::exporters
