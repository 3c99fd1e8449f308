// Tests of src/segment: components, cavity filling, exact EDT, selection, body mask,
// Chan–Vese (scaling identity, noisy disc), and the real CT volumes when present.

#include "support/params_check.h"
#include "core/errors.h"
#include "io/read_volume.h"
#include "phantom/phantom.h"
#include "mc/marching_cubes.h"
#include "segment/chan_vese.h"
#include "segment/components.h"
#include "segment/distance.h"
#include "segment/segment.h"
#include "support/test_paths.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <random>

using namespace ctmesh;
using namespace ctmesh::segment;

namespace {

SegmentResult run_segment(const Volume& v, const SegmentParams& p) { return ctmesh::segment::segment(v, p); }

Volume make_volume(int nx, int ny, int nz, double sx, double sy, double sz, float fill) {
  Volume v;
  v.grid = Grid::uniform(nx, ny, nz, sx, sy, sz);
  v.values.assign(v.grid.voxel_count(), fill);
  v.unit = ValueUnit::hounsfield;
  return v;
}

/// Sets every voxel whose grid-frame centre is within r_mm of c_mm to `value`.
void paint_ball(Volume& v, const Eigen::Vector3d& c_mm, double r_mm, float value) {
  for (int k = 0; k < v.grid.nz; ++k)
    for (int j = 0; j < v.grid.ny; ++j)
      for (int i = 0; i < v.grid.nx; ++i)
        if ((v.grid.grid_mm(i, j, k) - c_mm).norm() <= r_mm) v.values[v.grid.index(i, j, k)] = value;
}

void paint_box(Volume& v, int i0, int i1, int j0, int j1, int k0, int k1, float value) {
  for (int k = k0; k <= k1; ++k)
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) v.values[v.grid.index(i, j, k)] = value;
}

std::size_t count(const Mask& m) { return static_cast<std::size_t>(std::count(m.labels.begin(), m.labels.end(), 1)); }

double dice(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
  std::size_t inter = 0, na = 0, nb = 0;
  for (std::size_t v = 0; v < a.size(); ++v) {
    na += a[v] != 0;
    nb += b[v] != 0;
    inter += (a[v] != 0) && (b[v] != 0);
  }
  return na + nb == 0 ? 1.0 : 2.0 * static_cast<double>(inter) / static_cast<double>(na + nb);
}

}  // namespace

// ---------------------------------------------------------------- components

TEST(Components, BoxSearchGivesTheWholeGridResult) {
  // Components and cavities are searched in the foreground's bounding box. Two extra voxels in
  // opposite corners make that box the whole grid: the blob's labels are then one higher (the
  // corner at index 0 is component 1) and its cavities the same.
  std::mt19937 rng(3);
  Mask m;
  m.grid = Grid::uniform(24, 20, 14, 0.5, 0.5, 1.0);
  m.labels.assign(m.grid.voxel_count(), 0);
  std::bernoulli_distribution on(0.55);
  for (int k = 3; k <= 9; ++k)
    for (int j = 4; j <= 13; ++j)
      for (int i = 5; i <= 17; ++i) m.labels[m.grid.index(i, j, k)] = on(rng) ? 1 : 0;
  for (int k = 5; k <= 7; ++k)  // a closed shell with a cavity inside
    for (int j = 15; j <= 18; ++j)
      for (int i = 18; i <= 22; ++i) m.labels[m.grid.index(i, j, k)] = (k == 6 && j >= 16 && j <= 17 && i >= 19 && i <= 21) ? 0 : 1;
  Mask whole = m;
  whole.labels[0] = 1;
  whole.labels.back() = 1;
  const Components a = label_components(m), b = label_components(whole);
  ASSERT_GT(a.count(), 3u);
  ASSERT_EQ(b.count(), a.count() + 2);
  EXPECT_TRUE(a.box == foreground_box(m, 0));  // stored in the box only
  EXPECT_EQ(a.labels.size(), a.box.voxel_count());
  EXPECT_TRUE(b.box == VoxelBox::whole(m.grid));
  for (int k = 0; k < m.grid.nz; ++k)
    for (int j = 0; j < m.grid.ny; ++j)
      for (int i = 0; i < m.grid.nx; ++i) {
        const std::size_t v = m.grid.index(i, j, k);
        if (v == 0 || v + 1 == m.labels.size()) continue;
        ASSERT_EQ(b.at(i, j, k), a.at(i, j, k) ? a.at(i, j, k) + 1 : 0) << v;
      }
  for (std::size_t c = 0; c < a.count(); ++c) EXPECT_EQ(b.sizes[c + 1], a.sizes[c]);
  const std::size_t filled_a = fill_cavities(m), filled_b = fill_cavities(whole);
  EXPECT_GE(filled_a, 6u);  // the shell's cavity at least
  EXPECT_EQ(filled_a, filled_b);
  for (std::size_t v = 1; v + 1 < m.labels.size(); ++v) ASSERT_EQ(m.labels[v], whole.labels[v]) << v;
}

TEST(Components, CountsSixVersusTwentySix) {
  Mask m;
  m.grid = Grid::uniform(5, 5, 5, 1, 1, 1);
  m.labels.assign(m.grid.voxel_count(), 0);
  m.labels[m.grid.index(1, 1, 1)] = 1;
  m.labels[m.grid.index(2, 2, 2)] = 1;  // corner neighbour of (1,1,1)
  m.labels[m.grid.index(3, 2, 2)] = 1;  // face neighbour of (2,2,2)
  m.labels[m.grid.index(0, 4, 4)] = 1;  // isolated
  const Components c6 = label_components(m, Connectivity::six);
  ASSERT_EQ(c6.count(), 3u);
  EXPECT_EQ(c6.sizes[0], 1u);
  EXPECT_EQ(c6.sizes[1], 2u);
  EXPECT_EQ(c6.at(2, 2, 2), c6.at(3, 2, 2));
  EXPECT_NE(c6.at(1, 1, 1), c6.at(2, 2, 2));
  const Components c26 = label_components(m, Connectivity::twenty_six);
  EXPECT_EQ(c26.count(), 2u);
  const Components bg = label_components(m, Connectivity::six, true);
  ASSERT_EQ(bg.count(), 1u);
  EXPECT_EQ(bg.sizes[0], m.grid.voxel_count() - 4);
}

TEST(Components, LargeSnakeNeedsNoRecursion) {
  // A 1-voxel-wide serpentine through a 200x200x4 grid (~80 k voxels in one component):
  // a recursive flood fill would overflow the stack on paths this long.
  Mask m;
  m.grid = Grid::uniform(200, 200, 4, 1, 1, 1);
  m.labels.assign(m.grid.voxel_count(), 0);
  std::size_t expected = 0;
  for (int k = 0; k < 4; k += 2)
    for (int j = 0; j < 200; j += 2) {
      for (int i = 0; i < 200; ++i) m.labels[m.grid.index(i, j, k)] = 1, ++expected;
      if (j + 1 < 200) {
        const int i = ((j / 2) % 2 == 0) ? 199 : 0;
        m.labels[m.grid.index(i, j + 1, k)] = 1, ++expected;
      }
    }
  // join the two serpentine layers through k = 1
  m.labels[m.grid.index(0, 199 - 1, 1)] = 1, ++expected;
  const Components c = label_components(m);
  ASSERT_EQ(c.count(), 1u);
  EXPECT_EQ(c.sizes[0], expected);
}

TEST(Components, FillCavitiesFillsEnclosedButNotOpenRegions) {
  Mask m;
  m.grid = Grid::uniform(12, 12, 12, 1, 1, 1);
  m.labels.assign(m.grid.voxel_count(), 0);
  // hollow cube shell 2..9 with a 4^3 cavity 4..7 inside a solid region, plus a tube open at
  // the volume's first and last slice (a "spinal canal").
  for (int k = 2; k <= 9; ++k)
    for (int j = 2; j <= 9; ++j)
      for (int i = 2; i <= 9; ++i) {
        const bool cavity = i >= 4 && i <= 7 && j >= 4 && j <= 7 && k >= 4 && k <= 7;
        m.labels[m.grid.index(i, j, k)] = cavity ? 0 : 1;
      }
  Mask tube = m;
  tube.labels.assign(m.grid.voxel_count(), 0);
  for (int k = 0; k < 12; ++k)
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 5; ++i)
        tube.labels[m.grid.index(i, j, k)] = (i == 0 || j == 0 || i == 4 || j == 4) ? 1 : 0;
  const std::size_t filled = fill_cavities(m);
  EXPECT_EQ(filled, 64u);
  EXPECT_EQ(count(m), 8u * 8u * 8u);
  const std::size_t before = count(tube);
  EXPECT_EQ(fill_cavities(tube), 0u);
  EXPECT_EQ(count(tube), before);
}

TEST(Components, DiagonalLeakIsACavityLikeMarchingCubesSeesIt) {
  // A cavity connected to the outside only through a voxel corner is closed off by marching
  // cubes of the mask (its own shell), so it is filled; a face-connected leak is not.
  Mask m;
  m.grid = Grid::uniform(7, 7, 7, 1, 1, 1);
  m.labels.assign(m.grid.voxel_count(), 0);
  for (int k = 1; k <= 5; ++k)
    for (int j = 1; j <= 5; ++j)
      for (int i = 1; i <= 5; ++i) m.labels[m.grid.index(i, j, k)] = 1;
  for (int k = 2; k <= 4; ++k)
    for (int j = 2; j <= 4; ++j)
      for (int i = 2; i <= 4; ++i) m.labels[m.grid.index(i, j, k)] = 0;
  Mask leaky = m;
  // Remove the shell's corner voxel (5,5,5): it touches the cavity voxel (4,4,4) only by a
  // corner and the outside by faces, so the cavity becomes open diagonally.
  leaky.labels[m.grid.index(5, 5, 5)] = 0;
  Mask open_face = m;
  open_face.labels[m.grid.index(3, 3, 5)] = 0;  // the cavity opens through a face
  mc::McParams mp;
  const int shells_before = mc::marching_cubes(leaky, mp).report.components;
  EXPECT_EQ(shells_before, 2) << "marching cubes closes the corner-leaking pocket";
  EXPECT_EQ(fill_cavities(m), 27u);
  EXPECT_EQ(fill_cavities(leaky), 27u);
  EXPECT_EQ(mc::marching_cubes(leaky, mp).report.components, 1);
  EXPECT_EQ(fill_cavities(open_face), 0u);
  EXPECT_EQ(mc::marching_cubes(open_face, mp).report.components, 1);
}

// ---------------------------------------------------------------- distance

TEST(Distance, MatchesBruteForceOnAnisotropicUnevenGrid) {
  std::mt19937 rng(12345);
  Mask m;
  m.grid = Grid::uniform(13, 11, 9, 0.7, 1.3, 2.0);
  // uneven slice positions (true per-slice positions)
  m.grid.slice_z_mm = {0.0, 1.5, 3.0, 5.5, 6.0, 8.0, 11.0, 12.0, 14.5};
  m.labels.resize(m.grid.voxel_count());
  std::bernoulli_distribution on(0.08);
  for (auto& l : m.labels) l = on(rng) ? 1 : 0;
  const std::vector<float> sd = signed_distance_mm(m);
  const std::vector<float> d2 = squared_distance_mm2(m);
  double max_err = 0;
  for (int k = 0; k < m.grid.nz; ++k)
    for (int j = 0; j < m.grid.ny; ++j)
      for (int i = 0; i < m.grid.nx; ++i) {
        const std::size_t v = m.grid.index(i, j, k);
        const bool inside = m.labels[v] != 0;
        double best_other = std::numeric_limits<double>::infinity(), best_in = best_other;
        for (int c = 0; c < m.grid.nz; ++c)
          for (int b = 0; b < m.grid.ny; ++b)
            for (int a = 0; a < m.grid.nx; ++a) {
              const double d = (m.grid.grid_mm(i, j, k) - m.grid.grid_mm(a, b, c)).norm();
              const bool in2 = m.labels[m.grid.index(a, b, c)] != 0;
              if (in2 != inside) best_other = std::min(best_other, d);
              if (in2) best_in = std::min(best_in, d);
            }
        const double expect = inside ? -best_other : best_other;
        max_err = std::max(max_err, std::abs(sd[v] - expect));
        max_err = std::max(max_err, std::abs(std::sqrt(d2[v]) - best_in));
      }
  EXPECT_LT(max_err, 1e-4);
}

TEST(Distance, EmptyAndFullMasks) {
  Mask m;
  m.grid = Grid::uniform(4, 3, 2, 1, 1, 1);
  m.labels.assign(m.grid.voxel_count(), 0);
  for (float f : signed_distance_mm(m)) EXPECT_TRUE(std::isinf(f) && f > 0);
  m.labels.assign(m.grid.voxel_count(), 1);
  for (float f : signed_distance_mm(m)) EXPECT_TRUE(std::isinf(f) && f < 0);
  m.labels.resize(3);
  EXPECT_THROW(signed_distance_mm(m), InvalidInput);
}

TEST(Distance, NearVersionIsExactInTheGrownBoxAndInfiniteOutside) {
  // A blob with holes (inside voxels whose nearest background is a hole, and others whose
  // nearest background is the box's border layer) in a larger grid with uneven slices.
  std::mt19937 rng(7);
  Mask m;
  m.grid = Grid::uniform(30, 26, 12, 0.6, 0.9, 1.0);
  m.grid.slice_z_mm = {0.0, 1.0, 2.5, 3.0, 4.5, 6.0, 6.5, 8.0, 10.0, 10.5, 12.0, 13.5};
  m.labels.assign(m.grid.voxel_count(), 0);
  std::bernoulli_distribution hole(0.03);
  for (int k = 4; k <= 8; ++k)
    for (int j = 9; j <= 19; ++j)
      for (int i = 12; i <= 24; ++i) m.labels[m.grid.index(i, j, k)] = hole(rng) ? 0 : 1;
  const std::vector<float> full = signed_distance_mm(m);
  for (int margin : {1, 3}) {
    const BoxField near = signed_distance_near_mm(m, margin);
    EXPECT_TRUE(near.box == foreground_box(m, margin));
    ASSERT_EQ(near.values.size(), near.box.voxel_count());
    std::size_t in_box = 0;
    for (int k = 0; k < m.grid.nz; ++k)
      for (int j = 0; j < m.grid.ny; ++j)
        for (int i = 0; i < m.grid.nx; ++i) {
          const std::size_t v = m.grid.index(i, j, k);
          const bool box = i >= 12 - margin && i <= 24 + margin && j >= 9 - margin && j <= 19 + margin &&
                           k >= 4 - margin && k <= 8 + margin;
          if (box) {
            ++in_box;
            EXPECT_TRUE(near.box.contains(i, j, k));
            EXPECT_NEAR(near.at(i, j, k), full[v], 1e-5) << i << "," << j << "," << k << " margin " << margin;
          } else {
            EXPECT_TRUE(std::isinf(near.at(i, j, k)) && near.at(i, j, k) > 0) << i << "," << j << "," << k;
          }
        }
    EXPECT_EQ(in_box, static_cast<std::size_t>((13 + 2 * margin) * (11 + 2 * margin) * (5 + 2 * margin)));
  }
  EXPECT_THROW(signed_distance_near_mm(m, 0), InvalidParameter);
  m.labels.assign(m.grid.voxel_count(), 0);
  const BoxField none = signed_distance_near_mm(m, 2);
  EXPECT_TRUE(none.box.empty());
  EXPECT_TRUE(none.values.empty());
  EXPECT_TRUE(std::isinf(none.at(0, 0, 0)) && none.at(0, 0, 0) > 0);
}

TEST(Distance, BallSignedDistanceIsRadial) {
  // A ball of radius 6 mm on a 0.5 x 0.5 x 1.25 mm grid: the signed distance at a voxel
  // approximates |x - c| - r within about one voxel diagonal.
  Volume v = make_volume(40, 40, 20, 0.5, 0.5, 1.25, 0.f);
  const Eigen::Vector3d c(10, 10, 12);
  paint_ball(v, c, 6.0, 1.f);
  Mask m;
  m.grid = v.grid;
  m.labels.resize(v.values.size());
  for (std::size_t i = 0; i < v.values.size(); ++i) m.labels[i] = v.values[i] > 0.5f;
  const std::vector<float> sd = signed_distance_mm(m);
  double max_err = 0;
  for (int k = 0; k < 20; ++k)
    for (int j = 0; j < 40; ++j)
      for (int i = 0; i < 40; ++i) {
        const double r = (v.grid.grid_mm(i, j, k) - c).norm() - 6.0;
        max_err = std::max(max_err, std::abs(sd[v.grid.index(i, j, k)] - r));
      }
  EXPECT_LT(max_err, 1.4);  // voxel diagonal sqrt(0.5² + 0.5² + 1.25²) = 1.43 mm
  // voxel (20,20,10) is at (10, 10, 12.5) mm, 0.5 mm from the centre: deep inside
  EXPECT_LT(sd[v.grid.index(20, 20, 10)], -4.5f);
}

// ---------------------------------------------------------------- params

TEST(SegmentParams, DefaultsMatchTheHeader) {
  const SegmentParams p;
  EXPECT_EQ(p.method, Method::threshold);
  EXPECT_EQ(p.threshold, 200.0);
  EXPECT_EQ(p.selection, Selection::body);
  EXPECT_EQ(p.min_component_mm3, 100.0);
  EXPECT_TRUE(p.fill_cavities);
  EXPECT_TRUE(std::isnan(p.body_threshold));
  EXPECT_EQ(p.body_opening_mm, 3.0);
  EXPECT_EQ(p.chan_vese.lambda1, 1.0);
  EXPECT_EQ(p.chan_vese.lambda2, 7.0);
  EXPECT_DOUBLE_EQ(p.chan_vese.mu, 0.1 * 255 * 255);
  EXPECT_EQ(p.chan_vese.nu, 0.0);
  EXPECT_EQ(p.chan_vese.dt, 0.01);
  EXPECT_EQ(p.chan_vese.iterations, 120);
  EXPECT_EQ(p.chan_vese.epsilon_px, 1.0);
  EXPECT_EQ(p.chan_vese.eta, 1e-8);
  EXPECT_EQ(p.chan_vese.tolerance_px, 1e-3);
  EXPECT_EQ(p.chan_vese.stable_sweeps, 0);
  EXPECT_EQ(p.mu_reference_pixel_mm, 0.0);
  EXPECT_EQ(p.roi_margin_mm, 10.0);
  EXPECT_EQ(p.init_clip_px, 10.0);
  EXPECT_EQ(p.min_slice_component_px, 5);
  EXPECT_EQ(p.body_min_part_mm2, 1500.0);
  EXPECT_EQ(p.min_body_coverage, 0.8);
  EXPECT_EQ(p.max_outside_body_fraction, 0.5);
  EXPECT_EQ(p.seed_search_mm, 5.0);
  EXPECT_TRUE(std::isnan(p.window_lo) && std::isnan(p.window_hi));
  EXPECT_NO_THROW(p.validate());
}

TEST(SegmentParams, ValidateNamesTheField) {
  SegmentParams p;
  p.threshold = std::nan("");
  test::expect_invalid_field(p, "threshold");
  p = {};
  p.min_component_mm3 = -1;
  test::expect_invalid_field(p, "min_component_mm3");
  p = {};
  p.body_threshold = 300;  // above the bone threshold
  test::expect_invalid_field(p, "body_threshold");
  p = {};
  p.max_outside_body_fraction = 1.5;
  test::expect_invalid_field(p, "max_outside_body_fraction");
  p = {};
  p.chan_vese.dt = 0;
  test::expect_invalid_field(p, "dt");
  p = {};
  p.chan_vese.iterations = 0;
  test::expect_invalid_field(p, "iterations");
  p = {};
  p.chan_vese.lambda2 = -7;
  test::expect_invalid_field(p, "lambda2");
  p = {};
  p.chan_vese.epsilon_px = 0;
  test::expect_invalid_field(p, "epsilon_px");
  p = {};
  p.chan_vese.stable_sweeps = -1;
  test::expect_invalid_field(p, "stable_sweeps");
  p = {};
  p.min_body_coverage = 2;
  test::expect_invalid_field(p, "min_body_coverage");
  p = {};
  p.body_min_part_mm2 = std::nan("");
  test::expect_invalid_field(p, "body_min_part_mm2");
  p = {};
  p.window_lo = 100;
  test::expect_invalid_field(p, "window_lo");
  p.window_hi = 50;
  test::expect_invalid_field(p, "window_lo");
  p = {};
  p.init_clip_px = 0;
  test::expect_invalid_field(p, "init_clip_px");
  p = {};
  p.mu_reference_pixel_mm = -1;
  test::expect_invalid_field(p, "mu_reference_pixel_mm");
  p = {};
  p.selection = Selection::at_point;
  p.seed_point_lps_mm.x() = std::nan("");
  test::expect_invalid_field(p, "seed_point_lps_mm");
}

// ---------------------------------------------------------------- segment: synthetic

TEST(Segment, TwoBlobsSelectionModes) {
  // Body: a soft-tissue box (40 HU) in air (-1000 HU). Inside it two bone balls (700 HU):
  // radius 5 mm and radius 2 mm (33 mm³ < 100 mm³ default minimum).
  Volume v = make_volume(48, 48, 24, 1.0, 1.0, 1.5, -1000.f);
  paint_box(v, 4, 43, 4, 43, 0, 23, 40.f);
  paint_ball(v, {15, 24, 18}, 5.0, 700.f);
  paint_ball(v, {34, 24, 18}, 2.0, 700.f);
  v.grid.origin_lps_mm = {-100, 50, 300};

  SegmentParams p;
  SegmentResult r = run_segment(v, p);
  EXPECT_EQ(r.report.components_found, 2u);
  EXPECT_EQ(r.report.components_kept, 1u);
  EXPECT_EQ(r.report.dropped_too_small, 1u);
  EXPECT_EQ(r.report.dropped_outside_body, 0u);
  EXPECT_EQ(r.mask.at(15, 24, 12), 1);
  EXPECT_EQ(r.mask.at(34, 24, 12), 0);
  EXPECT_TRUE(r.level_set.empty());
  // volume of the kept ball ≈ 4/3 π 5³ = 523.6 mm³ (voxelised)
  EXPECT_NEAR(r.report.volume_mm3, 523.6, 0.1 * 523.6);
  EXPECT_TRUE(r.report.body.computed);
  EXPECT_EQ(r.report.body.threshold, -300.0);

  p.selection = Selection::min_volume;
  p.min_component_mm3 = 0;
  r = run_segment(v, p);
  EXPECT_EQ(r.report.components_kept, 2u);
  EXPECT_FALSE(r.report.body.computed);

  p.selection = Selection::largest;
  r = run_segment(v, p);
  EXPECT_EQ(r.report.components_kept, 1u);
  EXPECT_EQ(r.mask.at(15, 24, 12), 1);

  // at_point: the small ball's centre in LPS
  p.selection = Selection::at_point;
  p.seed_point_lps_mm = v.grid.to_lps({34, 24, 18});
  r = run_segment(v, p);
  EXPECT_EQ(r.report.components_kept, 1u);
  EXPECT_EQ(r.mask.at(34, 24, 12), 1);
  EXPECT_EQ(r.mask.at(15, 24, 12), 0);
  // a point 3 mm beside the small ball (surface at 2 mm) is within seed_search_mm = 5 mm
  p.seed_point_lps_mm = v.grid.to_lps({34, 29, 18});
  r = run_segment(v, p);
  EXPECT_EQ(r.mask.at(34, 24, 12), 1);
  // far from any bone, or outside the volume: InvalidParameter
  p.seed_point_lps_mm = v.grid.to_lps({24, 40, 3});
  EXPECT_THROW(run_segment(v, p), InvalidParameter);
  p.seed_point_lps_mm = v.grid.to_lps({24, 24, 100});
  EXPECT_THROW(run_segment(v, p), InvalidParameter);

  const nlohmann::json j = to_json(r.report);
  EXPECT_EQ(j["selection"], "at_point");
  EXPECT_EQ(j["components"].size(), 2u);
}

TEST(Segment, ThresholdAboveEveryValueGivesAnEmptyMaskWithoutCrashing) {
  // Regression: an empty selection once corrupted the heap (free(): invalid pointer).
  Volume v = make_volume(32, 32, 12, 1.0, 1.0, 1.5, -1000.f);
  paint_box(v, 4, 27, 4, 27, 0, 11, 40.f);
  paint_ball(v, {15, 15, 9}, 5.0, 700.f);
  for (Selection s : {Selection::body, Selection::largest, Selection::min_volume}) {
    for (Method m : {Method::threshold, Method::chan_vese}) {
      SegmentParams p;
      p.threshold = 5000;
      p.selection = s;
      p.method = m;
      SegmentResult r = run_segment(v, p);
      EXPECT_EQ(r.report.voxels, 0u);
      EXPECT_EQ(std::count(r.mask.labels.begin(), r.mask.labels.end(), 1), 0);
      EXPECT_FALSE(r.report.warnings.empty());
    }
  }
}

TEST(Segment, BoneOutsideBodyIsDropped) {
  // A "couch": a bright slab (400 HU) below the body, separated by a 4 mm air gap, bigger than
  // the bone inside the body. "largest" would keep the couch; the default keeps the bone.
  Volume v = make_volume(64, 64, 10, 1.0, 1.0, 2.0, -1000.f);
  // body: disc of radius 22 mm centred at (32, 28)
  for (int k = 0; k < 10; ++k)
    for (int j = 0; j < 64; ++j)
      for (int i = 0; i < 64; ++i)
        if (std::hypot(i - 32.0, j - 28.0) <= 22.0) v.values[v.grid.index(i, j, k)] = 30.f;
  paint_box(v, 28, 35, 24, 31, 1, 8, 600.f);  // bone 8x8x8 voxels, 1024 mm³
  paint_box(v, 2, 61, 55, 57, 0, 9, 400.f);   // couch 60x3x10 voxels, 3600 mm³, gap of 4 rows
  // a thin foam pad bridging body and couch (at -200 HU, above the body threshold, 1 px wide)
  paint_box(v, 32, 32, 50, 54, 0, 9, -200.f);
  SegmentParams p;
  SegmentResult r = run_segment(v, p);
  EXPECT_EQ(r.report.components_found, 2u);
  EXPECT_EQ(r.report.dropped_outside_body, 1u);
  EXPECT_EQ(r.report.components_kept, 1u);
  EXPECT_EQ(r.mask.at(30, 27, 5), 1);
  EXPECT_EQ(r.mask.at(30, 56, 5), 0);
  EXPECT_TRUE(r.report.body.used);
  EXPECT_GT(r.report.body.coverage, 0.8);
  ASSERT_EQ(r.report.components.size(), 2u);
  EXPECT_EQ(r.report.components[0].fate, ComponentFate::outside_body);  // largest = couch
  EXPECT_GT(r.report.components[0].outside_body_fraction, 0.99);
  EXPECT_LT(r.report.components[1].outside_body_fraction, 0.01);

  p.selection = Selection::largest;
  r = run_segment(v, p);
  EXPECT_EQ(r.mask.at(30, 56, 5), 1);
  EXPECT_EQ(r.mask.at(30, 27, 5), 0);
}

TEST(Segment, CavitiesFilledByDefault) {
  // A bone shell (800 HU) around a marrow cavity (100 HU, below the 200 HU threshold).
  Volume v = make_volume(40, 40, 20, 1.0, 1.0, 1.0, 40.f);
  paint_ball(v, {20, 20, 10}, 8.0, 800.f);
  paint_ball(v, {20, 20, 10}, 5.0, 100.f);
  SegmentParams p;
  p.body_threshold = -300;
  SegmentResult filled = run_segment(v, p);
  p.fill_cavities = false;
  SegmentResult hollow = run_segment(v, p);
  EXPECT_GT(filled.report.cavity_voxels_filled, 400u);  // 4/3 π 5³ ≈ 524 voxels
  EXPECT_EQ(hollow.report.cavity_voxels_filled, 0u);
  EXPECT_EQ(filled.mask.at(20, 20, 10), 1);
  EXPECT_EQ(hollow.mask.at(20, 20, 10), 0);
  EXPECT_EQ(filled.report.voxels, hollow.report.voxels + filled.report.cavity_voxels_filled);
}

TEST(Segment, RawVolumeBodyThresholdFromOtsu) {
  // Raw units like the 8-bit LIDC2 export: air 0, soft tissue 80, bone 200.
  Volume v = make_volume(40, 40, 8, 1.0, 1.0, 2.0, 0.f);
  v.unit = ValueUnit::raw;
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 40; ++j)
      for (int i = 0; i < 40; ++i)
        if (std::hypot(i - 20.0, j - 20.0) <= 15.0) v.values[v.grid.index(i, j, k)] = 80.f;
  paint_box(v, 17, 23, 17, 23, 1, 6, 200.f);
  SegmentParams p;
  p.threshold = 120;
  const SegmentResult r = run_segment(v, p);
  EXPECT_EQ(r.report.body.threshold_source, "otsu below bone threshold");
  EXPECT_GT(r.report.body.threshold, 0.0);
  EXPECT_LT(r.report.body.threshold, 80.0);
  EXPECT_EQ(r.report.components_kept, 1u);
  // body ≈ disc area π 15² ≈ 707 px per slice
  EXPECT_NEAR(static_cast<double>(r.report.body.voxels) / 8.0, 707.0, 40.0);
}

TEST(Segment, NoVisibleOutlineFallsBackToVolumeSelection) {
  // Raw volume: everything 0 except three bone boxes (two big, one tiny). The body threshold
  // only finds the bone itself, so the "largest 2-D component" is one box: coverage 0.5 < 0.8,
  // the body mask is not used and components are selected by volume.
  Volume v = make_volume(40, 40, 10, 1.0, 1.0, 2.0, 0.f);
  v.unit = ValueUnit::raw;
  paint_box(v, 5, 12, 5, 12, 1, 8, 200.f);
  paint_box(v, 25, 32, 25, 32, 1, 8, 200.f);
  paint_box(v, 20, 20, 5, 5, 4, 4, 200.f);
  SegmentParams p;
  p.threshold = 120;
  const SegmentResult r = run_segment(v, p);
  EXPECT_FALSE(r.report.body.used);
  EXPECT_GT(r.report.body.coverage, 0.0);
  EXPECT_LT(r.report.body.coverage, 0.5);  // at most one of the two boxes per slice
  EXPECT_EQ(r.report.components_kept, 2u);
  EXPECT_EQ(r.report.dropped_too_small, 1u);
  EXPECT_EQ(r.report.dropped_outside_body, 0u);
  ASSERT_EQ(r.report.warnings.size(), 1u);
  EXPECT_NE(r.report.warnings[0].find("body outline not found"), std::string::npos);
}

// ---------------------------------------------------------------- Chan–Vese

TEST(ChanVese, ScalingIdentity8BitVersusUnitRange) {
  // ALGORITHMS.md §3.3: (u8, mu = 0.1·255², dt = 0.01) ≡ (u/255, mu = 0.1, dt = 0.01·255²).
  const int w = 48, h = 40;
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0.f, 20.f);
  std::vector<float> u8(w * h), u01(w * h), phi_a(w * h), phi_b(w * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool in = std::hypot(x - 22.0, y - 19.0) < 11.0;
      const float val = std::clamp((in ? 180.f : 60.f) + noise(rng), 0.f, 255.f);
      u8[x + w * y] = val;
      u01[x + w * y] = val / 255.f;
      phi_a[x + w * y] = phi_b[x + w * y] = std::clamp(static_cast<float>(9.0 - std::hypot(x - 24.0, y - 20.0)), -10.f, 10.f);
    }
  ChanVeseParams a;
  a.tolerance_px = 0;
  a.iterations = 30;
  ChanVeseParams b = a;
  b.mu = 0.1;
  b.dt = 0.01 * 255.0 * 255.0;
  const ChanVeseSliceStats sa = chan_vese_2d(u8.data(), w, h, phi_a.data(), a);
  const ChanVeseSliceStats sb = chan_vese_2d(u01.data(), w, h, phi_b.data(), b);
  EXPECT_EQ(sa.iterations, 30);
  double max_rel = 0;
  std::size_t sign_diff = 0;
  for (int p = 0; p < w * h; ++p) {
    max_rel = std::max(max_rel, std::abs(phi_a[p] - phi_b[p]) / std::max(1.0, std::abs(double(phi_a[p]))));
    sign_diff += (phi_a[p] >= 0) != (phi_b[p] >= 0);
  }
  EXPECT_LT(max_rel, 1e-3);
  EXPECT_EQ(sign_diff, 0u);
  EXPECT_NEAR(sa.c1 / 255.0, sb.c1, 1e-4);
  EXPECT_NEAR(sa.c2 / 255.0, sb.c2, 1e-4);

  // Mixing [0, 1] intensities with the 8-bit dt barely moves the contour (the §3.3 trap).
  std::vector<float> phi_c(w * h);
  for (int p = 0; p < w * h; ++p) phi_c[p] = std::clamp(static_cast<float>(9.0 - std::hypot(p % w - 24.0, p / w - 20.0)), -10.f, 10.f);
  ChanVeseParams c = a;
  c.mu = 0.1;
  const ChanVeseSliceStats sc = chan_vese_2d(u01.data(), w, h, phi_c.data(), c);
  EXPECT_LT(sc.sign_changes * 10, sa.sign_changes + 10);
}

TEST(ChanVese, NoisyDiscIsRecovered) {
  // A bright disc (radius 20 px) with Gaussian noise (σ = 15 on the 8-bit scale, i.e. 118 HU
  // in the default window: several times real CT noise), initialised from a wrong, shifted
  // and smaller disc: the paper's flow must recover the true disc.
  const int w = 96, h = 96;
  std::mt19937 rng(2024);
  std::normal_distribution<float> noise(0.f, 15.f);
  std::vector<float> u(w * h), phi(w * h);
  std::vector<std::uint8_t> truth(w * h), got(w * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool in = std::hypot(x - 48.0, y - 46.0) <= 20.0;
      truth[x + w * y] = in;
      u[x + w * y] = std::clamp((in ? 170.f : 70.f) + noise(rng), 0.f, 255.f);
      phi[x + w * y] = std::clamp(static_cast<float>(12.0 - std::hypot(x - 42.0, y - 50.0)), -10.f, 10.f);
    }
  ChanVeseParams p;
  p.tolerance_px = 0;
  const ChanVeseSliceStats st = chan_vese_2d(u.data(), w, h, phi.data(), p);
  for (int i = 0; i < w * h; ++i) got[i] = phi[i] >= 0;
  EXPECT_GT(dice(got, truth), 0.98);
  EXPECT_EQ(st.iterations, 120);
  EXPECT_GT(st.c1, st.c2);
  EXPECT_NEAR(st.c1, 170, 10);
  EXPECT_NEAR(st.c2, 70, 10);
  EXPECT_GT(st.sign_changes, 200u);  // it really moved from the wrong initial disc
  EXPECT_GT(st.last_flip_sweep, 0);
}

TEST(ChanVese, NegatesWhenInsideIsDark) {
  const int w = 32, h = 32;
  std::vector<float> u(w * h), phi(w * h);
  for (int i = 0; i < w * h; ++i) {
    const bool in = std::hypot(i % w - 16.0, i / w - 16.0) <= 8.0;
    u[i] = in ? 200.f : 50.f;
    phi[i] = in ? -3.f : 3.f;  // inverted initialisation: "inside" = dark background
  }
  ChanVeseParams p;
  const ChanVeseSliceStats st = chan_vese_2d(u.data(), w, h, phi.data(), p);
  EXPECT_TRUE(st.negated);
  EXPECT_GT(st.c1, st.c2);
  EXPECT_GE(phi[16 + w * 16], 0.f);
  EXPECT_LT(phi[1 + w * 1], 0.f);
}

TEST(ChanVese, ToleranceStopsWhenTheChangeIsSmall) {
  // Without re-initialisation |φ| keeps growing slowly away from the contour, so the RMS
  // change decays but does not vanish: run the fixed 120 sweeps, then ask for twice the final
  // RMS change, which must stop earlier and below that tolerance.
  const int w = 40, h = 40;
  std::vector<float> u(w * h), phi0(w * h);
  for (int i = 0; i < w * h; ++i) {
    const bool in = std::hypot(i % w - 20.0, i / w - 20.0) <= 10.0;
    u[i] = in ? 220.f : 30.f;
    phi0[i] = in ? 10.f : -10.f;
  }
  std::vector<float> phi = phi0;
  ChanVeseParams p;
  p.tolerance_px = 0;
  const ChanVeseSliceStats full = chan_vese_2d(u.data(), w, h, phi.data(), p);
  EXPECT_EQ(full.iterations, 120);
  EXPECT_EQ(full.sign_changes, 0u);  // the initial contour was already right
  phi = phi0;
  p.tolerance_px = 2 * full.rms_change_px;
  const ChanVeseSliceStats early = chan_vese_2d(u.data(), w, h, phi.data(), p);
  EXPECT_LT(early.iterations, 120);
  EXPECT_GE(early.iterations, 2);
  EXPECT_LE(early.rms_change_px, p.tolerance_px);
  EXPECT_EQ(early.sign_changes, 0u);

  // Sign-stability stop: the contour never moves, so 5 stable sweeps end the run at sweep 5.
  phi = phi0;
  p.tolerance_px = 0;
  p.stable_sweeps = 5;
  const ChanVeseSliceStats stable = chan_vese_2d(u.data(), w, h, phi.data(), p);
  EXPECT_EQ(stable.iterations, 5);
  EXPECT_EQ(stable.last_flip_sweep, 0);
}

TEST(Segment, ChanVeseOnNoisyCylinderMatchesTruth) {
  // A bone cylinder (500 HU) in soft tissue (40 HU) inside air, with CT-like noise (σ = 30 HU);
  // Chan–Vese per slice (parallel) gives a mask as close to the truth as the threshold mask.
  Volume v = make_volume(64, 64, 12, 0.8, 0.8, 2.0, -1000.f);
  std::mt19937 rng(99);
  std::normal_distribution<float> noise(0.f, 30.f);
  std::vector<std::uint8_t> truth(v.values.size());
  for (int k = 0; k < 12; ++k)
    for (int j = 0; j < 64; ++j)
      for (int i = 0; i < 64; ++i) {
        const std::size_t idx = v.grid.index(i, j, k);
        const double r = std::hypot(i - 32.0, j - 32.0);
        if (r <= 28) v.values[idx] = 40.f + noise(rng);
        if (r <= 10) {
          v.values[idx] = 500.f + noise(rng);
          truth[idx] = 1;
        }
      }
  SegmentParams p;
  p.method = Method::chan_vese;
  p.fill_cavities = false;
  SegmentResult cv = run_segment(v, p);
  p.method = Method::threshold;
  SegmentResult th = run_segment(v, p);
  ASSERT_EQ(cv.level_set.size(), v.values.size());
  for (std::size_t i = 0; i < v.values.size(); ++i)
    ASSERT_EQ(cv.level_set[i] >= 0.0f, cv.mask.labels[i] != 0) << "voxel " << i;
  EXPECT_TRUE(cv.report.chan_vese.run);
  EXPECT_EQ(cv.report.chan_vese.slices_run, 12);
  // The paper's length weight (μ = 0.1·255² per pixel) fills the concave stair corners of a
  // digital disc of radius 10 px (measured: +24 px on 314, Dice 0.963 against the truth,
  // while the noise-free-edged threshold mask is exact here): allow that, not more.
  EXPECT_GT(dice(cv.mask.labels, truth), 0.95);
  EXPECT_GT(dice(cv.mask.labels, th.mask.labels), 0.95);
  EXPECT_GT(dice(th.mask.labels, truth), 0.99);
  // ROI = bone bounding box + 10 mm (13 px) per side: 47² of 64² pixels.
  EXPECT_LT(cv.report.chan_vese.roi_fraction, 0.6);
  EXPECT_GT(cv.report.chan_vese.c1_mean, cv.report.chan_vese.c2_mean);
  const nlohmann::json j = to_json(cv.report);
  EXPECT_EQ(j["chan_vese"]["slices"].size(), 12u);
  EXPECT_DOUBLE_EQ(cv.report.chan_vese.mu, 0.1 * 255 * 255);

  // μ in millimetres: at 0.8 mm pixels, reference 0.352 mm scales μ by 0.44, which is the
  // same run as giving that μ directly.
  p.method = Method::chan_vese;
  p.mu_reference_pixel_mm = 0.352;
  const SegmentResult scaled = run_segment(v, p);
  EXPECT_NEAR(scaled.report.chan_vese.mu, 0.1 * 255 * 255 * 0.352 / 0.8, 1e-6);
  p.mu_reference_pixel_mm = 0;
  p.chan_vese.mu = 0.1 * 255 * 255 * 0.352 / 0.8;
  const SegmentResult direct = run_segment(v, p);
  EXPECT_TRUE(scaled.level_set == direct.level_set);
}

// ---------------------------------------------------------------- real CT volumes

namespace {

std::filesystem::path shared(const std::string& rel) { return ctmesh::test::shared_data_dir() / rel; }

struct Overlap {
  std::size_t total = 0, inside = 0;
  double recall() const { return total ? static_cast<double>(inside) / static_cast<double>(total) : 0.0; }
};

/// Voxels of reference label(s) `ids` and how many of them the mask contains.
Overlap label_overlap(const Volume& ref, const Mask& m, std::initializer_list<int> ids) {
  Overlap o;
  for (std::size_t v = 0; v < ref.values.size(); ++v) {
    const int l = static_cast<int>(std::lround(ref.values[v]));
    if (std::find(ids.begin(), ids.end(), l) == ids.end()) continue;
    ++o.total;
    o.inside += m.labels[v] != 0;
  }
  return o;
}

}  // namespace

/// Counts voxels of `m` (or above `hu` in `ct` when m is null) in rows j >= j0.
std::size_t count_rows_from(const Grid& g, int j0, const Mask* m, const Volume* ct = nullptr, float hu = 0) {
  std::size_t n = 0;
  for (int k = 0; k < g.nz; ++k)
    for (int j = j0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i)
        n += m ? (m->at(i, j, k) != 0) : (ct->at(i, j, k) > hu);
  return n;
}

const std::initializer_list<int> kVertebrae = {32, 33};  // T12, T11
const std::initializer_list<int> kRibs = {97, 98, 99, 100, 101, 102, 103, 109, 110, 111, 112, 113, 114, 115};
const std::initializer_list<int> kHumeri = {69, 70};

class TotalSeg : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!test::has_shared_data("totalseg_abdomen_dicom/dicom_uncompressed") ||
        !test::has_shared_data("totalseg_abdomen_dicom/reference_seg.nrrd"))
      return;
    ct_ = new Volume(io::read_volume(shared("totalseg_abdomen_dicom/dicom_uncompressed")).volume);
    ref_ = new Volume(io::read_volume(shared("totalseg_abdomen_dicom/reference_seg.nrrd")).volume);
  }
  static void TearDownTestSuite() {
    delete ct_;
    delete ref_;
    ct_ = ref_ = nullptr;
  }
  void SetUp() override {
    CTMESH_REQUIRE_SHARED_DATA("totalseg_abdomen_dicom/dicom_uncompressed");
    CTMESH_REQUIRE_SHARED_DATA("totalseg_abdomen_dicom/reference_seg.nrrd");
    ASSERT_NE(ct_, nullptr);
    ASSERT_EQ(ct_->unit, ValueUnit::hounsfield);
    ASSERT_EQ(ct_->grid.nx, ref_->grid.nx);
    ASSERT_EQ(ct_->grid.ny, ref_->grid.ny);
    ASSERT_EQ(ct_->grid.nz, ref_->grid.nz);
    ASSERT_LT((ct_->grid.origin_lps_mm - ref_->grid.origin_lps_mm).norm(), 0.1);
  }
  /// The couch lies below the body: rows j >= 440 (LPS y > -8 mm) hold couch shells only.
  static constexpr int kCouchRow = 440;
  static Volume* ct_;
  static Volume* ref_;
};
Volume* TotalSeg::ct_ = nullptr;
Volume* TotalSeg::ref_ = nullptr;

TEST_F(TotalSeg, ThresholdRemovesCouchKeepsVertebrae) {
  const SegmentResult r = run_segment(*ct_, SegmentParams{});  // 200 HU, body selection
  const SegmentReport& rep = r.report;
  EXPECT_TRUE(rep.body.used);
  EXPECT_GT(rep.body.coverage, 0.9);
  EXPECT_GE(rep.dropped_outside_body, 1u);
  // The couch is there above the bone threshold, and none of it is kept.
  EXPECT_GT(count_rows_from(ct_->grid, kCouchRow, nullptr, ct_, 200.f), 1000u);
  EXPECT_EQ(count_rows_from(ct_->grid, kCouchRow, &r.mask), 0u);
  // Vertebrae: the threshold can only find their voxels above 200 HU (about 57 %: the
  // cancellous median is about 220 HU); nearly all of those must be kept.
  Overlap above;
  for (std::size_t v = 0; v < ref_->values.size(); ++v) {
    const int l = static_cast<int>(std::lround(ref_->values[v]));
    if (l != 32 && l != 33) continue;
    ++above.total;
    above.inside += ct_->values[v] > 200.f;
  }
  const Overlap vert = label_overlap(*ref_, r.mask, kVertebrae);
  const Overlap ribs = label_overlap(*ref_, r.mask, kRibs);
  const Overlap hum = label_overlap(*ref_, r.mask, kHumeri);
  RecordProperty("vertebra_recall", std::to_string(vert.recall()));
  std::cout << "threshold 200 HU: vertebra recall " << vert.recall() << " (above 200 HU: " << above.recall()
            << "), ribs " << ribs.recall() << ", humeri " << hum.recall() << ", " << rep.seconds << " s\n";
  EXPECT_GT(vert.total, 10000u);
  EXPECT_GT(vert.recall(), 0.95 * above.recall());
  EXPECT_GT(ribs.recall(), 0.5);
  EXPECT_GT(hum.recall(), 0.5);  // arms lie apart from the trunk but are body parts

  // "Keep the largest" is not what the default does, and the default is not "keep all".
  SegmentParams all;
  all.selection = Selection::min_volume;
  const SegmentResult everything = run_segment(*ct_, all);
  EXPECT_GT(count_rows_from(ct_->grid, kCouchRow, &everything.mask), 1000u);
}

TEST_F(TotalSeg, ChanVeseKeepsCancellousBoneWithoutCouch) {
  SegmentParams p;
  p.method = Method::chan_vese;
  const SegmentResult r = run_segment(*ct_, p);
  const ChanVeseSummary& cv = r.report.chan_vese;
  EXPECT_TRUE(cv.run);
  EXPECT_EQ(cv.slices_run, ct_->grid.nz);
  EXPECT_LT(cv.roi_fraction, 0.3);  // the narrow band, not the whole field of view
  EXPECT_GT(cv.c1_mean, cv.c2_mean);
  EXPECT_EQ(count_rows_from(ct_->grid, kCouchRow, &r.mask), 0u);
  const Overlap vert = label_overlap(*ref_, r.mask, kVertebrae);
  const Overlap ribs = label_overlap(*ref_, r.mask, kRibs);
  std::cout << "Chan-Vese: vertebra recall " << vert.recall() << ", ribs " << ribs.recall() << ", "
            << cv.seconds_per_slice_mean << " s/slice (max " << cv.seconds_per_slice_max << "), band "
            << cv.roi_fraction << ", iterations " << cv.iterations_mean << ", last side change at sweep "
            << cv.last_flip_sweep_mean << " (max " << cv.last_flip_sweep_max << "), total " << r.report.seconds << " s\n";
  // λ2 = 7 ≫ λ1 moves the boundary towards the soft-tissue mean (§3.4): cancellous bone
  // below 200 HU is included.
  EXPECT_GT(vert.recall(), 0.9);
  EXPECT_GT(ribs.recall(), 0.9);
  // ... and it does not spread over the body: the mask stays within 3x the threshold mask.
  EXPECT_LT(r.report.voxels, 3 * r.report.voxels_above_threshold);
  ASSERT_EQ(r.level_set.size(), ct_->values.size());
  std::size_t mismatched = 0;
  for (std::size_t i = 0; i < r.level_set.size(); ++i) mismatched += (r.level_set[i] >= 0.0f) != (r.mask.labels[i] != 0);
  EXPECT_EQ(mismatched, 0u);
}

TEST(RealData, Lidc2SpineKeptAt120) {
  CTMESH_REQUIRE_SHARED_DATA("lidc2_chest/lidc2.nrrd");
  const Volume ct = io::read_volume(shared("lidc2_chest/lidc2.nrrd")).volume;
  ASSERT_EQ(ct.unit, ValueUnit::raw);
  SegmentParams p;
  p.threshold = 120;
  const SegmentResult r = run_segment(ct, p);
  // Fat, muscle and air are all 0 in this display-windowed export: no body outline exists,
  // which the coverage test detects (instead of keeping only what lies in the heart's blob).
  EXPECT_FALSE(r.report.body.used);
  EXPECT_LT(r.report.body.coverage, 0.6);
  ASSERT_FALSE(r.report.warnings.empty());
  // Spine: the posterior midline (k runs head to feet, j = anterior, so small j is posterior).
  // In every slice the vertebra lies in i in [100, 156], j in [30, 110]; it must be in the mask
  // in nearly every slice, as one long component.
  int slices_with_spine = 0;
  for (int k = 0; k < ct.grid.nz; ++k) {
    int n = 0;
    for (int j = 30; j <= 110; ++j)
      for (int i = 100; i <= 156; ++i) n += r.mask.at(i, j, k);
    slices_with_spine += n >= 20;
  }
  std::cout << "LIDC2 at 120: spine in " << slices_with_spine << " of " << ct.grid.nz << " slices, kept "
            << r.report.components_kept << " of " << r.report.components_found << " components, " << r.report.seconds
            << " s\n";
  EXPECT_GE(slices_with_spine, 0.9 * ct.grid.nz);
  ASSERT_FALSE(r.report.components.empty());
  EXPECT_EQ(r.report.components[0].fate, ComponentFate::kept);
}

TEST(RealData, HeadsqSkullKeptAt1150) {
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  const Volume ct = io::read_volume(shared("vtk_headsq/headsq.nrrd")).volume;
  ASSERT_EQ(ct.unit, ValueUnit::raw);
  SegmentParams p;
  p.threshold = 1150;
  const SegmentResult r = run_segment(ct, p);
  EXPECT_TRUE(r.report.body.used);
  EXPECT_EQ(r.report.body.threshold_source, "otsu below bone threshold");
  // Otsu between air and soft tissue lands near the skin level of the VTK examples (500).
  EXPECT_GT(r.report.body.threshold, 300);
  EXPECT_LT(r.report.body.threshold, 800);
  EXPECT_GT(r.report.body.coverage, 0.95);
  ASSERT_FALSE(r.report.components.empty());
  EXPECT_EQ(r.report.components[0].fate, ComponentFate::kept);
  EXPECT_GT(r.report.components[0].volume_mm3, 300e3);  // skull + mandible + C-spine: measured 520 cm³
  // Only small fragments at the skin may fall outside the outline.
  EXPECT_LT(r.report.dropped_outside_body_mm3, 0.01 * r.report.volume_mm3);
  // Small fragments are dropped (SOURCES.md: about 80 components at 1150).
  EXPECT_GT(r.report.dropped_too_small, 10u);
}

// ---------------------------------------------------------------- phantoms (analytic truth)

namespace {

/// Truth voxelisation: voxel centres inside the analytic shape.
std::vector<std::uint8_t> truth_mask(const phantom::PhantomResult& ph) {
  const Grid& g = ph.volume.grid;
  std::vector<std::uint8_t> t(g.voxel_count());
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) t[g.index(i, j, k)] = ph.truth.inside(g.to_lps(g.grid_mm(i, j, k)));
  return t;
}

phantom::PhantomResult vertebra_phantom() {
  phantom::PhantomParams pp = phantom::realistic_imaging();  // PSF 0.5 mm, noise 60 HU, 1 mm slices
  pp.shape = phantom::ShapeKind::vertebra;
  pp.spacing_mm = {0.6, 0.6, 1.0};
  pp.seed = 3;
  return phantom::make_phantom(pp);
}

}  // namespace

TEST(Phantom, ChanVeseOnVertebraConvergesFromAnyThreshold) {
  // Bone 1200 HU in tissue 40 HU with PSF and 60 HU noise. The partial-volume iso level is
  // 620 HU; the default 200 HU threshold over-segments the blurred edge. Chan–Vese with the
  // paper's λ2 = 7 puts its boundary near (c1 + √7 c2) / (1 + √7) ≈ 360 HU, whatever the
  // initial threshold (measured at 0.5 mm: Dice to truth 0.907 threshold-200, 0.988
  // threshold-620, CV 0.929 / 0.937 from the two initialisations).
  const phantom::PhantomResult ph = vertebra_phantom();
  const std::vector<std::uint8_t> truth = truth_mask(ph);
  SegmentParams p;
  const SegmentResult th200 = run_segment(ph.volume, p);
  p.method = Method::chan_vese;
  const SegmentResult cv200 = run_segment(ph.volume, p);
  p.threshold = 620;
  const SegmentResult cv620 = run_segment(ph.volume, p);
  const double d_th = dice(th200.mask.labels, truth), d_cv200 = dice(cv200.mask.labels, truth),
               d_cv620 = dice(cv620.mask.labels, truth), d_cv = dice(cv200.mask.labels, cv620.mask.labels);
  const ChanVeseSummary& s = cv200.report.chan_vese;
  std::cout << "vertebra phantom: Dice to truth: threshold-200 " << d_th << ", CV from 200 " << d_cv200
            << ", CV from 620 " << d_cv620 << "; CV200 vs CV620 " << d_cv << "; " << s.seconds_per_slice_mean
            << " s/slice, last side change at sweep " << s.last_flip_sweep_mean << " (mean) / " << s.last_flip_sweep_max
            << " (max)\n";
  EXPECT_GT(d_cv200, 0.9);
  EXPECT_GT(d_cv620, 0.9);
  EXPECT_GT(d_cv200, d_th);   // better than its own initialisation
  EXPECT_GT(d_cv, 0.97);      // both initialisations reach nearly the same contour
  EXPECT_EQ(cv200.report.components_kept, 1u);
  EXPECT_GT(s.c1_mean, s.c2_mean);
}

TEST(Phantom, ChanVeseSlicesInParallelAreDeterministic) {
  // Slices are independent: one thread or all threads give bit-identical level sets.
  phantom::PhantomParams pp;
  pp.shape = phantom::ShapeKind::torus;
  pp.spacing_mm = {0.5, 0.5, 1.0};
  pp.noise_hu = 60;
  pp.psf_sigma_mm = 0.5;
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  SegmentParams p;
  p.method = Method::chan_vese;
  const SegmentResult many = run_segment(ph.volume, p);
  SegmentResult one;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = run_segment(ph.volume, p);
  }
  ASSERT_EQ(many.level_set.size(), one.level_set.size());
  EXPECT_TRUE(many.level_set == one.level_set);
  EXPECT_TRUE(many.mask.labels == one.mask.labels);
  EXPECT_EQ(many.report.chan_vese.slices_run, ph.volume.grid.nz);
  // Tube radius 4 mm: the outward bias of λ2 = 7 (see above) costs more Dice here (0.87 measured).
  EXPECT_GT(dice(many.mask.labels, truth_mask(ph)), 0.85);
}
