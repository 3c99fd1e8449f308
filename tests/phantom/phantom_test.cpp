// Tests of src/phantom: analytic truth (distance, closest point, normal, measures,
// topology) and the CT-like volumes (partial volume, determinism, rotation, PSF, noise).

#include "support/params_check.h"
#include "phantom/phantom.h"

#include "core/errors.h"
#include "io/read_volume.h"
#include "support/test_paths.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <vector>

namespace ctmesh::phantom {
namespace {

using Vec3 = Eigen::Vector3d;
constexpr double kPi = 3.14159265358979323846;

// A posed copy of `s`: rotation by 37 degrees about a skew axis, translation (5, -3, 12) mm.
Shape posed(Shape s) {
  s.set_pose(Eigen::AngleAxisd(37.0 * kPi / 180.0, Vec3(1.0, 2.0, -0.5).normalized()).toRotationMatrix(),
             Vec3(5.0, -3.0, 12.0));
  return s;
}

std::vector<Shape> exact_shapes() {
  return {posed(Shape::sphere(10.0)), posed(Shape::torus(12.0, 4.0)), posed(Shape::capsule(3.0, 10.0)),
          posed(Shape::cylinder(5.0, 8.0)), posed(Shape::ellipsoid(12.0, 9.0, 6.0))};
}

// Points scattered in a shell around the surface: closest point + random offset along the
// normal in [-max_in, max_out] mm, from random points of the bounding box.
std::vector<Vec3> near_surface_points(const Shape& s, int count, double max_in, double max_out, unsigned seed) {
  std::mt19937_64 rng(seed);
  const Eigen::AlignedBox3d box = s.bounding_box_lps();
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Vec3> out;
  while (static_cast<int>(out.size()) < count) {
    const Vec3 p = box.min() + box.sizes().cwiseProduct(Vec3{u(rng), u(rng), u(rng)});
    const Vec3 c = s.closest_point(p);
    const Vec3 n = s.normal(c);
    out.push_back(c + n * (-max_in + (max_in + max_out) * u(rng)));
  }
  return out;
}

TEST(PhantomParams, DefaultsMatchTheHeader) {
  const PhantomParams p;
  EXPECT_EQ(p.shape, ShapeKind::sphere);
  EXPECT_EQ(p.spacing_mm, (std::array<double, 3>{0.352, 0.352, 1.0}));
  EXPECT_EQ(p.slice_thickness_mm, 0.0);
  EXPECT_EQ(p.noise_hu, 20.0);
  EXPECT_EQ(p.psf_sigma_mm, 0.0);
  EXPECT_EQ(p.rotate_deg, 10.0);
  EXPECT_EQ(p.seed, 1u);
  EXPECT_EQ(p.bone_hu, 1200.0);
  EXPECT_EQ(p.tissue_hu, 40.0);
  EXPECT_EQ(p.margin_mm, 4.0);
  EXPECT_EQ(p.supersample, 4);
  EXPECT_EQ(p.dims.radius_mm, 10.0);
  EXPECT_EQ(p.dims.major_radius_mm, 12.0);
  EXPECT_EQ(p.dims.minor_radius_mm, 4.0);
  EXPECT_EQ(p.dims.outer_radius_mm, 90.0);
  EXPECT_EQ(p.dims.thickness_mm, 5.0);
  EXPECT_EQ(p.dims.half_angle_deg, 60.0);
  EXPECT_EQ(p.tilt_deg, -1.0);
  EXPECT_NO_THROW(p.validate());
  const PhantomParams r = realistic_imaging();
  EXPECT_EQ(r.psf_sigma_mm, 0.5);
  EXPECT_EQ(r.noise_hu, 60.0);
  EXPECT_EQ(r.spacing_mm[2], 1.0);
}

TEST(PhantomParams, ValidateNamesTheBadField) {
  PhantomParams p;
  p.spacing_mm[1] = 0.0;
  test::expect_invalid_field(p, "spacing_mm");
  p = {};
  p.noise_hu = -1.0;
  test::expect_invalid_field(p, "noise_hu");
  p = {};
  p.psf_sigma_mm = -0.1;
  test::expect_invalid_field(p, "psf_sigma_mm");
  p = {};
  p.rotate_deg = 200.0;
  test::expect_invalid_field(p, "rotate_deg");
  p = {};
  p.bone_hu = p.tissue_hu;
  test::expect_invalid_field(p, "bone_hu");
  p = {};
  p.supersample = 0;
  test::expect_invalid_field(p, "supersample");
  p = {};
  p.dims_vox = {10, 0, 10};
  test::expect_invalid_field(p, "dims_vox");
  p = {};
  p.shape = ShapeKind::torus;
  p.dims.minor_radius_mm = 20.0;
  test::expect_invalid_field(p, "minor_radius_mm");
  EXPECT_THROW(shape_kind_from_string("cube"), InvalidParameter);
  EXPECT_EQ(shape_kind_from_string("vertebra"), ShapeKind::vertebra);
}

TEST(Shape, ClosedFormMeasures) {
  EXPECT_NEAR(Shape::sphere(10.0).exact_volume_mm3(), 4.0 / 3.0 * kPi * 1000.0, 1e-9);
  EXPECT_NEAR(Shape::sphere(10.0).exact_area_mm2(), 400.0 * kPi, 1e-9);
  EXPECT_NEAR(Shape::torus(12.0, 4.0).exact_volume_mm3(), 2.0 * kPi * kPi * 12.0 * 16.0, 1e-9);
  EXPECT_NEAR(Shape::torus(12.0, 4.0).exact_area_mm2(), 4.0 * kPi * kPi * 48.0, 1e-9);
  EXPECT_NEAR(Shape::capsule(3.0, 10.0).exact_volume_mm3(), 216.0 * kPi, 1e-9);
  EXPECT_NEAR(Shape::cylinder(5.0, 8.0).exact_area_mm2(), 2.0 * kPi * 5.0 * 16.0 + 50.0 * kPi, 1e-9);
  // Ellipsoid area: the Legendre formula must reduce to the sphere and to the closed forms
  // of spheroids (prolate: 2 pi b^2 (1 + a/(b e) asin e); oblate: 2 pi a^2 (1 + (1-e^2)/e atanh e)).
  EXPECT_NEAR(Shape::ellipsoid(7.0, 7.0, 7.0).exact_area_mm2(), 4.0 * kPi * 49.0, 1e-9);
  {
    const double a = 10.0, b = 6.0, e = std::sqrt(1.0 - b * b / (a * a));
    const double prolate = 2.0 * kPi * b * b * (1.0 + a / (b * e) * std::asin(e));
    EXPECT_NEAR(Shape::ellipsoid(b, b, a).exact_area_mm2(), prolate, 1e-9 * prolate);
    const double oblate = 2.0 * kPi * a * a * (1.0 + (1.0 - e * e) / e * std::atanh(e));
    EXPECT_NEAR(Shape::ellipsoid(a, b, a).exact_area_mm2(), oblate, 1e-9 * oblate);
  }
  EXPECT_EQ(Shape::torus(12.0, 4.0).genus(), 1);
  EXPECT_EQ(Shape::ellipsoid(3.0, 2.0, 1.0).genus(), 0);
  EXPECT_EQ(Shape::vertebra().genus(), 1);
}

// The numerical measure (marching tetrahedra + Richardson) agrees with the closed forms,
// which checks both (the triaxial ellipsoid area is checked nowhere else).
TEST(Shape, NumericalMeasuresMatchClosedForms) {
  for (const Shape& s : {Shape::torus(12.0, 4.0), Shape::ellipsoid(12.0, 9.0, 6.0), Shape::capsule(3.0, 10.0)}) {
    const SurfaceMeasure m = measure_surface(posed(s), 0.3);
    EXPECT_NEAR(m.volume_extrapolated_mm3, s.exact_volume_mm3(), 2e-5 * s.exact_volume_mm3()) << s.name();
    EXPECT_NEAR(m.area_extrapolated_mm2, s.exact_area_mm2(), 2e-5 * s.exact_area_mm2()) << s.name();
    // and the unextrapolated values really are O(h^2) below: the extrapolation is doing work
    EXPECT_LT(m.volume_mm3, m.volume_half_mm3) << s.name();
  }
}

TEST(Shape, ClosestPointIsOnTheSurfaceAndDistanceIsExact) {
  for (const Shape& s : exact_shapes()) {
    std::mt19937_64 rng(7);
    const Eigen::AlignedBox3d box = s.bounding_box_lps();
    std::uniform_real_distribution<double> u(-0.3, 1.3);
    for (int t = 0; t < 2000; ++t) {
      const Vec3 p = box.min() + box.sizes().cwiseProduct(Vec3{u(rng), u(rng), u(rng)});
      const Vec3 c = s.closest_point(p);
      const double d = s.signed_distance_mm(p);
      EXPECT_NEAR(std::abs(d), (p - c).norm(), 1e-9) << s.name();
      EXPECT_NEAR(s.signed_distance_mm(c), 0.0, 1e-9) << s.name();
      EXPECT_EQ(s.inside(p), d < 0.0) << s.name();
      const double bound = s.distance_bound_mm(p);
      EXPECT_LE(std::abs(bound), std::abs(d) + 1e-9) << s.name();
      if (std::abs(d) > 1e-6) {
        EXPECT_EQ(bound < 0.0, d < 0.0) << s.name();
      }
    }
  }
}

// Global minimality of the ellipsoid foot point: no point of a dense parametric sampling
// of the surface is nearer than the returned one.
TEST(Shape, EllipsoidDistanceIsTheGlobalMinimum) {
  const Shape e = Shape::ellipsoid(12.0, 9.0, 6.0);
  std::vector<Vec3> surface;
  for (int i = 0; i <= 200; ++i)
    for (int j = 0; j < 400; ++j) {
      const double th = kPi * i / 200.0, ph = 2.0 * kPi * j / 400.0;
      surface.emplace_back(12.0 * std::sin(th) * std::cos(ph), 9.0 * std::sin(th) * std::sin(ph), 6.0 * std::cos(th));
    }
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-15.0, 15.0);
  for (int t = 0; t < 60; ++t) {
    const Vec3 p{u(rng), u(rng) * 0.8, u(rng) * 0.6};
    const Vec3 c = e.closest_point(p);
    const Vec3 cn = c.cwiseQuotient(Vec3(12.0, 9.0, 6.0));
    EXPECT_NEAR(cn.squaredNorm(), 1.0, 1e-12);
    double best = 1e300;
    for (const Vec3& s : surface) best = std::min(best, (p - s).norm());
    EXPECT_LE((p - c).norm(), best + 1e-12);
    EXPECT_GT((p - c).norm(), best - 0.1);  // sampling step bounds the gap
    // Points on the axes and the medial disc are handled too (degenerate branches).
  }
  for (const Vec3& p : {Vec3(0, 0, 0), Vec3(3, 0, 0), Vec3(0, 2, 0), Vec3(0, 0, 1), Vec3(20, 0, 0), Vec3(2, 1, 0)}) {
    const Vec3 c = e.closest_point(p);
    EXPECT_NEAR(c.cwiseQuotient(Vec3(12.0, 9.0, 6.0)).squaredNorm(), 1.0, 1e-12) << p.transpose();
    double best = 1e300;
    for (const Vec3& s : surface) best = std::min(best, (p - s).norm());
    EXPECT_LE((p - c).norm(), best + 1e-12) << p.transpose();
  }
}

// normal() is the unit gradient of the signed distance: compare with central differences.
TEST(Shape, NormalMatchesFiniteDifferencesOfTheDistance) {
  std::vector<Shape> shapes = exact_shapes();
  shapes.pop_back();  // ellipsoid separately below (same check)
  shapes.push_back(posed(Shape::ellipsoid(12.0, 9.0, 6.0)));
  for (const Shape& s : shapes) {
    const double max_in = s.kind() == ShapeKind::capsule ? 1.0 : 1.5;
    for (const Vec3& p : near_surface_points(s, 300, max_in, 2.0, 11)) {
      const double h = 1e-5;
      Vec3 g;
      for (int a = 0; a < 3; ++a) {
        Vec3 pp = p, pm = p;
        pp[a] += h;
        pm[a] -= h;
        g[a] = (s.signed_distance_mm(pp) - s.signed_distance_mm(pm)) / (2.0 * h);
      }
      if (s.kind() == ShapeKind::cylinder) {
        // Skip the rims and the inside medial surface where the distance is not smooth.
        const Vec3 q = s.to_local(p);
        const double rho = std::hypot(q.x(), q.y());
        if (std::abs(std::abs(q.z()) - 8.0) < 0.05 || std::abs(rho - 5.0) < 0.05) continue;
        if (std::abs((5.0 - rho) - (8.0 - std::abs(q.z()))) < 0.05) continue;
      }
      const Vec3 n = s.normal(p);
      EXPECT_NEAR(n.norm(), 1.0, 1e-12);
      EXPECT_LT((g - n).norm(), 1e-5) << s.name() << " at " << p.transpose();
    }
  }
}

TEST(Vertebra, IsOnePieceWithExactlyOneHole) {
  const DigitalTopology t = digital_topology(Shape::vertebra(), 0.25);
  EXPECT_EQ(t.components, 1);
  EXPECT_EQ(t.cavities, 0);
  EXPECT_EQ(t.euler_characteristic, 0);
  EXPECT_EQ(t.genus, 1);
  // The same check sees the torus hole and the sphere's lack of one.
  EXPECT_EQ(digital_topology(Shape::torus(12.0, 4.0), 0.4).genus, 1);
  EXPECT_EQ(digital_topology(Shape::sphere(5.0), 0.4).genus, 0);
}

TEST(Vertebra, HasPartsThinnerThanTwoMillimetres) {
  const Shape v = Shape::vertebra();
  // Middle of the right transverse process (segment (7, 19.5, 0.5) -> (21, 23, 2.5), r 0.95).
  const Vec3 a(7.0, 19.5, 0.5), b(21.0, 23.0, 2.5);
  const Vec3 mid = a + 0.6 * (b - a);
  EXPECT_TRUE(v.inside(mid));
  const Vec3 across = (b - a).cross(Vec3(0, 0, 1)).normalized();
  EXPECT_FALSE(v.inside(mid + 1.0 * across));
  EXPECT_FALSE(v.inside(mid - 1.0 * across));
  // Full thickness through the centre line, measured along the surface normal: < 2 mm.
  const Vec3 top = v.closest_point(mid + 3.0 * across), bottom = v.closest_point(mid - 3.0 * across);
  EXPECT_LT((top - bottom).norm(), 2.0);
  EXPECT_GT((top - bottom).norm(), 1.8);
  // Spinous process plate: 1.8 mm thick in x.
  const Vec3 plate(0.0, 34.0, -3.5);
  EXPECT_TRUE(v.inside(plate));
  EXPECT_FALSE(v.inside(plate + Vec3(1.0, 0, 0)));
  // The vertebral foramen is empty: its centre and a vertical line through it are outside.
  for (double z = -10.0; z <= 10.0; z += 0.5) EXPECT_FALSE(v.inside(Vec3(0.0, 18.0, z))) << z;
  // Size: about 44 mm across.
  const Eigen::AlignedBox3d box = v.bounding_box_local();
  EXPECT_GT(box.sizes().x(), 40.0);
  EXPECT_LT(box.sizes().x(), 50.0);
}

TEST(Vertebra, ClosestPointIsAFootPointToHighAccuracy) {
  const Shape v = posed(Shape::vertebra());
  std::mt19937_64 rng(5);
  const Eigen::AlignedBox3d box = v.bounding_box_lps();
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int tested = 0;
  while (tested < 150) {
    const Vec3 p0 = box.min() + box.sizes().cwiseProduct(Vec3{u(rng), u(rng), u(rng)});
    const double f = v.distance_bound_mm(p0);
    if (std::abs(f) > 1.5) continue;  // near the surface, as mesh vertices are
    ++tested;
    const Vec3 c = v.closest_point(p0);
    EXPECT_LT(std::abs(v.distance_bound_mm(c)), 1e-10);  // on the surface
    const Vec3 n = v.normal(c);
    const Vec3 d = p0 - c;
    // Along the normal: a foot point. |p0 - c| is stationary there, so a tangential offset e
    // changes it by only e^2 / 2R: below double rounding for e < ~1e-7 mm, where the descent
    // (which accepts only steps that do not lengthen |p0 - c|) stops; gcc's build lands below
    // 1e-8, clang's (sanitizer build) at 5e-8. Either is far below any distance measured.
    EXPECT_LT((d - d.dot(n) * n).norm(), 2e-7);
    // no nearer surface point among the foot points of nearby probes
    const double dist = d.norm();
    EXPECT_LE(std::abs(f), dist + 1e-9);  // the field is a distance bound
    for (int k = 0; k < 6; ++k) {
      Vec3 probe = c;
      probe[k / 2] += (k % 2 ? 0.3 : -0.3);
      const Vec3 other = v.closest_point(probe);
      EXPECT_GE((p0 - other).norm(), dist - 1e-9);
    }
    EXPECT_NEAR(std::abs(v.signed_distance_mm(p0)), dist, 1e-12);
    EXPECT_EQ(v.signed_distance_mm(p0) < 0.0, v.inside(p0));
  }
}

TEST(Vertebra, ReferenceMeasuresAgreeWithACoarseRecomputation) {
  const Shape v = Shape::vertebra();
  ASSERT_GT(v.exact_volume_mm3(), 0.0);
  const SurfaceMeasure m = measure_surface(v, 0.3);
  // At steps 0.3 / 0.15 mm the extrapolated values were measured within 5e-6 of the
  // reference (from 0.1 / 0.05 mm); the unextrapolated ones are ~3e-4 (volume) off.
  EXPECT_NEAR(m.volume_extrapolated_mm3, v.exact_volume_mm3(), 1e-4 * v.exact_volume_mm3());
  EXPECT_NEAR(m.area_extrapolated_mm2, v.exact_area_mm2(), 1e-4 * v.exact_area_mm2());
  EXPECT_LT(m.closure_residual_mm2, 1e-6);  // closed, consistently oriented mesh
  // An independent estimate: the supersampled voxel occupancy of make_phantom() at 0.25 mm.
  PhantomParams p;
  p.shape = ShapeKind::vertebra;
  p.spacing_mm = {0.25, 0.25, 0.25};
  p.noise_hu = 0.0;
  p.supersample = 4;
  EXPECT_NEAR(make_phantom(p).report.occupied_volume_mm3, v.exact_volume_mm3(), 1e-4 * v.exact_volume_mm3());
  // Scale: volume ~ s^3, area ~ s^2.
  EXPECT_NEAR(Shape::vertebra(2.0).exact_volume_mm3(), 8.0 * v.exact_volume_mm3(), 1e-9 * v.exact_volume_mm3());
  EXPECT_NEAR(Shape::vertebra(2.0).exact_area_mm2(), 4.0 * v.exact_area_mm2(), 1e-9 * v.exact_area_mm2());
}

TEST(Shape, JsonRoundTripKeepsTheTruth) {
  std::vector<Shape> shapes = exact_shapes();
  shapes.push_back(posed(Shape::vertebra(0.8)));
  for (const Shape& s : shapes) {
    const nlohmann::json j = nlohmann::json::parse(s.to_json().dump());
    const Shape r = Shape::from_json(j);
    EXPECT_EQ(r.kind(), s.kind());
    EXPECT_EQ(j.at("genus").get<int>(), s.genus());
    EXPECT_DOUBLE_EQ(j.at("exact_volume_mm3").get<double>(), s.exact_volume_mm3());
    for (const Vec3& p : {Vec3(1, 2, 3), Vec3(-4, 7, 10), Vec3(5, -3, 12)})
      EXPECT_NEAR(r.distance_bound_mm(p), s.distance_bound_mm(p), 1e-12) << s.name();
  }
  EXPECT_THROW(Shape::from_json(nlohmann::json{{"shape", "sphere"}}), InvalidInput);
  EXPECT_THROW(Shape::from_json(nlohmann::json{{"shape", "cube"}, {"dims", {}}, {"pose", {}}}), InvalidInput);
}

// --- volumes -------------------------------------------------------------------------------

double occupied_volume(const PhantomResult& r, const PhantomParams& p) {
  const Grid& g = r.volume.grid;
  double sum = 0.0;
  for (float v : r.volume.values) sum += (v - p.tissue_hu) / (p.bone_hu - p.tissue_hu);
  return sum * g.spacing_x_mm * g.spacing_y_mm * p.spacing_mm[2];
}

TEST(MakePhantom, PartialVolumeMatchesTheExactVolume) {
  for (ShapeKind kind : {ShapeKind::sphere, ShapeKind::torus, ShapeKind::ellipsoid, ShapeKind::capsule}) {
    PhantomParams p;
    p.shape = kind;
    p.noise_hu = 0.0;
    p.rotate_deg = 23.0;
    p.seed = 4;
    const PhantomResult r = make_phantom(p);
    const double exact = r.truth.exact_volume_mm3();
    EXPECT_NEAR(occupied_volume(r, p), exact, 2e-3 * exact) << to_string(kind);
    EXPECT_NEAR(r.report.occupied_volume_mm3, occupied_volume(r, p), 1e-3 * exact);
    EXPECT_GT(r.report.voxels_partial, 0u);
    // Voxels far inside are pure bone, far outside pure tissue.
    const Grid& g = r.volume.grid;
    for (std::size_t idx = 0; idx < r.volume.values.size(); idx += 97) {
      const int i = static_cast<int>(idx % static_cast<std::size_t>(g.nx));
      const int j = static_cast<int>((idx / static_cast<std::size_t>(g.nx)) % static_cast<std::size_t>(g.ny));
      const int k = static_cast<int>(idx / (static_cast<std::size_t>(g.nx) * g.ny));
      const double d = r.truth.signed_distance_mm(g.to_lps(g.grid_mm(i, j, k)));
      if (d < -0.6) {
        EXPECT_FLOAT_EQ(r.volume.values[idx], 1200.0f);
      }
      if (d > 0.6) {
        EXPECT_FLOAT_EQ(r.volume.values[idx], 40.0f);
      }
    }
  }
}

TEST(MakePhantom, ThickSlicesAndVertebraKeepTheVolume) {
  PhantomParams p;
  p.shape = ShapeKind::vertebra;
  p.noise_hu = 0.0;
  p.rotate_deg = 15.0;
  const PhantomResult r = make_phantom(p);
  const double exact = r.truth.exact_volume_mm3();
  EXPECT_NEAR(occupied_volume(r, p), exact, 2e-3 * exact);
  EXPECT_LT(r.report.voxels, 3'000'000u);  // realistic size at 0.352 x 0.352 x 1.0
  // Slices twice as thick as their spacing still integrate to the volume (slab average).
  PhantomParams q;
  q.shape = ShapeKind::torus;
  q.noise_hu = 0.0;
  q.spacing_mm = {0.5, 0.5, 1.0};
  q.slice_thickness_mm = 2.0;
  const PhantomResult rt = make_phantom(q);
  EXPECT_NEAR(occupied_volume(rt, q), rt.truth.exact_volume_mm3(), 2e-3 * rt.truth.exact_volume_mm3());
  EXPECT_EQ(rt.report.slice_thickness_mm, 2.0);
}

TEST(MakePhantom, SameSeedSameBytesOtherSeedOtherPose) {
  PhantomParams p;
  p.shape = ShapeKind::torus;
  p.spacing_mm = {0.5, 0.5, 1.0};
  p.seed = 42;
  const PhantomResult a = make_phantom(p), b = make_phantom(p);
  ASSERT_EQ(a.volume.values.size(), b.volume.values.size());
  EXPECT_EQ(0, std::memcmp(a.volume.values.data(), b.volume.values.data(), a.volume.values.size() * sizeof(float)));
  EXPECT_EQ(a.truth.rotation(), b.truth.rotation());
  {
    // Same bytes with one thread (noise streams are per slice, not per thread).
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    const PhantomResult serial = make_phantom(p);
    EXPECT_EQ(0, std::memcmp(a.volume.values.data(), serial.volume.values.data(), a.volume.values.size() * sizeof(float)));
  }
  p.seed = 43;
  const PhantomResult c = make_phantom(p);
  EXPECT_GT((c.truth.rotation() - a.truth.rotation()).norm(), 1e-3);
}

TEST(MakePhantom, RotationIsReallyApplied) {
  PhantomParams p;
  p.shape = ShapeKind::torus;
  p.noise_hu = 0.0;
  p.rotate_deg = 30.0;
  p.seed = 9;
  p.spacing_mm = {0.5, 0.5, 0.5};
  const PhantomResult r = make_phantom(p);
  EXPECT_NEAR(r.report.rotation_angle_deg, 30.0, 1e-9);
  // Symmetry axis of the bone distribution (the eigenvector of the inertia tensor with the
  // largest moment, for a flat torus) must be the rotated local z, 30 degrees off the grid z.
  const Grid& g = r.volume.grid;
  double mass = 0.0;
  Vec3 centre = Vec3::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const double w = (r.volume.at(i, j, k) - p.tissue_hu) / (p.bone_hu - p.tissue_hu);
        if (w <= 0.0) continue;
        const Vec3 x = g.to_lps(g.grid_mm(i, j, k));
        mass += w;
        centre += w * x;
        second += w * x * x.transpose();
      }
  centre /= mass;
  const Eigen::Matrix3d cov = second / mass - centre * centre.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  const Vec3 axis = es.eigenvectors().col(0);  // smallest spread = the torus axis
  const Vec3 expected = r.truth.rotation().col(2);
  EXPECT_GT(std::abs(axis.dot(expected)), std::cos(0.5 * kPi / 180.0));
  EXPECT_NEAR(std::acos(std::abs(axis.z())) * 180.0 / kPi, std::acos(std::abs(expected.z())) * 180.0 / kPi, 0.5);
  EXPECT_LT((centre - r.truth.translation_lps_mm()).norm(), 0.05);
}

TEST(MakePhantom, NoiseAndPsf) {
  PhantomParams p = realistic_imaging();
  p.shape = ShapeKind::sphere;
  p.dims.radius_mm = 5.0;
  p.spacing_mm = {0.5, 0.5, 1.0};
  p.margin_mm = 8.0;
  const PhantomResult r = make_phantom(p);
  // Noise: std. dev. in the empty corner region (first 3 slices) is the requested 60 HU.
  const Grid& g = r.volume.grid;
  double s1 = 0.0, s2 = 0.0;
  std::size_t cnt = 0;
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const double v = r.volume.at(i, j, k) - p.tissue_hu;
        s1 += v;
        s2 += v * v;
        ++cnt;
      }
  const double mean = s1 / cnt, sd = std::sqrt(s2 / cnt - mean * mean);
  EXPECT_NEAR(sd, 60.0, 2.0);
  EXPECT_NEAR(mean, 0.0, 3.0 * 60.0 / std::sqrt(static_cast<double>(cnt)) + 0.5);
  // PSF without noise: blurs (the centre is still bone, the surface voxels are smoothed),
  // and keeps the total (the sphere is far from the borders).
  PhantomParams q = p;
  q.noise_hu = 0.0;
  const PhantomResult blurred = make_phantom(q);
  q.psf_sigma_mm = 0.0;
  const PhantomResult sharp = make_phantom(q);
  // The PSF keeps the sub-cells' total (the kernel's integral is 1 and its periodisation over a
  // voxel's step is flat); each voxelisation is within its partial-volume error of the truth.
  EXPECT_NEAR(occupied_volume(blurred, q), blurred.report.occupied_volume_mm3, 1e-6 * sharp.truth.exact_volume_mm3());
  EXPECT_NEAR(occupied_volume(blurred, q), sharp.truth.exact_volume_mm3(), 5e-4 * sharp.truth.exact_volume_mm3());
  EXPECT_NEAR(occupied_volume(sharp, q), sharp.truth.exact_volume_mm3(), 5e-4 * sharp.truth.exact_volume_mm3());
  double diff = 0.0;
  for (std::size_t i = 0; i < sharp.volume.values.size(); ++i)
    diff = std::max(diff, std::abs(double(blurred.volume.values[i]) - sharp.volume.values[i]));
  EXPECT_GT(diff, 100.0);
}

// The PSF is imaged in the continuous domain: across a flat cap (a cylinder's, unrotated, so the
// cap is a slice plane) the slices' values follow the closed form of a half-space seen through a
// slice box of 1 mm convolved with a Gaussian of 0.5 mm, C(u) = (s/w) [Psi((u + w/2)/s) -
// Psi((u - w/2)/s)], Psi(x) = x Phi(x) + phi(x), u the cap's height above the slice's centre. A
// discrete Gaussian on the 1 mm slices (what the phantom did before, a 3-tap filter) is off by up to
// 0.019 of the contrast there. The cap lies on a boundary of the sub-cells' sample lattice (slices
// at half millimetres, sub-cells of 1/6 mm), where the partial-volume midpoint rule is exact, so
// that the comparison sees the kernel alone.
TEST(MakePhantom, PsfAcrossSlicesIsTheContinuousKernel) {
  PhantomParams p;
  p.shape = ShapeKind::cylinder;
  p.dims.radius_mm = 8.0;
  const double cap_mm = 6.5 - 1.0 / 6.0;
  p.dims.half_length_mm = cap_mm;
  p.rotate_deg = 0.0;
  p.noise_hu = 0.0;
  p.psf_sigma_mm = 0.5;
  p.spacing_mm = {0.352, 0.352, 1.0};
  const PhantomResult r = make_phantom(p);
  const Grid& g = r.volume.grid;
  const double s = 0.5, w = 1.0;
  const auto psi = [](double x) { return x * 0.5 * std::erfc(-x / std::sqrt(2.0)) + std::exp(-0.5 * x * x) / std::sqrt(2.0 * M_PI); };
  const auto closed_form = [&](double u) { return s / w * (psi((u + 0.5 * w) / s) - psi((u - 0.5 * w) / s)); };
  // The column nearest the axis (8 mm from the rim: the in-plane kernel sees a flat cap).
  const Eigen::Vector3d axis_grid = g.to_grid(Eigen::Vector3d::Zero());
  const int i = static_cast<int>(std::lround(axis_grid.x() / g.spacing_x_mm));
  const int j = static_cast<int>(std::lround(axis_grid.y() / g.spacing_y_mm));
  double worst = 0.0, worst_discrete = 0.0;
  int checked = 0;
  for (int k = 0; k < g.nz; ++k) {
    const double z = g.to_lps(g.grid_mm(i, j, k)).z();
    const double u = cap_mm - std::abs(z);  // the nearer cap
    if (std::abs(u) > 2.0) continue;
    const double fraction = (r.volume.at(i, j, k) - p.tissue_hu) / (p.bone_hu - p.tissue_hu);
    worst = std::max(worst, std::abs(fraction - closed_form(u)));
    // The 3-tap discrete Gaussian on the box-integrated slices, for the premise.
    const auto box = [&](double uu) { return std::clamp(uu + 0.5, 0.0, 1.0); };
    const double e1 = std::exp(-2.0), e2 = std::exp(-8.0), norm = 1.0 + 2.0 * e1 + 2.0 * e2;
    const double discrete = (box(u) + e1 * (box(u - 1.0) + box(u + 1.0)) + e2 * (box(u - 2.0) + box(u + 2.0))) / norm;
    worst_discrete = std::max(worst_discrete, std::abs(discrete - closed_form(u)));
    ++checked;
  }
  EXPECT_GE(checked, 6);
  EXPECT_LT(worst, 2e-3);
  EXPECT_GT(worst_discrete, 0.015);
  EXPECT_EQ(r.report.psf_subcells, (std::array<int, 3>{3, 3, 6}));
}

TEST(MakePhantom, FixedDimsCentreTheShapeAndRefuseTooSmallGrids) {
  PhantomParams p;
  p.shape = ShapeKind::sphere;
  p.noise_hu = 0.0;
  p.dims_vox = {120, 100, 40};
  p.center_lps_mm = Vec3(10.0, -20.0, 30.0);
  const PhantomResult r = make_phantom(p);
  EXPECT_EQ(r.volume.grid.nx, 120);
  EXPECT_EQ(r.volume.grid.nz, 40);
  const Vec3 mid = r.volume.grid.to_lps(r.volume.grid.grid_mm(0, 0, 0)) +
                   0.5 * Vec3(119 * 0.352, 99 * 0.352, 39 * 1.0);
  EXPECT_LT((mid - p.center_lps_mm).norm(), 1e-9);
  EXPECT_NEAR(occupied_volume(r, p), r.truth.exact_volume_mm3(), 2e-3 * r.truth.exact_volume_mm3());
  p.dims_vox = {40, 40, 10};
  EXPECT_THROW(make_phantom(p), InvalidParameter);
  p.dims_vox = {0, 0, 0};
  p.max_voxels = 1000;
  EXPECT_THROW(make_phantom(p), InvalidParameter);
}

TEST(MakePhantom, TruthJsonDescribesTheVolume) {
  PhantomParams p;
  p.shape = ShapeKind::ellipsoid;
  p.spacing_mm = {0.5, 0.5, 1.0};
  const PhantomResult r = make_phantom(p);
  const nlohmann::json j = nlohmann::json::parse(truth_to_json(r, p).dump());
  EXPECT_EQ(j.at("truth").at("shape"), "ellipsoid");
  EXPECT_EQ(j.at("grid").at("dims_vox").at(0).get<int>(), r.volume.grid.nx);
  EXPECT_EQ(j.at("imaging").at("noise_hu").get<double>(), 20.0);
  const Shape s = shape_from_json(j);
  const Vec3 q(1.0, 2.0, -1.0);
  EXPECT_NEAR(s.signed_distance_mm(q), r.truth.signed_distance_mm(q), 1e-12);
  EXPECT_NEAR(j.at("truth").at("pose").at("angle_deg").get<double>(), 10.0, 1e-9);
}


// --- the command ----------------------------------------------------------------------------

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

TEST(PhantomCommand, WritesTheVolumeAndTheTruthBesideIt) {
  if (!std::filesystem::exists(test::ctmesh_exe())) GTEST_SKIP() << "ctmesh executable not built";
  const std::filesystem::path dir = test::scratch_dir();
  const std::string exe = test::ctmesh_exe().string();
  std::string out;
  const std::string args = " phantom --shape torus --spacing 0.5,0.5,1.0 --noise-hu 20 --rotate-deg 10 --seed 7 --quiet -o ";
  ASSERT_EQ(test::run_command(exe + args + (dir / "a.nrrd").string(), &out), 0) << out;
  ASSERT_EQ(test::run_command(exe + args + (dir / "b.nrrd").string(), &out), 0) << out;
  ASSERT_TRUE(std::filesystem::exists(dir / "a.json"));
  EXPECT_EQ(slurp(dir / "a.nrrd"), slurp(dir / "b.nrrd"));  // deterministic bytes
  const nlohmann::json truth = nlohmann::json::parse(slurp(dir / "a.json"));
  const Shape shape = shape_from_json(truth);
  EXPECT_EQ(shape.kind(), ShapeKind::torus);
  EXPECT_EQ(truth.at("truth").at("genus").get<int>(), 1);
  // The volume read back has the grid of the truth file, and its voxel sum the exact volume.
  const io::ReadVolumeResult r = io::read_volume(dir / "a.nrrd");
  const Grid& g = r.volume.grid;
  EXPECT_EQ(g.nx, truth.at("grid").at("dims_vox").at(0).get<int>());
  EXPECT_NEAR(g.origin_lps_mm.x(), truth.at("grid").at("origin_lps_mm").at(0).get<double>(), 1e-6);
  double sum = 0.0;
  for (float v : r.volume.values) sum += (v - 40.0) / (1200.0 - 40.0);
  EXPECT_NEAR(sum * 0.5 * 0.5 * 1.0, shape.exact_volume_mm3(), 5e-3 * shape.exact_volume_mm3());  // noise 20 HU
  // Voxels well inside the truth are bone in the file (frame conventions agree).
  int checked = 0;
  for (int k = 0; k < g.nz; k += 3)
    for (int j = 0; j < g.ny; j += 7)
      for (int i = 0; i < g.nx; i += 7) {
        const double d = shape.signed_distance_mm(g.to_lps(g.grid_mm(i, j, k)));
        if (d < -1.0) {
          EXPECT_GT(r.volume.at(i, j, k), 1000.0f);
          ++checked;
        }
        if (d > 1.0) {
          EXPECT_LT(r.volume.at(i, j, k), 200.0f);
        }
      }
  EXPECT_GT(checked, 20);
}

// A small many-part phantom: 12 vertebrae in a 200 x 200 x 80 grid at 0.5 mm, 1 mm slices.
ManyPartsParams small_many_parts() {
  ManyPartsParams mp;
  mp.base.spacing_mm = {0.5, 0.5, 1.0};
  mp.base.dims_vox = {200, 200, 80};
  mp.base.supersample = 2;
  mp.base.noise_hu = 0.0;
  mp.base.seed = 5;
  mp.parts = 12;
  return mp;
}

// ---- Vault (spherical-cap shell, rounded rim) ------------------------------------------------

// Distance from q (local frame) to the mid cap {m u : angle(u, z) <= a} by brute force: a
// (theta, phi) grid over the cap, refined three times around the best sample. Shares nothing
// with the closed form but the definition.
double brute_cap_distance(const Vec3& q, double m, double a_rad) {
  auto at = [&](double t, double ph) {
    return (q - m * Vec3(std::sin(t) * std::cos(ph), std::sin(t) * std::sin(ph), std::cos(t))).norm();
  };
  double best = 1e300, bt = 0.0, bp = 0.0;
  const int nt = 240, np = 480;
  for (int i = 0; i <= nt; ++i)
    for (int j = 0; j < np; ++j) {
      const double t = a_rad * i / nt, ph = 2.0 * kPi * j / np, d = at(t, ph);
      if (d < best) { best = d; bt = t; bp = ph; }
    }
  double st = a_rad / nt, sp = 2.0 * kPi / np;
  for (int round = 0; round < 6; ++round) {
    const double ct = bt, cp = bp;
    for (int i = -20; i <= 20; ++i)
      for (int j = -20; j <= 20; ++j) {
        const double t = std::clamp(ct + st * i / 10.0, 0.0, a_rad), ph = cp + sp * j / 10.0, d = at(t, ph);
        if (d < best) { best = d; bt = t; bp = ph; }
      }
    st /= 10.0;
    sp /= 10.0;
  }
  return best;
}

TEST(Vault, SignedDistanceClosestPointAndNormalAgreeWithBruteForce) {
  const double outer = 90.0, thick = 5.0, half_angle = 60.0;
  const Shape s = posed(Shape::vault(outer, thick, half_angle));
  const double m = outer - 0.5 * thick, h = 0.5 * thick, a = half_angle * kPi / 180.0;
  std::vector<Vec3> pts = near_surface_points(s, 150, 2.4, 6.0, 11);
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Eigen::AlignedBox3d box = s.bounding_box_lps();
  for (int i = 0; i < 100; ++i) pts.push_back(box.min() + box.sizes().cwiseProduct(Vec3{u(rng), u(rng), u(rng)}));
  int inside_count = 0, rim_count = 0;
  for (const Vec3& p : pts) {
    const Vec3 q = s.to_local(p);
    const double dc = brute_cap_distance(q, m, a);
    const double sd = s.signed_distance_mm(p);
    ASSERT_NEAR(sd, dc - h, 1e-6) << q.transpose();
    inside_count += sd < 0.0;
    rim_count += std::acos(std::clamp(q.z() / q.norm(), -1.0, 1.0)) > a;
    const Vec3 c = s.closest_point(p);
    EXPECT_NEAR((p - c).norm(), std::abs(sd), 1e-9);
    EXPECT_NEAR(s.signed_distance_mm(c), 0.0, 1e-9);
    if (std::abs(sd) > 1e-3) {
      const Vec3 n = s.normal(p);
      EXPECT_LT((n - (sd > 0 ? 1.0 : -1.0) * (p - c).normalized()).norm(), 1e-9);
    }
  }
  EXPECT_GT(inside_count, 30);  // the sample covers both sides and the rim
  EXPECT_GT(rim_count, 10);
  EXPECT_TRUE(s.bounding_box_lps().contains(s.closest_point(s.to_lps(Vec3(0, 0, 200)))));
}

TEST(Vault, MeasuresMatchTheNumericalSurfaceAndTheVoxelSum) {
  // A smaller vault keeps the sampling grids small; the formulas do not depend on the size.
  const Shape s = posed(Shape::vault(30.0, 4.0, 60.0));
  EXPECT_EQ(s.genus(), 0);
  EXPECT_TRUE(s.has_closed_form_measures());
  const SurfaceMeasure m = measure_surface(s, 0.3);
  EXPECT_NEAR(m.volume_extrapolated_mm3, s.exact_volume_mm3(), 2e-4 * s.exact_volume_mm3());
  EXPECT_NEAR(m.area_extrapolated_mm2, s.exact_area_mm2(), 2e-4 * s.exact_area_mm2());
  const DigitalTopology topo = digital_topology(s, 0.3);
  EXPECT_EQ(topo.components, 1);
  EXPECT_EQ(topo.cavities, 0);
  EXPECT_EQ(topo.genus, 0);
  // Shell plus rim by hand for these dimensions: m = 28, h = 2.
  const double shell = 2.0 * kPi * 0.5 * (30.0 * 30.0 * 30.0 - 26.0 * 26.0 * 26.0) / 3.0;
  const double rim = 0.5 * kPi * 4.0 * 2.0 * kPi * (28.0 * std::sqrt(3.0) / 2.0 + 8.0 / (3.0 * kPi) * 0.5);
  EXPECT_NEAR(s.exact_volume_mm3(), shell + rim, 1e-9 * (shell + rim));

  PhantomParams p;
  p.shape = ShapeKind::vault;
  p.dims.outer_radius_mm = 30.0;
  p.dims.thickness_mm = 4.0;
  p.spacing_mm = {0.5, 0.5, 3.0};
  p.noise_hu = 0.0;
  p.tilt_deg = 30.0;
  const PhantomResult r = make_phantom(p);
  const double exact = r.truth.exact_volume_mm3();
  EXPECT_NEAR(r.report.occupied_volume_mm3, exact, 2e-3 * exact);
  EXPECT_NEAR(occupied_volume(r, p), exact, 2e-3 * exact);
}

TEST(Vault, TiltIsTheAngleBetweenTheAxisAndTheSliceNormal) {
  for (double tilt : {0.0, 30.0, 60.0, 90.0}) {
    PhantomParams p;
    p.shape = ShapeKind::vault;
    p.tilt_deg = tilt;
    p.seed = 7;
    const Shape s = posed_shape(p);
    EXPECT_NEAR(std::acos(std::clamp(s.rotation().col(2).z(), -1.0, 1.0)) * 180.0 / kPi, tilt, 1e-9);
    EXPECT_NEAR(s.rotation().col(0).x(), 1.0, 1e-12);  // about LPS x
  }
  PhantomParams bad;
  bad.tilt_deg = 181.0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  EXPECT_THROW(Shape::vault(5.0, 5.0, 60.0), InvalidParameter);
  EXPECT_THROW(Shape::vault(90.0, 5.0, 0.0), InvalidParameter);
  // The tilt goes to the truth JSON only when given, and the shape round-trips.
  PhantomParams v;
  v.shape = ShapeKind::vault;
  v.tilt_deg = 60.0;
  const nlohmann::json j = truth_to_json(posed_shape(v), v);
  EXPECT_EQ(j.at("imaging").at("tilt_deg").get<double>(), 60.0);
  EXPECT_FALSE(truth_to_json(posed_shape(PhantomParams{}), PhantomParams{}).at("imaging").contains("tilt_deg"));
  const Shape back = shape_from_json(j);
  EXPECT_EQ(back.kind(), ShapeKind::vault);
  EXPECT_EQ(back.dims().half_angle_deg, 60.0);
  EXPECT_NEAR(back.exact_volume_mm3(), posed_shape(v).exact_volume_mm3(), 1e-9);
}

TEST(ManyPartsParams, DefaultsMatchTheHeader) {
  const ManyPartsParams mp;
  EXPECT_EQ(mp.parts, 45);
  EXPECT_EQ(mp.scale, 0.0);
  EXPECT_EQ(mp.gap_mm, 2.0);
  EXPECT_EQ(mp.base.shape, ShapeKind::vertebra);
  EXPECT_EQ(mp.base.spacing_mm, (std::array<double, 3>{0.352, 0.352, 0.5}));
  EXPECT_EQ(mp.base.dims_vox, (std::array<int, 3>{512, 512, 300}));
  EXPECT_EQ(mp.base.margin_mm, 2.0);
  EXPECT_NO_THROW(mp.validate());
  ManyPartsParams bad = mp;
  bad.parts = 0;
  test::expect_invalid_field(bad, "parts");
  bad = mp;
  bad.gap_mm = 0.4;  // below the 0.5 mm slice
  test::expect_invalid_field(bad, "gap_mm");
  bad = mp;
  bad.base.psf_sigma_mm = 0.5;
  test::expect_invalid_field(bad, "psf_sigma_mm");
  bad = mp;
  bad.base.dims_vox = {0, 0, 0};
  test::expect_invalid_field(bad, "dims_vox");
  bad = mp;
  bad.base.shape = ShapeKind::sphere;
  bad.scale = 2.0;
  test::expect_invalid_field(bad, "scale");
}

TEST(ManyParts, PartsAreDisjointInsideTheGridAndTheVoxelSumIsTheirVolume) {
  const ManyPartsParams mp = small_many_parts();
  const ManyPartsResult r = make_many_part_phantom(mp);
  ASSERT_EQ(r.parts.size(), 12u);
  const Grid& g = r.volume.grid;
  const Vec3 lo = g.origin_lps_mm, hi = g.to_lps(g.grid_mm(g.nx - 1, g.ny - 1, g.nz - 1));
  double exact = 0.0;
  for (std::size_t a = 0; a < r.parts.size(); ++a) {
    const Eigen::AlignedBox3d box = r.parts[a].bounding_box_lps();
    EXPECT_TRUE((box.min().array() >= lo.array()).all() && (box.max().array() <= hi.array()).all()) << "part " << a;
    EXPECT_NEAR(r.parts[a].dims().scale, r.report.scale, 0.0);
    exact += r.parts[a].exact_volume_mm3();
    for (std::size_t b = a + 1; b < r.parts.size(); ++b) {
      // Separated by at least the gap along some axis.
      const Eigen::AlignedBox3d other = r.parts[b].bounding_box_lps();
      double sep = -1e300;
      for (int ax = 0; ax < 3; ++ax)
        sep = std::max({sep, other.min()[ax] - box.max()[ax], box.min()[ax] - other.max()[ax]});
      EXPECT_GE(sep, mp.gap_mm - 1e-9) << "parts " << a << " and " << b;
    }
  }
  EXPECT_GT(r.report.scale, 0.3);
  EXPECT_NEAR(r.report.phantom.exact_volume_mm3, exact, 1e-9 * exact);
  // Without noise the voxels are tissue + (bone - tissue) x occupancy: their sum is the union's volume.
  double sum = 0.0;
  for (float v : r.volume.values) sum += (v - mp.base.tissue_hu) / (mp.base.bone_hu - mp.base.tissue_hu);
  const double voxel_mm3 = 0.5 * 0.5 * 1.0;
  EXPECT_NEAR(sum * voxel_mm3, exact, 1e-3 * exact);
  EXPECT_NEAR(r.report.phantom.occupied_volume_mm3, sum * voxel_mm3, 1e-6 * exact);
  // Every part is where its truth says: inside points are bone, points 1 mm outside are tissue.
  for (const Shape& s : r.parts) {
    const Vec3 c = s.to_lps(Vec3(0.0, 0.0, 0.0));  // the body's centre
    const Vec3 gp = g.to_grid(c);
    const int i = static_cast<int>(std::lround(gp.x() / 0.5)), j = static_cast<int>(std::lround(gp.y() / 0.5)),
              k = static_cast<int>(std::lround(gp.z() / 1.0));
    EXPECT_GT(r.volume.at(i, j, k), 1100.0f);
  }
}

TEST(ManyParts, DeterministicAcrossThreadCountsAndTheTruthRoundTrips) {
  const ManyPartsParams mp = small_many_parts();
  const ManyPartsResult a = make_many_part_phantom(mp);
  ManyPartsResult b;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    b = make_many_part_phantom(mp);
  }
  ASSERT_EQ(a.volume.values.size(), b.volume.values.size());
  EXPECT_EQ(std::memcmp(a.volume.values.data(), b.volume.values.data(), a.volume.values.size() * sizeof(float)), 0);
  const nlohmann::json j = truth_to_json(a, mp);
  EXPECT_EQ(j.at("components").get<int>(), 12);
  EXPECT_EQ(j.at("genus").get<int>(), 12);
  EXPECT_FALSE(j.contains("truth"));
  EXPECT_THROW(shape_from_json(j), InvalidInput);  // one part is not the whole
  const std::vector<Shape> back = parts_from_json(nlohmann::json::parse(j.dump()));
  ASSERT_EQ(back.size(), a.parts.size());
  double area = 0.0;
  for (std::size_t p = 0; p < back.size(); ++p) {
    area += a.parts[p].exact_area_mm2();
    EXPECT_LT((back[p].translation_lps_mm() - a.parts[p].translation_lps_mm()).norm(), 1e-12);
  }
  EXPECT_NEAR(j.at("exact_area_mm2").get<double>(), area, 1e-9 * area);
  // A different seed moves the parts; more parts than fit at a fixed scale are refused.
  ManyPartsParams other = mp;
  other.base.seed = 6;
  EXPECT_NE(make_many_part_phantom(other).parts[0].translation_lps_mm(), a.parts[0].translation_lps_mm());
  ManyPartsParams crowded = mp;
  crowded.scale = 1.0;
  crowded.parts = 40;
  EXPECT_THROW(make_many_part_phantom(crowded), InvalidParameter);
}

TEST(PhantomCommand, PartsWritesEveryPartToTheTruth) {
  if (!std::filesystem::exists(test::ctmesh_exe())) GTEST_SKIP() << "ctmesh executable not built";
  const std::filesystem::path dir = test::scratch_dir();
  const std::string exe = test::ctmesh_exe().string();
  const std::string out_path = (dir / "parts.nrrd").string();
  std::string out;
  EXPECT_EQ(test::run_command(exe + " phantom --shape vertebra --parts 4 -o " + out_path, &out), 2) << out;
  EXPECT_NE(out.find("--dims"), std::string::npos) << out;
  EXPECT_EQ(test::run_command(exe + " phantom --shape sphere --parts 4 --scale 2 --dims 100,100,40 -o " + out_path, &out), 2) << out;
  ASSERT_EQ(test::run_command(exe + " phantom --shape vertebra --parts 4 --dims 160,160,50 --spacing 0.5,0.5,1.0 "
                                    "--supersample 1 --noise-hu 0 --quiet -o " + out_path, &out), 0) << out;
  std::ifstream in(dir / "parts.json");
  const nlohmann::json truth = nlohmann::json::parse(in);
  const std::vector<Shape> parts = parts_from_json(truth);
  ASSERT_EQ(parts.size(), 4u);
  double volume = 0.0;
  for (const Shape& p : parts) volume += p.exact_volume_mm3();
  EXPECT_NEAR(truth.at("exact_volume_mm3").get<double>(), volume, 1e-9 * volume);
  EXPECT_EQ(truth.at("components").get<int>(), 4);
  EXPECT_EQ(io::read_volume(out_path).volume.grid.nx, 160);
}

TEST(PhantomCommand, ExitCodes) {
  if (!std::filesystem::exists(test::ctmesh_exe())) GTEST_SKIP() << "ctmesh executable not built";
  const std::filesystem::path dir = test::scratch_dir();
  const std::string exe = test::ctmesh_exe().string();
  std::string out;
  EXPECT_EQ(test::run_command(exe + " phantom --shape cube -o " + (dir / "x.nrrd").string(), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " phantom --shape sphere -o " + (dir / "x.stl").string(), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " phantom --noise-hu -3 -o " + (dir / "x.nrrd").string(), &out), 2) << out;
  EXPECT_NE(out.find("noise_hu"), std::string::npos) << out;
  EXPECT_EQ(test::run_command(exe + " phantom --dims 10,10,10 -o " + (dir / "x.nrrd").string(), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " phantom --spacing 1,1,1 -o " + (dir / "no/such/dir/x.nrrd").string(), &out), 3) << out;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.nrrd"));
  EXPECT_FALSE(std::filesystem::exists(dir / "x.json"));
  for (const auto& e : std::filesystem::directory_iterator(dir))  // no temporaries left behind
    ADD_FAILURE() << "left behind: " << e.path();
  EXPECT_EQ(test::run_command(exe + " phantom --help", &out), 0);
  EXPECT_NE(out.find("--realistic"), std::string::npos);
}

}  // namespace
}  // namespace ctmesh::phantom
