// `ctmesh check` end to end (exit codes, JSON report), and agreement of the gate with real
// tools on the same STL files (CLIENTS.md): admesh -e, prusa-slicer --info and tetgen -d.
#include "check/check_mesh.h"
#include "defects.h"
#include "meshio/read_mesh.h"
#include "support/shapes.h"
#include "support/test_paths.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>
#include <regex>
#include <sstream>

using namespace ctmesh;

namespace {

std::string q(const std::filesystem::path& p) { return "'" + p.string() + "'"; }

struct CliResult {
  int code = -1;
  nlohmann::json json;
  std::string output;
};

CliResult run_check(const std::filesystem::path& file, const std::string& extra = "") {
  CliResult r;
  const std::string out = (file.parent_path() / (file.stem().string() + ".json")).string();
  r.code = test::run_command(q(test::ctmesh_exe()) + " check --quiet --report " + q(out) + " " + extra + " " + q(file),
                             &r.output);
  std::ifstream in(out);
  if (in) r.json = nlohmann::json::parse(in, nullptr, false);
  return r;
}

// The same files read back by the project's reader and checked by the library: the JSON the
// CLI would print (its end-to-end path is covered by ExitCodesAndReport).
CliResult check_file(const std::filesystem::path& file, check::Profile profile = check::Profile::kPrint) {
  CliResult r;
  const check::CheckReport rep = check::check_mesh(meshio::read_mesh(file));
  const check::GateResult gate = check::apply_gate(rep, check::GateParams::for_profile(profile));
  r.code = gate.passed ? 0 : 1;
  r.json["report"] = check::to_json(rep);
  r.json["gate"] = check::to_json(gate);
  return r;
}

long count_after(const std::string& text, const std::string& label) {
  // admesh prints "<label> :  <original>  <final>"; take the Original column.
  const std::regex re(label + "\\s*[:=]\\s*(-?[0-9]+)");
  std::smatch m;
  if (!std::regex_search(text, m, re)) return -1;
  return std::stol(m[1]);
}

}  // namespace

TEST(CheckCli, ExitCodesAndReport) {
  if (!std::filesystem::exists(test::ctmesh_exe()))
    GTEST_SKIP() << "the ctmesh executable is not built: " << test::ctmesh_exe().string();
  const auto dir = test::scratch_dir();
  test::write_ascii_stl((dir / "sphere.stl").string(), test::icosphere(10, 6));
  CliResult ok = run_check(dir / "sphere.stl");
  EXPECT_EQ(ok.code, 0) << ok.output;
  ASSERT_TRUE(ok.json.is_object());
  EXPECT_TRUE(ok.json["gate"]["passed"].get<bool>());
  EXPECT_EQ(ok.json["report"]["components"][0]["genus"], 0);
  // Human-readable table on stdout by default.
  std::string table;
  EXPECT_EQ(test::run_command(q(test::ctmesh_exe()) + " check " + q(dir / "sphere.stl"), &table), 0);
  EXPECT_NE(table.find("gate (print): PASSED"), std::string::npos) << table;

  TriangleMesh holed = test::icosphere(10, 6);
  holed.triangles.pop_back();
  test::write_ascii_stl((dir / "hole.stl").string(), holed);
  CliResult bad = run_check(dir / "hole.stl");
  EXPECT_EQ(bad.code, 1) << bad.output;
  ASSERT_TRUE(bad.json.is_object());
  EXPECT_FALSE(bad.json["gate"]["passed"].get<bool>());
  EXPECT_EQ(bad.json["gate"]["violations"][0]["rule"], "closed");
  EXPECT_EQ(bad.json["gate"]["violations"][0]["where"].size(), 3u);
  EXPECT_NE(bad.output.find("closed"), std::string::npos);  // --quiet still names the failed rule on stderr
  EXPECT_EQ(run_check(dir / "hole.stl", "--ignore closed").code, 0);

  // fem profile: a coarse torus fails on shape thresholds, overrides make it pass.
  test::write_ascii_stl((dir / "torus.stl").string(), test::torus(10, 3, 48, 4));
  EXPECT_EQ(run_check(dir / "torus.stl").code, 0);
  EXPECT_EQ(run_check(dir / "torus.stl", "--profile fem").code, 1);
  EXPECT_EQ(run_check(dir / "torus.stl", "--profile fem --min-radius-ratio 0 --min-radius-ratio-p5 0 --min-angle 0").code, 0);

  // Unreadable input: exit 2 with one line naming the file.
  { std::ofstream(dir / "empty.stl"); }
  CliResult empty = run_check(dir / "empty.stl");
  EXPECT_EQ(empty.code, 2);
  EXPECT_NE(empty.output.find("empty.stl"), std::string::npos) << empty.output;
  EXPECT_EQ(run_check(dir / "missing.stl").code, 2);
  EXPECT_EQ(run_check(dir / "sphere.stl", "--profile cnc").code, 2);
  EXPECT_EQ(run_check(dir / "sphere.stl", "--min-angle 75").code, 2);
}

TEST(CheckCli, AgreesWithAdmesh) {
  CTMESH_REQUIRE_PROGRAM("admesh");
  const auto dir = test::scratch_dir();
  int compared = 0;
  for (const auto& dc : test::defect_corpus()) {
    if (test::not_representable_in_stl(dc)) continue;
    const auto file = dir / (dc.name + ".stl");
    test::write_ascii_stl(file.string(), dc.mesh);
    const CliResult r = check_file(file);
    std::string admesh;
    test::run_command("admesh -e " + q(file), &admesh);
    const long d1 = count_after(admesh, "Facets with 1 disconnected edge"),
               d2 = count_after(admesh, "Facets with 2 disconnected edges"),
               d3 = count_after(admesh, "Facets with 3 disconnected edges"),
               backwards = count_after(admesh, "Backwards edges");
    ASSERT_GE(d1, 0) << admesh;
    ASSERT_GE(backwards, 0) << admesh;
    const auto& rep = r.json["report"];
    // admesh pairs edges exactly: every edge matched ⇔ closed, no edge with 3+ faces, no duplicate face.
    const bool ours_watertight = rep["boundary_edges"]["count"] == 0 && rep["non_manifold_edges"]["count"] == 0 &&
                                 rep["duplicate_faces"]["count"] == 0;
    EXPECT_EQ(d1 + d2 + d3 == 0, ours_watertight) << dc.name << "\n" << admesh;
    EXPECT_EQ(backwards > 0, rep["inconsistent_edges"]["count"] > 0) << dc.name << "\n" << admesh;
    ++compared;
  }
  EXPECT_GE(compared, 12);
}

TEST(CheckCli, AgreesWithPrusaSlicer) {
  CTMESH_REQUIRE_PROGRAM("prusa-slicer");
  const auto dir = test::scratch_dir();
  for (const auto& dc : test::defect_corpus()) {
    if (test::not_representable_in_stl(dc)) continue;
    const auto file = dir / (dc.name + ".stl");
    test::write_ascii_stl(file.string(), dc.mesh);
    const CliResult r = check_file(file);
    std::string info;
    test::run_command("prusa-slicer --info " + q(file), &info);
    ASSERT_NE(info.find("manifold = "), std::string::npos) << info;
    const bool prusa_manifold = info.find("manifold = yes") != std::string::npos;
    const auto& rep = r.json["report"];
    // PrusaSlicer stitches cracks on load (the T-junction reads as manifold), so the
    // agreement is: our gate passes ⇒ manifold = yes; manifold = no ⇒ we report exactly
    // its open edges as boundary edges.
    if (r.code == 0) {
      EXPECT_TRUE(prusa_manifold) << dc.name << "\n" << info;
    }
    if (!prusa_manifold) {
      EXPECT_EQ(r.code, 1) << dc.name;
      EXPECT_EQ(count_after(info, "open_edges"), rep["boundary_edges"]["count"].get<long>()) << dc.name << "\n" << info;
    }
    if (rep["closed"].get<bool>() && rep["non_manifold_edges"]["count"] == 0) {
      EXPECT_TRUE(prusa_manifold) << dc.name << "\n" << info;
    }
  }
}

TEST(CheckCli, FemGatePassImpliesTetgenAccepts) {
  CTMESH_REQUIRE_PROGRAM("tetgen");
  const auto dir = test::scratch_dir();
  std::vector<test::DefectCase> cases = test::defect_corpus();
  cases.push_back({"fine_sphere", test::icosphere(10, 8), {}});
  int fem_passes = 0, intersecting = 0;
  for (const auto& dc : cases) {
    if (test::not_representable_in_stl(dc)) continue;
    const auto file = dir / (dc.name + ".stl");
    test::write_ascii_stl(file.string(), dc.mesh);
    const CliResult r = check_file(file, check::Profile::kFem);
    const auto& rep = r.json["report"];
    const bool closed = rep["closed"].get<bool>() && rep["manifold"].get<bool>();
    const bool ours_si = rep["self_intersections"]["intersecting_pairs"]["count"] > 0;
    if (r.code != 0 && !(closed && ours_si)) continue;
    std::string out;
    test::run_command("cd " + q(dir) + " && tetgen -d " + q(file), &out);
    const bool tetgen_clean = out.find("No faces are intersecting") != std::string::npos;
    if (r.code == 0) {
      ++fem_passes;
      EXPECT_TRUE(tetgen_clean) << dc.name << "\n" << out;
    } else {
      ++intersecting;
      EXPECT_FALSE(tetgen_clean) << dc.name << " intersects for us but not for tetgen\n" << out;
    }
  }
  EXPECT_GE(fem_passes, 3);
  EXPECT_GE(intersecting, 2);
}
