// `ctmesh tetra` end to end: exit codes, refusal of bad surfaces with the gate's findings
// and no output file, and the written VTU / MSH read back by meshio and `gmsh -check`.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "exporters/export.h"
#include "support/shapes.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

std::string tetra(const std::string& args, int* rc) {
  std::string out;
  *rc = test::run_command(test::ctmesh_exe().string() + " tetra " + args, &out);
  return out;
}

// Every bad surface: exit `code`, the message names `expect`, and none of the outputs exists.
void expect_refused(const std::filesystem::path& surface, int code, const std::string& expect) {
  const auto dir = surface.parent_path();
  int rc = 0;
  const std::string out = tetra(surface.string() + " -o " + (dir / "t.inp").string() + " -o " + (dir / "t.vtu").string() +
                                    " -o " + (dir / "t.msh").string() + " --report " + (dir / "r.json").string(),
                                &rc);
  EXPECT_EQ(rc, code) << out;
  EXPECT_NE(out.find(expect), std::string::npos) << out;
  for (const char* f : {"t.inp", "t.vtu", "t.msh"}) EXPECT_FALSE(std::filesystem::exists(dir / f)) << f << "\n" << out;
  // No temporary left behind either.
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(name == surface.filename().string() || name == "r.json") << "stray file " << name;
  }
}

TEST(TetraCli, OpenSurfaceIsRefusedWithTheGateFindings) {
  const auto dir = test::scratch_dir();
  TriangleMesh open = test::cube(10.0);
  open.triangles.pop_back();  // one missing triangle: 3 border edges
  exporters::write_mesh(open, dir / "open.off", {});
  expect_refused(dir / "open.off", 1, "closed");
  // The report names the failed rule too.
  std::ifstream in(dir / "r.json");
  ASSERT_TRUE(in) << "no report written";
  const auto j = nlohmann::json::parse(in);
  ASSERT_TRUE(j.contains("gate")) << j.dump();
  EXPECT_FALSE(j["gate"]["passed"].get<bool>()) << j.dump();
}

TEST(TetraCli, SelfIntersectingSurfaceIsRefusedWithTheGateFindings) {
  const auto dir = test::scratch_dir();
  // Two closed boxes that overlap: their surfaces cross each other.
  const TriangleMesh two = test::concat(test::box({0, 0, 0}, {5, 5, 5}), test::box({2, 2, 2}, {7, 7, 7}));
  exporters::write_mesh(two, dir / "crossing.off", {});
  expect_refused(dir / "crossing.off", 1, "self_intersections");
}

TEST(TetraCli, EmptyAndUnreadableFilesAreRefused) {
  const auto dir = test::scratch_dir();
  std::ofstream(dir / "empty.stl").close();
  expect_refused(dir / "empty.stl", 2, "empty.stl");
  const auto dir2 = dir / "garbage";
  std::filesystem::create_directories(dir2);
  std::ofstream(dir2 / "garbage.off") << "OFF\n3 1 0\n0 0 0\n1 0 0\n";  // truncated
  expect_refused(dir2 / "garbage.off", 2, "garbage.off");
  int rc = 0;
  const std::string out = tetra((dir2 / "missing.stl").string() + " -o " + (dir2 / "m.inp").string(), &rc);
  EXPECT_EQ(rc, 2) << out;
  EXPECT_FALSE(std::filesystem::exists(dir2 / "m.inp"));
}

TEST(TetraCli, UsageErrors) {
  const auto dir = test::scratch_dir();
  exporters::write_mesh(test::cube(10.0), dir / "cube.off", {});
  int rc = 0;
  std::string out = tetra((dir / "cube.off").string() + " -o " + (dir / "x.stl").string(), &rc);
  EXPECT_EQ(rc, 2) << out;
  out = tetra((dir / "cube.off").string() + " -o " + (dir / "x.inp").string() + " --order 3", &rc);
  EXPECT_EQ(rc, 2) << out;
  out = tetra((dir / "cube.off").string() + " -o " + (dir / "no_such_dir" / "x.inp").string(), &rc);
  EXPECT_EQ(rc, 3) << out;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.inp"));
}

TEST(TetraCli, WritesInpVtuMshThatMeshioAndGmshRead) {
  const auto dir = test::scratch_dir();
  exporters::write_mesh(test::icosphere(10.0, 8), dir / "ball.off", {});
  int rc = 0;
  const std::string out = tetra((dir / "ball.off").string() + " --order 2 --quiet --report " + (dir / "r.json").string() +
                                    " -o " + (dir / "b.inp").string() + " -o " + (dir / "b.vtu").string() + " -o " +
                                    (dir / "b.msh").string(),
                                &rc);
  ASSERT_EQ(rc, 0) << out;
  std::ifstream in(dir / "r.json");
  const auto j = nlohmann::json::parse(in);
  const auto tets = j["tetgen"]["quality"]["tets"].get<std::size_t>();
  EXPECT_EQ(j["tetgen"]["quality"]["nonpositive_tets"].get<std::size_t>(), 0u);
  EXPECT_LT(std::abs(j["tetgen"]["volume_relative_difference"].get<double>()), 1e-9);
  EXPECT_GT(j["second_order"]["min_jacobian_ratio"].get<double>(), 0.0);
  for (const char* f : {"b.inp", "b.vtu", "b.msh"}) EXPECT_TRUE(std::filesystem::exists(dir / f)) << f;
  if (test::run_command("/usr/bin/python3 -c 'import meshio'") == 0) {
    std::string py;
    const int prc = test::run_command(
        "/usr/bin/python3 -c \"import meshio,sys; m=meshio.read(sys.argv[1]); "
        "print(m.cells[0].type, sum(len(c.data) for c in m.cells))\" " + (dir / "b.vtu").string(), &py);
    EXPECT_EQ(prc, 0) << py;
    EXPECT_NE(py.find("tetra10 " + std::to_string(tets)), std::string::npos) << py;
  } else {
    std::printf("python3-meshio not installed: VTU read-back skipped\n");
  }
  if (test::have_program("gmsh")) {
    std::string g;
    const int grc = test::run_command("gmsh -check " + (dir / "b.msh").string(), &g);
    EXPECT_EQ(grc, 0) << g;
    EXPECT_EQ(g.find("Error"), std::string::npos) << g;
    EXPECT_NE(g.find(std::to_string(tets)), std::string::npos) << g;
  } else {
    std::printf("gmsh not installed: MSH check skipped\n");
  }
}

}  // namespace
}  // namespace ctmesh
