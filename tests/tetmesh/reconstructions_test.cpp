// TetGen on real reconstructions: the analytic phantoms (sphere, torus, vertebra,
// cylinder) reconstructed by pipeline::run_reconstruction, and the real CT volumes of
// ../shared/data (skipped when absent; their reconstruction is checked here too: gate,
// repair stage, volume against the carrier). Each surface goes through the fem gate first, as
// `ctmesh tetra` does. A surface that passes must tetrahedralise without failure, without
// inverted tets, with the tets filling exactly the enclosed volume (1e-9 relative; the
// surface is preserved) and with the surface triangulation as the tet boundary. A surface
// that fails the gate must be refused by `ctmesh tetra` (exit 1, the findings, no output):
// the test prints which rule failed and why.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <limits>
#include <fstream>
#include <string>

#include "check/check_mesh.h"
#include "check/measures.h"
#include "check/topology.h"
#include "core/mesh.h"
#include "core/timer.h"
#include "exporters/export.h"
#include "io/read_volume.h"
#include "mc/marching_cubes.h"
#include "phantom/phantom.h"
#include "pipeline/reconstruct.h"
#include "pointcloud/knn.h"
#include "support/test_paths.h"
#include "tetmesh/second_order.h"
#include "tetmesh/tetrahedralize.h"

namespace ctmesh {
namespace {

std::string histogram_text(const std::vector<std::size_t>& h) {
  std::string s;
  for (std::size_t i = 0; i < h.size(); ++i) s += (i ? " " : "") + std::to_string(h[i]);
  return s;
}

// Gate, then TetGen with the defaults of `ctmesh tetra`; prints the quality figures.
// Every reconstruction here has to pass the fem gate (the real volumes do since the pipeline's
// repair stage); the refusal path of `ctmesh tetra` is tested in tetra_cli_test.cpp.
void tetrahedralize_reconstruction(const std::string& label, const TriangleMesh& surface, double seconds_reconstruct) {
  ASSERT_FALSE(surface.triangles.empty()) << label;
  const auto checked = check::check_mesh(surface, {});
  const auto gate = check::apply_gate(checked, check::GateParams::for_profile(check::Profile::kFem));
  for (const auto& v : gate.violations) ADD_FAILURE() << label << ": fem gate: " << v.rule << " (" << v.message << ")";
  ASSERT_TRUE(gate.passed) << label;
  tetmesh::TetResult r;
  ASSERT_NO_THROW(r = tetmesh::tetrahedralize(surface, {})) << label;
  const auto& q = r.report.quality;
  EXPECT_EQ(q.nonpositive_tets, 0u) << label;
  EXPECT_EQ(r.report.inverted_from_tetgen, 0u) << label;
  EXPECT_NEAR(r.report.volume_relative_difference, 0.0, 1e-9) << label;
  EXPECT_EQ(r.report.boundary_faces, surface.triangles.size()) << label;
  EXPECT_NEAR(q.volume_sum_mm3, checked.volume_mm3, 1e-9 * std::abs(checked.volume_mm3)) << label;
  TetMesh quadratic = r.mesh;
  Stopwatch clock;
  const auto so = tetmesh::make_second_order(quadratic, {});
  const double seconds_second_order = clock.seconds();
  EXPECT_GT(so.min_jacobian_ratio, 0.0) << label;
  std::printf(
      "%s: %zu triangles (reconstruct %.1f s) -> %zu nodes, %zu tets, %zu region(s) (TetGen %s %.2f s)\n"
      "  radius-edge min/mean/max %.3f / %.3f / %.3f, histogram from 0.6 by 0.1: %s\n"
      "  dihedral min/max %.2f / %.2f deg, histogram by 10 deg: %s\n"
      "  tet volume min/max %.3g / %.3g mm3, sum %.6f vs surface %.6f mm3 (rel %.1e)\n"
      "  C3D10: %zu mid nodes, %zu curved, %zu kept straight, min Jacobian ratio %.3f (%.2f s)\n",
      label.c_str(), surface.triangles.size(), seconds_reconstruct, q.nodes, q.tets, r.report.regions,
      r.report.switches.c_str(), r.report.seconds, q.radius_edge_min, q.radius_edge_mean, q.radius_edge_max,
      histogram_text(q.radius_edge_histogram).c_str(), q.dihedral_min_deg, q.dihedral_max_deg,
      histogram_text(q.dihedral_histogram).c_str(), q.volume_min_mm3, q.volume_max_mm3, q.volume_sum_mm3,
      r.report.surface_volume_mm3, r.report.volume_relative_difference, so.edges, so.curved, so.kept_straight,
      so.min_jacobian_ratio, seconds_second_order);
}

void phantom_case(phantom::ShapeKind kind, const phantom::ShapeDims& dims, double slice_mm, const std::string& label) {
  phantom::PhantomParams pp;
  pp.shape = kind;
  pp.dims = dims;
  pp.spacing_mm = {0.352, 0.352, slice_mm};
  pp.noise_hu = 20.0;
  const auto ph = phantom::make_phantom(pp);
  pipeline::ReconstructParams p;
  p.segment.threshold = 620.0;  // midpoint of bone 1200 / tissue 40 HU
  p.segment.selection = segment::Selection::largest;
  Stopwatch clock;
  const auto rec = pipeline::run_reconstruction(ph.volume, p);
  const double seconds = clock.seconds();
  EXPECT_EQ(rec.report.carrier_genus, ph.truth.genus()) << label;
  EXPECT_EQ(rec.report.genus, ph.truth.genus()) << label;
  tetrahedralize_reconstruction(label, rec.mesh, seconds);
}

TEST(TetgenOnPhantoms, Sphere) {
  phantom::ShapeDims d;
  d.radius_mm = 6.0;
  phantom_case(phantom::ShapeKind::sphere, d, 1.0, "sphere r 6 mm, 1.0 mm slices");
}

TEST(TetgenOnPhantoms, Torus) {
  phantom::ShapeDims d;
  d.major_radius_mm = 12.0;
  d.minor_radius_mm = 4.0;
  phantom_case(phantom::ShapeKind::torus, d, 1.0, "torus 12/4 mm, 1.0 mm slices");
}

TEST(TetgenOnPhantoms, Vertebra) {
  phantom_case(phantom::ShapeKind::vertebra, {}, 1.0, "vertebra, 1.0 mm slices");
}

TEST(TetgenOnPhantoms, VertebraHalfMillimetreSlices) {
  phantom_case(phantom::ShapeKind::vertebra, {}, 0.5, "vertebra, 0.5 mm slices");
}

TEST(TetgenOnPhantoms, Cylinder) {
  phantom::ShapeDims d;
  d.radius_mm = 5.0;
  d.half_length_mm = 20.0;
  phantom_case(phantom::ShapeKind::cylinder, d, 0.5, "cylinder r 5 mm x 40 mm, 0.5 mm slices");
}

/// The pipeline's own check of its output passes the gate of `profile` (each violation listed).
void expect_gate_passes(const pipeline::ReconstructReport& rep, check::Profile profile) {
  ASSERT_TRUE(rep.check_run);
  const check::GateResult gate = check::apply_gate(rep.check, check::GateParams::for_profile(profile));
  for (const auto& v : gate.violations) ADD_FAILURE() << v.rule << ": " << v.message;
  EXPECT_TRUE(gate.passed);
}

/// Sum of the components' genus; every component must have one (closed, manifold, oriented).
int total_genus(const TriangleMesh& mesh) {
  int without = 0;
  const int genus = check::genus_sum(check::topology(mesh), &without);
  EXPECT_EQ(without, 0);
  return genus;
}

/// The genus of the reconstruction against the carrier's (marching cubes of the same selected
/// mask): at most `max_lost` handles fewer, none more.
void expect_genus_of_carrier(const pipeline::ReconstructResult& r, int max_lost) {
  const int carrier = total_genus(mc::marching_cubes(r.mask).mesh);
  const int ours = total_genus(r.mesh);
  EXPECT_EQ(r.report.carrier_genus, carrier);  // what the report says
  EXPECT_EQ(r.report.genus, ours);
  EXPECT_LE(ours, carrier);
  EXPECT_GE(ours, carrier - max_lost) << "carrier genus " << carrier;
  std::printf("genus %d, carrier %d\n", ours, carrier);
}

/// Bones cut by the first or last slice are closed by the cap planes half a slice out, like
/// marching cubes: nothing of the surface lies beyond them.
void expect_within_the_slab(const pipeline::ReconstructResult& r) {
  const Grid& g = r.mask.grid;
  const TriangleMesh m = to_grid_frame(r.mesh, g);
  const auto& z = g.slice_z_mm;
  ASSERT_GE(z.size(), 2u);
  const double lo = z.front() - 0.5 * (z[1] - z[0]), hi = z.back() + 0.5 * (z.back() - z[z.size() - 2]);
  double zmin = std::numeric_limits<double>::infinity(), zmax = -zmin;
  for (const auto& v : m.vertices) {
    zmin = std::min(zmin, v.z());
    zmax = std::max(zmax, v.z());
  }
  EXPECT_GE(zmin, lo - 1e-6);
  EXPECT_LE(zmax, hi + 1e-6);
}

/// No vertex far from the data: a spike or a sheet the cover or the optimisation left off the
/// points. *Measured*: on LIDC2 before the vertex-seed bound of dual_mesh.cpp a vertex 6.1 mm
/// (4.3 pixels) from every cloud point, now 2.6 mm (1.85 pixels); headsq 1.64, TotalSegmentator
/// 1.62 pixels.
void expect_near_the_points(const pipeline::ReconstructResult& r, double max_pixels) {
  const Grid& g = r.mask.grid;
  const TriangleMesh m = to_grid_frame(r.mesh, g);
  const pointcloud::KdTree tree(r.points.points);
  double worst = 0;
  for (const auto& v : m.vertices) {
    const auto nb = tree.knn(v, 1);
    ASSERT_FALSE(nb.empty());
    worst = std::max(worst, std::sqrt(nb.front().distance_sq_mm2));
  }
  const double pixel = std::max(g.spacing_x_mm, g.spacing_y_mm);
  std::printf("farthest vertex from the points: %.2f mm (%.2f pixels)\n", worst, worst / pixel);
  EXPECT_LE(worst, max_pixels * pixel);
}

/// Reconstructs a volume of ../shared/data with the defaults of `ctmesh reconstruct` (body
/// selection) at `threshold`, lets `expect` check the pipeline's report, then tetrahedralises.
/// One reconstruction per volume for all of it (the slow part, above all under the sanitizers).
void real_case(const std::string& relative, double threshold, const std::string& label,
               const std::function<void(const pipeline::ReconstructResult&)>& expect = {}) {
  const auto path = test::shared_data_dir() / relative;
  const auto volume = io::read_volume(path).volume;
  pipeline::ReconstructParams p;
  p.segment.threshold = threshold;
  Stopwatch clock;
  const auto rec = pipeline::run_reconstruction(volume, p);
  const double seconds = clock.seconds();
  if (expect) expect(rec);
  tetrahedralize_reconstruction(label, rec.mesh, seconds);
}

TEST(TetgenOnRealVolumes, Headsq) {
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  real_case("vtk_headsq/headsq.nrrd", 1150.0, "headsq at 1150", [](const pipeline::ReconstructResult& r) {
    expect_gate_passes(r.report, check::Profile::kPrint);
    // What the untangling leaves (0–27 pairs over cover seeds 0–9, *measured*), the repair fixes.
    EXPECT_FALSE(r.report.repair.self_intersections_unresolved);
    EXPECT_TRUE(r.report.check.self_intersection_free());
    // The optimisation may not add intersections to the dual it starts from.
    EXPECT_LE(r.report.surface.optimize.self_intersections_found, r.report.surface.optimize.self_intersections_dual);
    // Volume close to the carrier's (marching cubes of the same selection, a staircase).
    EXPECT_NEAR(r.report.check.volume_mm3 / r.report.carrier.volume_mm3, 1.0, 0.15);
    // *Measured* over cover seeds 0–9 (CoverParams::seed; the visiting order changes the whole
    // cover): 100–103 handles of the carrier's 103, mean 101.6; the default seed gave 101. The
    // handles are lost in the repair (the optimised mesh has all 103): forced collapses on
    // handles thinner than three edges. Before the topology-keeping repair: 100 at one seed.
    // Since the guard keeps intersecting faces from being split and counts near
    // self-intersections (OptimizeParams::untangle_near): 101–103 over seeds 0–9, mean 102.0,
    // 103 at the default seed. Since the repair splits caps instead of collapsing them across a
    // handle, and refills what it removes round a handle as a tube: 103 at the default seed and
    // at every one of seeds 0–9 (one handle of slack for another compiler's rounding).
    expect_genus_of_carrier(r, 1);
    expect_within_the_slab(r);
    expect_near_the_points(r, 3.0);
  });
}

// The TotalSegmentator slab (thin ribs at 0.98 x 0.98 x 2.0 mm, bones cut by the first and last
// slice, the couch above the bone threshold): the optimisation leaves caps and folds there, and
// the repair stage (H2) must fix them locally so that the surface passes the fem gate — shape
// bounds included — and can go to TetGen. *Measured*: 54 caps flipped, 38 edges collapsed, 34
// vertices moved, 30 faces removed and re-filled of 98.6 k.
TEST(TetgenOnRealVolumes, TotalsegAbdomen) {
  CTMESH_REQUIRE_SHARED_DATA("totalseg_abdomen_dicom/dicom_uncompressed");
  real_case("totalseg_abdomen_dicom/dicom_uncompressed", 200.0, "totalseg abdomen at 200 HU",
            [](const pipeline::ReconstructResult& r) {
              ASSERT_TRUE(r.report.repair_run);  // this volume does need it
              const auto& rr = r.report.repair;
              EXPECT_FALSE(rr.self_intersections_unresolved);
              EXPECT_GT(rr.degenerate_edges_flipped + rr.degenerate_edges_collapsed, 0u);
              // Local: at most 2 % of the faces touched, and the volume barely moves.
              EXPECT_LT(rr.degenerate_faces_removed + rr.self_intersecting_faces_removed, rr.input_faces / 50);
              EXPECT_NEAR(r.report.check.volume_mm3 / r.report.carrier.volume_mm3, 1.0, 0.05);
              expect_gate_passes(r.report, check::Profile::kFem);
              // The couch is not part of the bone (it lies below the body outline; SOURCES.md trap 2).
              EXPECT_GT(r.report.check.topology.components.count, 1);
              expect_within_the_slab(r);
              expect_near_the_points(r, 3.0);
              // The cap split (where a flip would duplicate an edge and a collapse would pinch a
              // handle) is what keeps this slab's thin handles: *measured* 6 splits.
              EXPECT_GT(rr.degenerate_edges_split, 0u);
              // *Measured*: 228 of 228; 227 / 228 / 227 / 226 at cover seeds 0–3 (before the cap
              // splits and the tubes: 225, and 227 / 227 / 226 at seeds 1–3; before the near
              // pairs: 227, 223–227). One handle of slack for another compiler's rounding.
              expect_genus_of_carrier(r, 1);
            });
}

TEST(TetgenOnRealVolumes, Lidc2Chest) {
  CTMESH_REQUIRE_SHARED_DATA("lidc2_chest/lidc2.nrrd");
#if defined(CTMESH_SANITIZED)
  // 700 s alone under ASan+UBSan on the 2 cores here (*measured* 2026-12-20), two thirds of the
  // sanitizer suite's wall time: the Release pass runs it, and the same stages run under the
  // sanitizers on headsq and TotalSegmentator above.
  GTEST_SKIP() << "LIDC2 runs in the Release pass only: 700 s under the sanitizers";
#endif
  real_case("lidc2_chest/lidc2.nrrd", 120.0, "lidc2 chest at 120", [](const pipeline::ReconstructResult& r) {
    expect_near_the_points(r, 3.0);
    // *Measured*: 951 of 953 (948 before the branched refills and the rings that stop short of a
    // handle; 944 before the cap splits and the tubes; 927 before the dense walls and the near
    // pairs; 892 before the topology-keeping repair). The two still lost are tiny tunnels whose
    // own faces cross (the removal has a handle itself). Slack for another compiler's rounding.
    expect_genus_of_carrier(r, 4);
    // Branchings of thin bone are refilled as branched surfaces: *measured* 4 branches joined.
    EXPECT_GT(r.report.repair.branches_joined, 0u);
  });
}

}  // namespace
}  // namespace ctmesh
