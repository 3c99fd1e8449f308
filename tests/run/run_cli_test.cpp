// `ctmesh run` end to end on a small phantom: every output is written and readable, the run
// report says ok; --batch goes on after a failed case, records each case's status and reason
// (JSON and CSV) and exits with the failed case's code.
#include "check/check_mesh.h"
#include "meshio/read_mesh.h"
#include "support/test_paths.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>
#include <sstream>

using namespace ctmesh;
namespace fs = std::filesystem;

namespace {

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in, nullptr, false);
}

// A sphere phantom (r 6 mm, 0.7 x 0.7 x 1.0 mm voxels): small enough for a test, real enough
// that every stage runs (segmentation, points, cover, gates, TetGen).
fs::path make_sphere(const fs::path& dir) {
  const fs::path vol = dir / "ball.nrrd";
  const int rc = test::run_command(q(test::ctmesh_exe()) + " phantom --quiet --shape sphere --radius-mm 6 --spacing 0.7,0.7,1.0 -o " +
                                   q(vol));
  EXPECT_EQ(rc, 0);
  return vol;
}

// Runs `command` and keeps what it printed on stderr alone (stdout to /dev/null); its exit code.
int stderr_of(const std::string& command, std::string* text) {
  return test::run_command("{ " + command + " 2>&1 >/dev/null; }", text);
}

#define REQUIRE_CTMESH()                                                                  \
  do {                                                                                    \
    if (!fs::exists(test::ctmesh_exe()))                                                  \
      GTEST_SKIP() << "the ctmesh executable is not built: " << test::ctmesh_exe().string(); \
  } while (0)

}  // namespace

TEST(RunCli, OneSeriesWritesEveryOutput) {
  REQUIRE_CTMESH();
  const fs::path dir = test::scratch_dir();
  const fs::path vol = make_sphere(dir);
  const fs::path out = dir / "out";
  std::string log;
  const int rc = test::run_command(q(test::ctmesh_exe()) + " run --quiet --threshold 620 --order 1 " + q(vol) + " --out " + q(out), &log);
  ASSERT_EQ(rc, 0) << log;
  for (const char* name : {"ball.stl", "ball.3mf", "ball.glb", "ball.inp", "ball.vtu", "ball_mc.stl", "compare.json",
                           "compare.md", "report.html"})
    EXPECT_TRUE(fs::exists(out / name)) << name;
  // The comparison with the marching-cubes reference of the same ball: sub-voxel agreement.
  const auto cmp = read_json(out / "compare.json");
  ASSERT_TRUE(cmp.is_object());
  ASSERT_EQ(cmp["meshes"].size(), 2u);  // the reference row, then ours
  const auto& ours = cmp["meshes"][1];
  EXPECT_EQ(ours["name"], "ctmesh");
  EXPECT_LT(ours["to_reference"]["mean_mm"].get<double>(), 0.1);
  EXPECT_LT(std::abs(ours["volume_change_vs_reference"].get<double>()), 0.02);
  std::ifstream html(out / "report.html");
  const std::string page((std::istreambuf_iterator<char>(html)), std::istreambuf_iterator<char>());
  EXPECT_NE(page.find("<canvas"), std::string::npos);
  EXPECT_NE(page.find("data:image/png;base64,"), std::string::npos);
  const auto j = read_json(out / "run.json");
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["status"], "ok");
  EXPECT_EQ(j["exit_code"], 0);
  EXPECT_TRUE(j["gate_print"]["passed"].get<bool>());
  // The STL the run wrote is the reconstruction: closed, and its volume is the ball's (4/3 pi 6^3 = 904.8 mm3).
  const TriangleMesh stl = meshio::read_mesh(out / "ball.stl");
  const auto rep = check::check_mesh(stl);
  EXPECT_TRUE(check::apply_gate(rep, check::GateParams::for_profile(check::Profile::kPrint)).passed);
  EXPECT_NEAR(rep.volume_mm3, 904.78, 0.02 * 904.78);
  // No temporary file is left in the output folder.
  for (const auto& e : fs::directory_iterator(out)) EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
}

TEST(RunCli, BatchGoesOnAfterAFailedCase) {
  REQUIRE_CTMESH();
  const fs::path dir = test::scratch_dir();
  const fs::path vol = make_sphere(dir);
  const fs::path bad = dir / "broken.nrrd";
  {
    std::ofstream f(bad);
    f << "NRRD0004\ntype: float\ndimension: 3\nsizes: 10 10\n\n";  // three dimensions announced, two sizes
  }
  const fs::path list = dir / "cases.txt";
  {
    std::ofstream f(list);
    f << "# two cases, the first one broken\n" << bad.string() << "\n\n" << vol.string() << "\n";
  }
  const fs::path out = dir / "batch";
  std::string log;
  const int rc = test::run_command(q(test::ctmesh_exe()) + " run --quiet --no-tetra --threshold 620 --batch " + q(list) +
                                   " --out " + q(out), &log);
  EXPECT_EQ(rc, 2) << log;  // the broken case is bad input
  const auto s = read_json(out / "batch_summary.json");
  ASSERT_TRUE(s.is_object()) << log;
  ASSERT_EQ(s["cases"].size(), 2u);
  EXPECT_EQ(s["failed"], 1);
  EXPECT_EQ(s["cases"][0]["status"], "bad_input");
  EXPECT_NE(s["cases"][0]["reason"].get<std::string>().find("broken.nrrd"), std::string::npos);
  EXPECT_EQ(s["cases"][1]["status"], "ok");
  EXPECT_TRUE(fs::exists(out / "ball" / "ball.stl"));
  EXPECT_FALSE(fs::exists(out / "broken" / "broken.stl"));
  std::ifstream csv(out / "batch_summary.csv");
  std::string header, row1, row2;
  std::getline(csv, header);
  std::getline(csv, row1);
  std::getline(csv, row2);
  EXPECT_EQ(header.rfind("case,input,status,exit_code", 0), 0u);
  EXPECT_NE(row1.find(",bad_input,2,"), std::string::npos) << row1;
  EXPECT_NE(row2.find(",ok,0,"), std::string::npos) << row2;
}

TEST(RunCli, RefusesInputAndBatchTogether) {
  REQUIRE_CTMESH();
  const fs::path dir = test::scratch_dir();
  std::string log;
  EXPECT_EQ(test::run_command(q(test::ctmesh_exe()) + " run x.nrrd --batch y.txt --out " + q(dir / "o"), &log), 2) << log;
  EXPECT_EQ(test::run_command(q(test::ctmesh_exe()) + " run --batch " + q(dir / "none.txt") + " --out " + q(dir / "o"), &log), 2)
      << log;
}

// Warnings a user needs are printed on stderr by reconstruct and run (not only written into the
// JSON report), one line each, and kept out of stderr by --quiet and --json. A ball of 3000 HU
// is metal to the pipeline (ReconstructParams::metal_hu, 2500 HU).
TEST(RunCli, WarningsArePrintedOnStderr) {
  REQUIRE_CTMESH();
  const fs::path dir = test::scratch_dir();
  const fs::path vol = dir / "metal.nrrd";
  ASSERT_EQ(test::run_command(q(test::ctmesh_exe()) +
                              " phantom --quiet --shape sphere --radius-mm 6 --spacing 0.7,0.7,1.0 --bone-hu 3000 -o " + q(vol)),
            0);
  const std::string exe = q(test::ctmesh_exe());
  std::string err;
  ASSERT_EQ(stderr_of(exe + " reconstruct --threshold 1500 " + q(vol) + " -o " + q(dir / "m.stl"), &err), 0)
      << err;
  EXPECT_NE(err.find("ctmesh reconstruct: warning: metal: "), std::string::npos) << err;
  ASSERT_EQ(stderr_of(exe + " run --no-tetra --threshold 1500 " + q(vol) + " --out " + q(dir / "run"), &err), 0)
      << err;
  EXPECT_NE(err.find("ctmesh run: warning: " + vol.string() + ": metal: "), std::string::npos) << err;
  // --quiet: nothing on stderr; --json: the warnings are in the report, not on stderr.
  ASSERT_EQ(stderr_of(exe + " reconstruct --quiet --threshold 1500 " + q(vol) + " -o " + q(dir / "m.stl"), &err), 0);
  EXPECT_EQ(err.find("warning"), std::string::npos) << err;
  std::string out;
  ASSERT_EQ(test::run_command(exe + " reconstruct --json --threshold 1500 " + q(vol) + " -o " + q(dir / "m.stl") + " 2>/dev/null", &out), 0);
  const auto j = nlohmann::json::parse(out, nullptr, false);
  ASSERT_TRUE(j.is_object()) << out;
  ASSERT_EQ(j["reconstruct"]["warnings"].size(), 1u) << j["reconstruct"]["warnings"].dump();
  EXPECT_EQ(j["reconstruct"]["warnings"][0].get<std::string>().rfind("metal: ", 0), 0u);
  EXPECT_GT(j["reconstruct"]["metal_voxels"].get<std::size_t>(), 1000u);  // the ball: 4/3 pi 6^3 / 0.49 mm3 ~ 1800 voxels
  ASSERT_EQ(stderr_of(exe + " reconstruct --json --threshold 1500 " + q(vol) + " -o " + q(dir / "m.stl"), &err), 0);
  EXPECT_EQ(err.find("warning"), std::string::npos) << err;
}

// A threshold above the volume's maximum is refused before any work with its range named
// (exit 2, one line, no output); one at or below the minimum is a warning (everything is bone).
TEST(RunCli, AThresholdOutsideTheRangeSaysSo) {
  REQUIRE_CTMESH();
  const fs::path dir = test::scratch_dir();
  const fs::path vol = make_sphere(dir);
  const std::string exe = q(test::ctmesh_exe());
  std::string err;
  EXPECT_EQ(stderr_of(exe + " reconstruct --threshold 5000 " + q(vol) + " -o " + q(dir / "a.stl"), &err), 2);
  EXPECT_NE(err.find("at or above the volume's maximum"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  EXPECT_FALSE(fs::exists(dir / "a.stl"));
  EXPECT_EQ(stderr_of(exe + " reconstruct --threshold -3000 " + q(vol) + " -o " + q(dir / "b.stl"), &err), 0);
  EXPECT_NE(err.find("warning: the threshold -3000 HU is at or below the volume's minimum"), std::string::npos) << err;
}
