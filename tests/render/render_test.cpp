// Tests of the software rasteriser and the SVG histogram (render/render.h): an icosphere renders as
// a disc of radius R × pixels_per_mm, background outside; its Lambert shading follows the analytic
// sphere normal; the camera conventions (anterior: patient's left on the image right, superior up)
// hold; the PNG decodes to the same pixels; the histogram SVG is well-formed XML (read back by an
// independent parser when python3 is present) with one bar per bin carrying its count.

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <regex>
#include <string>
#include <vector>

#include "support/params_check.h"
#include "core/errors.h"
#include "render/render.h"
#include "support/shapes.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

using render::Image;
using render::RenderParams;

bool is_background(const Image& img, int x, int y, const std::array<std::uint8_t, 3>& bg) {
  return img.at(x, y) == bg;
}

double srgb_to_linear(double c) { return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4); }

TEST(RenderParams, DefaultsAsDocumented) {
  const RenderParams p;
  EXPECT_EQ(p.width_px, 800);
  EXPECT_EQ(p.height_px, 800);
  EXPECT_EQ(p.supersample, 3);
  EXPECT_EQ(p.pixels_per_mm, 0.0);
  EXPECT_DOUBLE_EQ(p.margin_fraction, 0.05);
  EXPECT_DOUBLE_EQ(p.ambient, 0.25);
  EXPECT_DOUBLE_EQ(p.diffuse, 0.75);
  EXPECT_NO_THROW(p.validate());
  const render::HistogramParams h;
  EXPECT_EQ(h.lo, 0.0);
  EXPECT_EQ(h.hi, 1.0);
  EXPECT_TRUE(h.percent);
  EXPECT_NO_THROW(h.validate());
}

TEST(RenderParams, ValidateNamesTheField) {
  RenderParams p;
  p.width_px = 8;
  test::expect_invalid_field(p, "width_px");
  p = {};
  p.supersample = 0;
  test::expect_invalid_field(p, "supersample");
  p = {};
  p.elevation_deg = 91;
  test::expect_invalid_field(p, "elevation_deg");
  p = {};
  p.light_camera = {0, 0, 0};
  test::expect_invalid_field(p, "light_camera");
  p = {};
  p.pixels_per_mm = -1;
  test::expect_invalid_field(p, "pixels_per_mm");
  p = {};
  p.base_colour = {1.5f, 0, 0};
  test::expect_invalid_field(p, "base_colour");
}

TEST(Render, ViewNamesRoundTrip) {
  for (auto v : {render::View::kAnterior, render::View::kPosterior, render::View::kLeft, render::View::kRight,
                 render::View::kSuperior, render::View::kInferior})
    EXPECT_EQ(render::parse_view(render::view_name(v)), v);
  EXPECT_EQ(render::parse_view("lateral"), render::View::kLeft);
  EXPECT_THROW(render::parse_view("sideways"), InvalidParameter);
}

// A sphere of radius 10 mm at 10 px/mm is a disc of radius 100 px around the image centre, for
// every view and with or without supersampling; everything farther out is the background.
TEST(Render, SphereIsADiscOfTheRightRadius) {
  const double radius_mm = 10.0, ppm = 10.0;
  const TriangleMesh sphere = test::icosphere(radius_mm, 24, Eigen::Vector3d(3, -7, 12));
  for (int ss : {1, 3}) {
    for (auto [az, el] : std::vector<std::pair<double, double>>{{0, 0}, {90, 0}, {37, 25}, {0, 90}}) {
      RenderParams p;
      p.width_px = p.height_px = 301;
      p.supersample = ss;
      p.pixels_per_mm = ppm;
      p.azimuth_deg = az;
      p.elevation_deg = el;
      const auto r = render::render_mesh(sphere, {}, p);
      ASSERT_EQ(r.image.width, 301);
      // Every triangle is drawn (the back half too, hidden by the z-buffer) except the few seen
      // exactly edge-on (zero area in the image).
      EXPECT_GT(r.report.triangles_drawn, sphere.triangles.size() * 98 / 100);
      EXPECT_LE(r.report.triangles_drawn, sphere.triangles.size());
      EXPECT_NEAR(r.report.centre_mm[0], 3.0, 0.2);
      EXPECT_NEAR(r.report.centre_mm[1], -7.0, 0.2);
      EXPECT_NEAR(r.report.centre_mm[2], 12.0, 0.2);
      const double R = radius_mm * ppm, c = 301 / 2.0;
      std::size_t covered = 0, wrong_inside = 0, wrong_outside = 0;
      const std::array<std::uint8_t, 3> bg = p.background_srgb;
      for (int y = 0; y < 301; ++y)
        for (int x = 0; x < 301; ++x) {
          const double d = std::hypot(x + 0.5 - c, y + 0.5 - c);
          const bool back = is_background(r.image, x, y, bg);
          if (!back) ++covered;
          if (d < R - 1.5 && back) ++wrong_inside;
          if (d > R + 1.5 && !back) ++wrong_outside;
        }
      EXPECT_EQ(wrong_inside, 0u) << "ss " << ss << " az " << az << " el " << el;
      EXPECT_EQ(wrong_outside, 0u) << "ss " << ss << " az " << az << " el " << el;
      const double r_est = std::sqrt(static_cast<double>(covered) / M_PI);
      EXPECT_NEAR(r_est, R, 1.0) << "ss " << ss << " az " << az << " el " << el;
      EXPECT_EQ(r.report.pixels_covered, covered);
    }
  }
}

// Fit mode: the projected extent fills the image minus the margins.
TEST(Render, FitScaleFillsTheImage) {
  const TriangleMesh sphere = test::icosphere(5.0, 16);
  RenderParams p;
  p.width_px = 200;
  p.height_px = 100;
  p.supersample = 2;
  p.margin_fraction = 0.1;
  const auto r = render::render_mesh(sphere, {}, p);
  // Height is the limit: 100 × 0.8 px for a 10 mm diameter (vertex extent of the icosphere).
  EXPECT_NEAR(r.report.pixels_per_mm, 8.0, 0.05);
}

// Lambert + ambient: each pixel's linear intensity is ambient + diffuse · max(0, n · l) for the
// analytic sphere normal n, so it is monotone in n · l (shading follows the light).
TEST(Render, ShadingFollowsTheLight) {
  const TriangleMesh sphere = test::icosphere(10.0, 32);
  RenderParams p;
  p.width_px = p.height_px = 240;
  p.supersample = 1;
  p.pixels_per_mm = 10.0;
  p.base_colour = {1.0f, 1.0f, 1.0f};
  p.background_srgb = {0, 0, 0};
  const auto r = render::render_mesh(sphere, {}, p);
  Eigen::Vector3d l(p.light_camera[0], p.light_camera[1], p.light_camera[2]);
  l.normalize();
  const double R = 100.0, c = 120.0;
  std::vector<std::pair<double, double>> samples;  // (n·l, measured linear intensity)
  double worst = 0.0;
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 240; ++x) {
      const double u = (x + 0.5 - c) / R, v = -(y + 0.5 - c) / R;
      if (u * u + v * v > 0.9 * 0.9) continue;  // keep off the silhouette
      const Eigen::Vector3d n(u, v, std::sqrt(1.0 - u * u - v * v));  // camera frame (right, up, to viewer)
      const double ndl = std::max(0.0, n.dot(l));
      const double measured = srgb_to_linear(r.image.at(x, y)[0] / 255.0);
      worst = std::max(worst, std::abs(measured - (p.ambient + p.diffuse * ndl)));
      samples.emplace_back(ndl, measured);
    }
  ASSERT_GT(samples.size(), 20000u);
  EXPECT_LT(worst, 0.03) << "shading deviates from ambient + diffuse max(0, n.l)";
  // Monotone: mean intensity in 10 bins of n·l over (0, 1] strictly increases.
  std::vector<double> sum(10, 0.0), cnt(10, 0.0);
  for (auto [ndl, m] : samples) {
    if (ndl <= 0.0) continue;
    const int b = std::min(9, static_cast<int>(ndl * 10));
    sum[b] += m;
    cnt[b] += 1;
  }
  double prev = -1.0;
  for (int b = 0; b < 10; ++b) {
    if (cnt[b] < 10) continue;
    const double mean = sum[b] / cnt[b];
    EXPECT_GT(mean, prev) << "bin " << b;
    prev = mean;
  }
  // The brightest pixel lies towards the light: upper left of the centre.
  int bx = 0, by = 0, best = -1;
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 240; ++x)
      if (r.image.at(x, y)[0] > best) {
        best = r.image.at(x, y)[0];
        bx = x;
        by = y;
      }
  EXPECT_LT(bx, 120);
  EXPECT_LT(by, 120);
}

// Anterior view: patient's left (+x) on the image right, superior (+z) up; left lateral view
// (az 90): posterior (+y) on the image right.
TEST(Render, CameraConventions) {
  const TriangleMesh left_cube = test::cube(2.0, Eigen::Vector3d(8, -1, -1));      // at +x
  const TriangleMesh top_cube = test::cube(2.0, Eigen::Vector3d(-1, -1, 8));       // at +z
  const TriangleMesh back_cube = test::cube(2.0, Eigen::Vector3d(-1, 8, -1));      // at +y
  const TriangleMesh centre = test::cube(2.0, Eigen::Vector3d(-1, -1, -1));
  const TriangleMesh scene = test::concat(test::concat(test::concat(centre, left_cube), top_cube), back_cube);
  auto mass_centre = [](const Image& img, int x0, int x1, int y0, int y1) {
    double sx = 0, sy = 0, n = 0;
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x)
        if (img.at(x, y) != std::array<std::uint8_t, 3>{255, 255, 255}) {
          sx += x;
          sy += y;
          n += 1;
        }
    return std::array<double, 3>{n ? sx / n : -1, n ? sy / n : -1, n};
  };
  RenderParams p;
  p.width_px = p.height_px = 200;
  p.supersample = 1;
  p.pixels_per_mm = 8.0;
  const auto [az, el] = render::view_angles_deg(render::View::kAnterior);
  p.azimuth_deg = az;
  p.elevation_deg = el;
  const auto anterior = render::render_mesh(scene, {}, p);
  // Scene centre is at the middle of the extent: x in [-1, 10] -> centre 4.5 mm.
  // The +x cube lies right of the image centre, the +z cube above.
  const auto right_half = mass_centre(anterior.image, 130, 200, 0, 200);
  EXPECT_GT(right_half[2], 100) << "the +x cube should be on the image right in the anterior view";
  const auto top_part = mass_centre(anterior.image, 0, 200, 0, 70);
  EXPECT_GT(top_part[2], 100) << "the +z cube should be at the top in the anterior view";
  // The centre cube spans x in [-1, 1] mm: 100 + 8 (-1 - 4.5) = 56 px and up; nothing left of it.
  EXPECT_LT(mass_centre(anterior.image, 0, 54, 0, 200)[2], 1) << "nothing on the image left";

  p.azimuth_deg = 90;
  const auto lateral = render::render_mesh(scene, {}, p);
  EXPECT_GT(mass_centre(lateral.image, 130, 200, 0, 200)[2], 100) << "+y (posterior) on the right in the left view";
  EXPECT_LT(mass_centre(lateral.image, 0, 54, 0, 200)[2], 1);
}

TEST(Render, VertexColoursAreShown) {
  const TriangleMesh sphere = test::icosphere(10.0, 12);
  std::vector<std::array<float, 3>> colours(sphere.vertices.size());
  for (std::size_t i = 0; i < colours.size(); ++i)
    colours[i] = sphere.vertices[i].x() < 0 ? std::array<float, 3>{1, 0, 0} : std::array<float, 3>{0, 0, 1};
  RenderParams p;
  p.width_px = p.height_px = 100;
  p.supersample = 2;
  p.light_camera = {0, 0, 1};
  const auto r = render::render_mesh(sphere, colours, p);
  const auto lft = r.image.at(25, 50), rgt = r.image.at(75, 50);
  EXPECT_GT(lft[0], 150);
  EXPECT_LT(lft[2], 5);
  EXPECT_GT(rgt[2], 150);
  EXPECT_LT(rgt[0], 5);
  colours.pop_back();
  EXPECT_THROW(render::render_mesh(sphere, colours, p), InvalidParameter);
  colours.push_back({2.0f, 0, 0});
  EXPECT_THROW(render::render_mesh(sphere, colours, p), InvalidParameter);
}

TEST(Render, EmptyAndInvalidTrianglesGiveBackground) {
  TriangleMesh m;
  m.vertices = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 0)};
  m.triangles = {{0, 1, 7}, {0, 0, 1}};
  RenderParams p;
  p.width_px = p.height_px = 32;
  const auto r = render::render_mesh(m, {}, p);
  EXPECT_EQ(r.report.triangles_drawn, 0u);
  EXPECT_EQ(r.report.pixels_covered, 0u);
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x) ASSERT_TRUE(is_background(r.image, x, y, p.background_srgb));
}

TEST(Render, PngDecodesToTheSamePixels) {
  const TriangleMesh sphere = test::icosphere(10.0, 8);
  RenderParams p;
  p.width_px = 64;
  p.height_px = 48;
  const auto r = render::render_mesh(sphere, {}, p);
  const std::vector<std::uint8_t> png = render::encode_png(r.image);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png[1], 'P');
  EXPECT_EQ(png[2], 'N');
  EXPECT_EQ(png[3], 'G');
  const cv::Mat decoded = cv::imdecode(cv::Mat(1, static_cast<int>(png.size()), CV_8UC1, const_cast<std::uint8_t*>(png.data())),
                                       cv::IMREAD_COLOR);
  ASSERT_EQ(decoded.cols, 64);
  ASSERT_EQ(decoded.rows, 48);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) {
      const cv::Vec3b bgr = decoded.at<cv::Vec3b>(y, x);
      const auto rgb = r.image.at(x, y);
      ASSERT_EQ(bgr[2], rgb[0]);
      ASSERT_EQ(bgr[1], rgb[1]);
      ASSERT_EQ(bgr[0], rgb[2]);
    }
  const auto dir = test::scratch_dir();
  render::write_png(r.image, dir / "sphere.png");
  EXPECT_EQ(std::filesystem::file_size(dir / "sphere.png"), png.size());
  EXPECT_THROW(render::write_png(r.image, dir / "no_such_dir" / "x.png"), IoError);
  EXPECT_THROW(render::encode_png(Image{}), InvalidInput);
}

std::vector<long> data_counts(const std::string& svg) {
  std::vector<long> out;
  const std::regex bar("<rect class=\"bar\" data-bin=\"(\\d+)\" data-count=\"(\\d+)\"");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), bar); it != std::sregex_iterator(); ++it) {
    EXPECT_EQ(std::stol((*it)[1]), static_cast<long>(out.size()));
    out.push_back(std::stol((*it)[2]));
  }
  return out;
}

TEST(Histogram, OneBarPerBinWithItsCount) {
  const std::vector<std::size_t> counts = {0, 1, 3, 5, 10, 40, 100, 250, 400, 191};
  render::HistogramParams hp;
  hp.title = "C1 <ours> & \"MC\"";
  const std::string svg = render::histogram_svg(counts, hp);
  const auto got = data_counts(svg);
  ASSERT_EQ(got.size(), counts.size());
  for (std::size_t i = 0; i < counts.size(); ++i) EXPECT_EQ(got[i], static_cast<long>(counts[i]));
  EXPECT_NE(svg.find("C1 &lt;ours&gt; &amp; &quot;MC&quot;"), std::string::npos);
  // Bar heights are proportional to the counts: the tallest bar (400) is 4x the 100 one.
  const std::regex h("data-count=\"(\\d+)\" x=\"[0-9.]+\" y=\"[0-9.]+\" width=\"[0-9.]+\" height=\"([0-9.]+)\"");
  std::vector<double> heights;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), h); it != std::sregex_iterator(); ++it)
    heights.push_back(std::stod((*it)[2]));
  ASSERT_EQ(heights.size(), counts.size());
  EXPECT_NEAR(heights[8] / heights[6], 4.0, 0.02);
  EXPECT_EQ(heights[0], 0.0);
  EXPECT_THROW(render::histogram_svg({}, hp), InvalidParameter);
  hp.hi = hp.lo;
  EXPECT_THROW(render::histogram_svg(counts, hp), InvalidParameter);
}

// Independent XML parser (python3's xml.etree) reads the SVG back: well-formed, SVG namespace,
// the bars with their counts.
TEST(Histogram, WellFormedXmlReadByAnIndependentParser) {
  CTMESH_REQUIRE_PROGRAM("python3");
  const std::vector<std::size_t> counts = {7, 0, 2, 9, 4, 4, 1, 0, 3, 12, 5, 6, 0, 0, 1, 2, 3, 4, 5, 6};
  render::HistogramParams hp;
  hp.title = "20 bins & <escaped> 'title'";
  hp.percent = false;
  const auto dir = test::scratch_dir();
  const auto path = dir / "hist.svg";
  std::ofstream(path) << render::histogram_svg(counts, hp);
  const std::string script =
      "import sys, xml.etree.ElementTree as E\n"
      "r = E.parse(sys.argv[1]).getroot()\n"
      "ns = '{http://www.w3.org/2000/svg}'\n"
      "assert r.tag == ns + 'svg', r.tag\n"
      "bars = [e for e in r.iter(ns + 'rect') if e.get('class') == 'bar']\n"
      "print(' '.join(e.get('data-count') for e in bars))\n"
      "print(''.join(t.text for t in r.iter(ns + 'text') if t.text and 'bins' in t.text))\n";
  std::ofstream(dir / "read.py") << script;
  std::string out;
  ASSERT_EQ(test::run_command("python3 " + (dir / "read.py").string() + " " + path.string(), &out), 0) << out;
  std::string expected;
  for (std::size_t i = 0; i < counts.size(); ++i) expected += (i ? " " : "") + std::to_string(counts[i]);
  EXPECT_EQ(out, expected + "\n" + hp.title + "\n");
}

}  // namespace
}  // namespace ctmesh
