// The pipeline's stage A2 (ReconstructParams::slice_interp, issue #25) end to end on a small
// sphere phantom at 4 mm slices: it resamples, hands the resampled grid to the pipeline and
// reports it; off (the default) it does nothing.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>

#include "compare/compare.h"
#include "phantom/phantom.h"
#include "pipeline/reconstruct.h"

namespace ctmesh {
namespace {

TEST(SliceInterpPipeline, SphereAtFourMillimetreSlices) {
  phantom::PhantomParams pp;
  pp.shape = phantom::ShapeKind::sphere;
  pp.dims.radius_mm = 8.0;
  pp.spacing_mm = {0.4, 0.4, 4.0};
  pp.seed = 5;
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  pipeline::ReconstructParams p;
  p.segment.threshold = 620.0;
  p.segment.selection = segment::Selection::largest;
  p.psf_mode = pipeline::ReconstructParams::PsfMode::off;
  EXPECT_FALSE(p.slice_interp);  // opt-in
  const pipeline::ReconstructResult off = pipeline::run_reconstruction(ph.volume, p);
  EXPECT_FALSE(off.report.slice_interp.resampled);
  EXPECT_EQ(off.mask.grid.nz, ph.volume.grid.nz);
  p.slice_interp = true;
  const pipeline::ReconstructResult on = pipeline::run_reconstruction(ph.volume, p);
  ASSERT_TRUE(on.report.slice_interp.resampled);
  EXPECT_EQ(on.report.slice_interp.input_slices, ph.volume.grid.nz);
  EXPECT_EQ(on.mask.grid.nz, on.report.slice_interp.output_slices);  // the pipeline ran on the resampled grid
  EXPECT_GT(on.report.slice_interp.output_slices, 3 * ph.volume.grid.nz);
  EXPECT_FALSE(on.report.image_fit.run);
  EXPECT_TRUE(pipeline::to_json(on.report)["slice_interp"]["resampled"].get<bool>());
  ASSERT_TRUE(on.report.check_run);
  EXPECT_TRUE(on.report.check.closed());
  EXPECT_EQ(on.report.genus, 0);
  const double exact = ph.truth.exact_volume_mm3();
  compare::CompareParams cp;
  cp.samples_per_mm2 = 5;
  const compare::TruthStats t_off = compare::distance_to_truth(off.mesh, ph.truth, cp);
  const compare::TruthStats t_on = compare::distance_to_truth(on.mesh, ph.truth, cp);
  const double x_off = compare::terrace_index(off.mesh, ph.volume.grid).index;
  const double x_on = compare::terrace_index(on.mesh, ph.volume.grid).index;
  std::printf("sphere R=8 at 4 mm: volume %+.2f %% -> %+.2f %%, mean |d| %.3f -> %.3f mm, terrace %.2f -> %.2f\n",
              100 * (off.report.check.volume_mm3 / exact - 1), 100 * (on.report.check.volume_mm3 / exact - 1),
              t_off.mean_mm, t_on.mean_mm, x_off, x_on);
  // Bounds from the measurement on this machine (see the printout) with margin; the stage's
  // accuracy problems are on thinner shapes (docs/thick_slices.md).
  EXPECT_NEAR(on.report.check.volume_mm3, exact, 0.03 * exact);
  EXPECT_LT(t_on.mean_mm, 0.2);
}

}  // namespace
}  // namespace ctmesh
