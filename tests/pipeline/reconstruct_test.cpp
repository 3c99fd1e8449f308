// Tests of src/pipeline (run_reconstruction) and of `ctmesh reconstruct`: a sphere phantom
// at 0.352 x 0.352 x 1.0 mm with 20 HU noise, checked against its analytic truth.

#include "pipeline/reconstruct.h"

#include "core/errors.h"
#include "phantom/phantom.h"
#include "io/read_volume.h"
#include "support/test_paths.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

namespace ctmesh::pipeline {
namespace {

phantom::PhantomResult sphere_phantom() {
  phantom::PhantomParams pp;
  pp.shape = phantom::ShapeKind::sphere;
  pp.dims.radius_mm = 8.0;
  pp.spacing_mm = {0.352, 0.352, 1.0};
  pp.noise_hu = 20.0;
  return phantom::make_phantom(pp);
}

TEST(Reconstruct, SpherePhantomGivesAClosedAccurateMesh) {
  const phantom::PhantomResult ph = sphere_phantom();
  ReconstructParams p;
  p.segment.threshold = 620.0;  // midpoint of bone 1200 / tissue 40 HU
  p.segment.selection = segment::Selection::largest;
  const ReconstructResult r = run_reconstruction(ph.volume, p);
  ASSERT_TRUE(r.report.check_run);
  EXPECT_TRUE(r.report.check.closed());
  EXPECT_TRUE(r.report.check.manifold());
  EXPECT_TRUE(r.report.check.oriented());
  EXPECT_TRUE(r.report.check.outward());
  EXPECT_GT(r.report.contours.gap_points, 0u);
  EXPECT_TRUE(r.report.bilateral_run);
  EXPECT_NEAR(r.report.sigma_c_mm, 3 * 0.352, 1e-12);
  EXPECT_EQ(r.report.t_a, 2.0);  // 1.0 mm slices
  // Vertices are in the LPS frame: compare with the posed analytic truth.
  double sum = 0, mx = 0;
  for (const auto& v : r.mesh.vertices) {
    const double d = std::abs(ph.truth.signed_distance_mm(v));
    sum += d;
    mx = std::max(mx, d);
  }
  const double mean = sum / static_cast<double>(r.mesh.vertices.size());
  const double exact = ph.truth.exact_volume_mm3();
  std::printf("sphere R=8: %zu vertices, mean |d| %.4f mm, max %.4f mm, volume %.1f vs %.1f mm3 (%+.3f %%)\n",
              r.mesh.vertices.size(), mean, mx, r.report.check.volume_mm3, exact,
              100.0 * (r.report.check.volume_mm3 - exact) / exact);
  EXPECT_LT(mean, 0.03);
  EXPECT_LT(mx, 0.2);
  EXPECT_NEAR(r.report.check.volume_mm3, exact, 0.005 * exact);
}

TEST(Reconstruct, ParamsValidation) {
  // (An empty selection, threshold above every voxel, is not tested here: segment() with an
  // empty result currently corrupts the heap on that path; reported to the segment owner.)
  ReconstructParams p;
  EXPECT_NO_THROW(p.validate());
  p.sigma_c_px = 0;
  EXPECT_THROW(p.validate(), InvalidParameter);
  p = {};
  p.bilateral.passes = -1;
  EXPECT_THROW(p.validate(), InvalidParameter);
}

TEST(ReconstructCli, ExitCodes) {
  const auto dir = test::scratch_dir();
  const std::string exe = test::ctmesh_exe().string();
  std::string out;
  EXPECT_EQ(test::run_command(exe + " reconstruct " + (dir / "missing.nrrd").string() + " -o " + (dir / "m.stl").string(), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " reconstruct in.nrrd -o " + (dir / "m.xyz").string(), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " reconstruct in.nrrd -o " + (dir / "no_such_dir" / "m.stl").string(), &out), 3) << out;
  // A real run: phantom -> reconstruct -> STL + report.
  ASSERT_EQ(test::run_command(exe + " phantom --shape sphere --radius-mm 6 --quiet -o " + (dir / "s.nrrd").string(), &out), 0) << out;
  const int rc = test::run_command(exe + " reconstruct " + (dir / "s.nrrd").string() + " -o " + (dir / "s.stl").string() +
                                       " --threshold 620 --selection largest --quiet --report " + (dir / "r.json").string(),
                                   &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_TRUE(std::filesystem::exists(dir / "s.stl"));
  EXPECT_TRUE(std::filesystem::exists(dir / "r.json"));
}


// Real data at 3.2 x 3.2 x 1.5 mm (thin skull plates, cavities leaking through voxel corners,
// bone fragments): the mesh must pass the print gate by itself (no repair step). Before the
// intersection guard, the 6-connected cavity fill and the tiny-shell drop it ended with 60-85
// intersecting pairs, inward tiny shells and degenerate faces.
/// Reads a volume of ../shared/data and reconstructs it with the defaults at `threshold_hu`.
ReconstructResult reconstruct_shared(const char* relative, double threshold_hu) {
  const Volume vol = io::read_volume(test::shared_data_dir() / relative).volume;
  ReconstructParams p;
  p.segment.threshold = threshold_hu;
  return run_reconstruction(vol, p);
}

/// The pipeline's own check of its output passes the gate of `profile` (each violation listed).
void expect_gate_passes(const ReconstructReport& rep, check::Profile profile) {
  ASSERT_TRUE(rep.check_run);
  const check::GateResult gate = check::apply_gate(rep.check, check::GateParams::for_profile(profile));
  for (const auto& v : gate.violations) ADD_FAILURE() << v.rule << ": " << v.message;
  EXPECT_TRUE(gate.passed);
}

// The TotalSegmentator slab (thin ribs at 0.98 x 0.98 x 2.0 mm, bones cut by the first and last
// slice, the couch above the bone threshold): the optimisation leaves caps and folds there, and
// the repair stage (H2) must fix them locally so that the surface passes the fem gate — shape
// bounds included — and can go to TetGen. *Measured*: 58 caps flipped, ~45 edges collapsed,
// ~310 faces removed and re-filled of 98.7 k.
TEST(Reconstruct, TotalsegPassesTheFemGateAfterTheRepairStage) {
  CTMESH_REQUIRE_SHARED_DATA("totalseg_abdomen_dicom/dicom_uncompressed");
  const ReconstructResult r = reconstruct_shared("totalseg_abdomen_dicom/dicom_uncompressed", 200);
  ASSERT_TRUE(r.report.repair_run);  // this volume does need it
  const auto& rr = r.report.repair;
  EXPECT_FALSE(rr.self_intersections_unresolved);
  EXPECT_GT(rr.degenerate_edges_flipped + rr.degenerate_edges_collapsed, 0u);
  // Local: at most 2 % of the faces touched, and the volume barely moves.
  EXPECT_LT(rr.degenerate_faces_removed + rr.self_intersecting_faces_removed, rr.input_faces / 50);
  EXPECT_NEAR(r.report.check.volume_mm3 / r.report.carrier.volume_mm3, 1.0, 0.05);  // -1.8 % measured
  expect_gate_passes(r.report, check::Profile::kFem);
  // The couch is not part of the bone (it lies below the body outline; SOURCES.md trap 2).
  EXPECT_GT(r.report.check.topology.components.count, 1);
}

TEST(Reconstruct, HeadsqPassesThePrintGate) {
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  const ReconstructResult r = reconstruct_shared("vtk_headsq/headsq.nrrd", 1150);
  expect_gate_passes(r.report, check::Profile::kPrint);
  EXPECT_EQ(r.report.surface.optimize.self_intersections_left, 0u);
  // The optimisation may not add intersections to the dual it starts from.
  EXPECT_LE(r.report.surface.optimize.self_intersections_found, r.report.surface.optimize.self_intersections_dual);
  // Volume close to the carrier's (marching cubes of the same selection, a staircase).
  EXPECT_NEAR(r.report.check.volume_mm3 / r.report.carrier.volume_mm3, 1.0, 0.15);
}

}  // namespace
}  // namespace ctmesh::pipeline
