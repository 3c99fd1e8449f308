// Tests of src/interp: when it resamples, the output grid, exactness on a plane at uneven
// steps, and a sphere phantom at 4 mm slices (the resampled iso-surface near the truth, no
// terraces).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <iostream>

#include "compare/compare.h"
#include "core/errors.h"
#include "interp/resample_slices.h"
#include "mc/marching_cubes.h"
#include "phantom/phantom.h"

namespace ctmesh {
namespace {

using Vec = Eigen::Vector3d;

TEST(ResampleSlices, ParamsAndWhen) {
  interp::ResampleParams p;
  EXPECT_DOUBLE_EQ(p.min_step_px, 4.0);
  EXPECT_DOUBLE_EQ(p.max_step_px, 2.5);
  EXPECT_DOUBLE_EQ(p.ramp_steps, 3.0);
  EXPECT_NO_THROW(p.validate());
  interp::ResampleParams bad;
  bad.min_step_px = 1.0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.max_step_px = 0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.threshold = std::nan("");
  EXPECT_THROW(bad.validate(), InvalidParameter);
  EXPECT_TRUE(interp::needs_resampling(Grid::uniform(8, 8, 8, 0.35, 0.35, 3.0), p));
  EXPECT_FALSE(interp::needs_resampling(Grid::uniform(8, 8, 8, 0.35, 0.35, 1.0), p));
  EXPECT_FALSE(interp::needs_resampling(Grid::uniform(8, 8, 8, 1.41, 1.41, 2.5), p));
  EXPECT_FALSE(interp::needs_resampling(Grid::uniform(8, 8, 1, 0.35, 0.35, 5.0), p));
  // Not resampled: the same volume back.
  Volume v;
  v.grid = Grid::uniform(4, 4, 3, 1, 1, 1);
  v.values.assign(v.grid.voxel_count(), 7.0f);
  const interp::ResampleResult r = interp::resample_slices(v, p);
  EXPECT_FALSE(r.report.resampled);
  EXPECT_EQ(r.volume.values, v.values);
  EXPECT_FALSE(interp::to_json(r.report)["resampled"].get<bool>());
}

TEST(ResampleSlices, ExactOnATiltedPlaneWithUnevenSteps) {
  // Grey values linear in space: bone where n·x >= d. The in-plane distance to the contour is
  // linear in z, which the cubic Hermite reproduces; the output's iso-surface is the plane.
  const Vec n = Vec(1.0, 0.5, 0.6).normalized();
  const double d = 10.0, T = 500.0, slope = 100.0;
  Volume v;
  v.grid = Grid::uniform(48, 48, 6, 0.5, 0.5, 1.0);
  v.grid.slice_z_mm = {0, 3, 8, 12, 16, 21};
  v.grid.origin_lps_mm = Vec(-2, -3, -6);
  v.values.resize(v.grid.voxel_count());
  for (int k = 0; k < v.grid.nz; ++k)
    for (int j = 0; j < v.grid.ny; ++j)
      for (int i = 0; i < v.grid.nx; ++i)
        v.values[v.grid.index(i, j, k)] =
            static_cast<float>(T + slope * (n.dot(v.grid.to_lps(v.grid.grid_mm(i, j, k))) - d));
  interp::ResampleParams p;
  p.threshold = T;
  p.partial_volume_heights = false;  // a linear field has no bone and tissue plateaus to model
  const interp::ResampleResult r = interp::resample_slices(v, p);
  ASSERT_TRUE(r.report.resampled);
  // Gaps 3, 5, 4, 4, 5 mm at 0.5 mm pixels, at most 1.25 mm: 3 + 4 + 4 + 4 + 4 steps.
  EXPECT_EQ(r.volume.grid.nz, 20);
  EXPECT_NEAR(r.report.output_max_step_mm, 1.25, 1e-12);
  EXPECT_NEAR(r.volume.grid.slice_z_mm[3], 3.0, 1e-12);
  EXPECT_NEAR(r.volume.grid.slice_z_mm[19], 21.0, 1e-12);
  EXPECT_NO_THROW(r.volume.validate());
  const Grid& g = r.volume.grid;
  int crossings = 0;
  double worst = 0.0;
  for (int k = 0; k < g.nz; ++k)
    for (int j = 4; j < g.ny - 4; j += 5)
      for (int i = 0; i + 1 < g.nx; ++i) {
        const double a = r.volume.at(i, j, k) - T, b = r.volume.at(i + 1, j, k) - T;
        if ((a < 0) == (b < 0)) continue;
        const double x = (i + a / (a - b)) * g.spacing_x_mm;
        const Vec q = g.to_lps(Vec(x, j * g.spacing_y_mm, g.slice_z_mm[k]));
        worst = std::max(worst, std::abs(n.dot(q) - d));
        ++crossings;
      }
  EXPECT_GT(crossings, 100);
  EXPECT_LT(worst, 0.02);
}

TEST(ResampleSlices, SphereAtFourMillimetreSlices) {
  phantom::PhantomParams pp;
  pp.shape = phantom::ShapeKind::sphere;
  pp.spacing_mm = {0.4, 0.4, 4.0};
  pp.noise_hu = 0.0;
  pp.seed = 3;
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  const double T = 0.5 * (pp.bone_hu + pp.tissue_hu);
  interp::ResampleParams p;
  p.threshold = T;
  const interp::ResampleResult r = interp::resample_slices(ph.volume, p);
  ASSERT_TRUE(r.report.resampled);
  EXPECT_EQ(r.volume.grid.nz, (ph.volume.grid.nz - 1) * 4 + 1);
  mc::McParams mp;
  mp.threshold = T;
  // MC works in the grid frame; the truth and the terrace index in LPS.
  TriangleMesh before = mc::marching_cubes(ph.volume, mp).mesh;
  TriangleMesh after = mc::marching_cubes(r.volume, mp).mesh;
  for (auto& x : before.vertices) x = ph.volume.grid.to_lps(x);
  for (auto& x : after.vertices) x = r.volume.grid.to_lps(x);
  compare::CompareParams cp;
  cp.samples_per_mm2 = 5;
  const compare::TruthStats tb = compare::distance_to_truth(before, ph.truth, cp);
  const compare::TruthStats ta = compare::distance_to_truth(after, ph.truth, cp);
  const compare::TerraceStats xb = compare::terrace_index(before, ph.volume.grid);
  const compare::TerraceStats xa = compare::terrace_index(after, ph.volume.grid);
  RecordProperty("mean_mm_before", std::to_string(tb.mean_mm));
  RecordProperty("mean_mm_after", std::to_string(ta.mean_mm));
  RecordProperty("terrace_before", std::to_string(xb.index));
  RecordProperty("terrace_after", std::to_string(xa.index));
  std::cout << "sphere 4 mm: mean |d| " << tb.mean_mm << " -> " << ta.mean_mm << " mm, max " << tb.max_mm << " -> "
            << ta.max_mm << " mm, terrace index " << xb.index << " -> " << xa.index << "\n";
  // Measured: mean |d| 0.130 -> 0.073 mm, max 0.31 -> 0.40 mm (near the poles), terrace index
  // 0.98 -> 0.75; shape-based alone (partial_volume_heights = false) 0.186 mm, max 0.86 mm: a
  // 4 mm slab's contour at the threshold is not the section at its centre (docs/thick_slices.md).
  EXPECT_LT(ta.mean_mm, tb.mean_mm);
  EXPECT_LT(ta.mean_mm, 0.1);
  EXPECT_GT(r.report.partial_volume_columns, 0u);
  interp::ResampleParams shape_only = p;
  shape_only.partial_volume_heights = false;
  TriangleMesh shape_mesh = mc::marching_cubes(interp::resample_slices(ph.volume, shape_only).volume, mp).mesh;
  for (auto& x : shape_mesh.vertices) x = r.volume.grid.to_lps(x);
  EXPECT_GT(compare::distance_to_truth(shape_mesh, ph.truth, cp).mean_mm, 1.5 * ta.mean_mm);
  EXPECT_LT(xa.index, 1.15);
  EXPECT_GT(r.report.contour_pixels, 1000u);
  // The contrast c: the phantom's 1160 HU edge seen by central differences over two pixels
  // (0.8 mm; measured 659 HU/mm).
  EXPECT_GT(r.report.contrast_hu_per_mm, 300.0);
  EXPECT_LT(r.report.contrast_hu_per_mm, 3000.0);
}

}  // namespace
}  // namespace ctmesh
