// Software rasteriser and SVG histograms (render.h). The rasteriser keeps a float z-buffer and a
// linear-RGB colour buffer at the supersampled resolution; shading happens per sample (Phong
// interpolation of the area-weighted vertex normals, Lambert + ambient), and the box filter that
// turns samples into pixels averages in linear RGB before the sRGB encoding, so edges are not
// darkened the way averaging sRGB values would.

#include "render/render.h"

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>
#include <locale>
#include <sstream>

#include "core/atomic_file.h"
#include "core/errors.h"

namespace ctmesh::render {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string num(double v) {
  std::ostringstream s;
  s.imbue(std::locale::classic());
  s << std::setprecision(6) << v;
  return s.str();
}

void require(bool ok, const std::string& where, const std::string& field, const std::string& condition, double value) {
  if (!ok) throw InvalidParameter(where + "." + field + " = " + num(value) + ": must be " + condition);
}

// sRGB transfer functions (IEC 61966-2-1).
double linear_to_srgb(double c) {
  c = std::clamp(c, 0.0, 1.0);
  return c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1.0 / 2.4) - 0.055;
}
double srgb_to_linear(double c) { return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4); }

struct Camera {
  Eigen::Vector3d e, up, right;  // towards camera, image up, image right (unit)
};

Camera make_camera(double az_deg, double el_deg) {
  const double az = az_deg * kPi / 180.0, el = el_deg * kPi / 180.0;
  Camera c;
  c.e = Eigen::Vector3d(std::sin(az) * std::cos(el), -std::cos(az) * std::cos(el), std::sin(el));
  // ∂e/∂el: unit and orthogonal to e for every el, also at the poles (no gimbal case).
  c.up = Eigen::Vector3d(-std::sin(az) * std::sin(el), std::cos(az) * std::sin(el), std::cos(el));
  c.right = c.up.cross(c.e);
  return c;
}

}  // namespace

std::array<double, 2> view_angles_deg(View view) {
  switch (view) {
    case View::kAnterior: return {0.0, 0.0};
    case View::kPosterior: return {180.0, 0.0};
    case View::kLeft: return {90.0, 0.0};
    case View::kRight: return {-90.0, 0.0};
    case View::kSuperior: return {0.0, 90.0};
    case View::kInferior: return {0.0, -90.0};
  }
  return {0.0, 0.0};
}

View parse_view(const std::string& name) {
  if (name == "anterior") return View::kAnterior;
  if (name == "posterior") return View::kPosterior;
  if (name == "left" || name == "lateral") return View::kLeft;
  if (name == "right") return View::kRight;
  if (name == "superior") return View::kSuperior;
  if (name == "inferior") return View::kInferior;
  throw InvalidParameter("view '" + name + "': must be anterior, posterior, left (lateral), right, superior or inferior");
}

std::string view_name(View view) {
  switch (view) {
    case View::kAnterior: return "anterior";
    case View::kPosterior: return "posterior";
    case View::kLeft: return "left";
    case View::kRight: return "right";
    case View::kSuperior: return "superior";
    case View::kInferior: return "inferior";
  }
  return "anterior";
}

void RenderParams::validate() const {
  const std::string w = "RenderParams";
  require(width_px >= 16 && width_px <= 8192, w, "width_px", "in [16, 8192]", width_px);
  require(height_px >= 16 && height_px <= 8192, w, "height_px", "in [16, 8192]", height_px);
  require(supersample >= 1 && supersample <= 8, w, "supersample", "in [1, 8]", supersample);
  require(std::isfinite(azimuth_deg), w, "azimuth_deg", "finite", azimuth_deg);
  require(elevation_deg >= -90.0 && elevation_deg <= 90.0, w, "elevation_deg", "in [-90, 90]", elevation_deg);
  require(std::isfinite(pixels_per_mm) && pixels_per_mm >= 0.0, w, "pixels_per_mm", ">= 0 (0 = fit)", pixels_per_mm);
  require(margin_fraction >= 0.0 && margin_fraction <= 0.45, w, "margin_fraction", "in [0, 0.45]", margin_fraction);
  const double light_norm = std::sqrt(light_camera[0] * light_camera[0] + light_camera[1] * light_camera[1] +
                                      light_camera[2] * light_camera[2]);
  require(std::isfinite(light_norm) && light_norm > 0.0, w, "light_camera", "finite and not zero (its length)", light_norm);
  require(ambient >= 0.0 && ambient <= 1.0, w, "ambient", "in [0, 1]", ambient);
  require(diffuse >= 0.0 && diffuse <= 1.0, w, "diffuse", "in [0, 1]", diffuse);
  for (int k = 0; k < 3; ++k)
    require(std::isfinite(base_colour[k]) && base_colour[k] >= 0.0f && base_colour[k] <= 1.0f, w,
            "base_colour[" + std::to_string(k) + "]", "in [0, 1]", base_colour[k]);
}

RenderResult render_mesh(const TriangleMesh& mesh, const std::vector<std::array<float, 3>>& vertex_colours,
                         const RenderParams& params) {
  params.validate();
  const std::size_t nv = mesh.vertices.size();
  if (!vertex_colours.empty() && vertex_colours.size() != nv)
    throw InvalidParameter("render_mesh: " + std::to_string(vertex_colours.size()) + " vertex colours for " +
                           std::to_string(nv) + " vertices (give none or one per vertex)");
  for (std::size_t i = 0; i < vertex_colours.size(); ++i)
    for (int k = 0; k < 3; ++k)
      if (!(vertex_colours[i][k] >= 0.0f && vertex_colours[i][k] <= 1.0f))
        throw InvalidParameter("render_mesh: vertex colour " + std::to_string(i) + " component " + std::to_string(k) +
                               " = " + num(vertex_colours[i][k]) + ": must be in [0, 1]");

  const Camera cam = make_camera(params.azimuth_deg, params.elevation_deg);
  const int ss = params.supersample;
  const int W = params.width_px, H = params.height_px;
  const int Ws = W * ss, Hs = H * ss;

  RenderResult result;
  RenderReport& rep = result.report;
  rep.triangles = mesh.triangles.size();
  rep.azimuth_deg = params.azimuth_deg;
  rep.elevation_deg = params.elevation_deg;
  rep.width_px = W;
  rep.height_px = H;
  rep.supersample = ss;
  for (int k = 0; k < 3; ++k) {
    rep.right[k] = cam.right[k];
    rep.up[k] = cam.up[k];
    rep.towards_camera[k] = cam.e[k];
  }

  auto valid = [&](const std::array<int, 3>& t) {
    for (int k = 0; k < 3; ++k) {
      if (t[k] < 0 || static_cast<std::size_t>(t[k]) >= nv) return false;
      if (!mesh.vertices[t[k]].allFinite()) return false;
    }
    return true;
  };

  // Projected extent of the vertices used by valid triangles: fixes the centre and the fit scale.
  const double inf = std::numeric_limits<double>::infinity();
  Eigen::Vector3d lo(inf, inf, inf), hi(-inf, -inf, -inf);  // (u, v, depth)
  std::vector<char> used(nv, 0);
  for (const auto& t : mesh.triangles)
    if (valid(t))
      for (int k = 0; k < 3; ++k) used[t[k]] = 1;
  for (std::size_t i = 0; i < nv; ++i) {
    if (!used[i]) continue;
    const Eigen::Vector3d& p = mesh.vertices[i];
    const Eigen::Vector3d q(cam.right.dot(p), cam.up.dot(p), cam.e.dot(p));
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  const bool any = lo[0] <= hi[0];
  const Eigen::Vector3d mid = any ? Eigen::Vector3d(0.5 * (lo + hi)) : Eigen::Vector3d::Zero();
  const Eigen::Vector3d centre = cam.right * mid[0] + cam.up * mid[1] + cam.e * mid[2];
  for (int k = 0; k < 3; ++k) rep.centre_mm[k] = centre[k];

  double scale = params.pixels_per_mm;
  if (scale == 0.0) {
    const double du = any ? hi[0] - lo[0] : 0.0, dv = any ? hi[1] - lo[1] : 0.0;
    const double free = 1.0 - 2.0 * params.margin_fraction;
    const double sx = du > 0 ? W * free / du : inf, sy = dv > 0 ? H * free / dv : inf;
    scale = std::min(sx, sy);
    if (!std::isfinite(scale)) scale = 1.0;  // a single point or nothing: any scale shows it
  }
  rep.pixels_per_mm = scale;
  const double s = scale * ss;  // supersample pixels per mm

  // Area-weighted vertex normals (sum of unnormalised face normals).
  std::vector<Eigen::Vector3d> normals(nv, Eigen::Vector3d::Zero());
  for (const auto& t : mesh.triangles) {
    if (!valid(t)) continue;
    const Eigen::Vector3d n =
        (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    for (int k = 0; k < 3; ++k) normals[t[k]] += n;
  }

  Eigen::Vector3d light = cam.right * params.light_camera[0] + cam.up * params.light_camera[1] +
                          cam.e * params.light_camera[2];
  light.normalize();

  const std::size_t samples = static_cast<std::size_t>(Ws) * static_cast<std::size_t>(Hs);
  std::vector<float> depth(samples, -std::numeric_limits<float>::infinity());
  std::vector<float> colour(samples * 3, 0.0f);

  const Eigen::Vector3f base(params.base_colour[0], params.base_colour[1], params.base_colour[2]);
  for (const auto& t : mesh.triangles) {
    if (!valid(t)) continue;
    double X[3], Y[3], Z[3];
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d d = mesh.vertices[t[k]] - centre;
      X[k] = 0.5 * Ws + s * cam.right.dot(d);
      Y[k] = 0.5 * Hs - s * cam.up.dot(d);
      Z[k] = cam.e.dot(d);
    }
    // Twice the signed area in image coordinates (y down: counter-clockwise on screen is negative).
    const double area2 = (X[1] - X[0]) * (Y[2] - Y[0]) - (X[2] - X[0]) * (Y[1] - Y[0]);
    if (!(std::abs(area2) > 1e-12)) continue;
    ++rep.triangles_drawn;
    const Eigen::Vector3d fn =
        (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    const bool back = fn.dot(cam.e) < 0.0;
    Eigen::Vector3d vn[3];
    Eigen::Vector3f vc[3];
    for (int k = 0; k < 3; ++k) {
      vn[k] = normals[t[k]].squaredNorm() > 0 ? normals[t[k]].normalized() : fn.normalized();
      if (back) vn[k] = -vn[k];
      vc[k] = vertex_colours.empty() ? base
                                     : Eigen::Vector3f(vertex_colours[t[k]][0], vertex_colours[t[k]][1],
                                                       vertex_colours[t[k]][2]);
    }
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({X[0], X[1], X[2]}))));
    const int x1 = std::min(Ws - 1, static_cast<int>(std::ceil(std::max({X[0], X[1], X[2]}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({Y[0], Y[1], Y[2]}))));
    const int y1 = std::min(Hs - 1, static_cast<int>(std::ceil(std::max({Y[0], Y[1], Y[2]}))));
    const double inv = 1.0 / area2;
    for (int y = y0; y <= y1; ++y) {
      const double py = y + 0.5;
      for (int x = x0; x <= x1; ++x) {
        const double px = x + 0.5;
        // Barycentric coordinates from the edge functions; a sample on a shared edge belongs to
        // both triangles, which is harmless with the z-test.
        const double b0 = ((X[1] - px) * (Y[2] - py) - (X[2] - px) * (Y[1] - py)) * inv;
        const double b1 = ((X[2] - px) * (Y[0] - py) - (X[0] - px) * (Y[2] - py)) * inv;
        const double b2 = 1.0 - b0 - b1;
        if (b0 < 0.0 || b1 < 0.0 || b2 < 0.0) continue;
        const float z = static_cast<float>(b0 * Z[0] + b1 * Z[1] + b2 * Z[2]);
        const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(Ws) + static_cast<std::size_t>(x);
        if (!(z > depth[i])) continue;
        depth[i] = z;
        Eigen::Vector3d n = b0 * vn[0] + b1 * vn[1] + b2 * vn[2];
        const double len = n.norm();
        n = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d(back ? -fn.normalized() : fn.normalized());
        const float shade = static_cast<float>(params.ambient + params.diffuse * std::max(0.0, n.dot(light)));
        const Eigen::Vector3f c =
            (static_cast<float>(b0) * vc[0] + static_cast<float>(b1) * vc[1] + static_cast<float>(b2) * vc[2]) * shade;
        colour[3 * i] = c[0];
        colour[3 * i + 1] = c[1];
        colour[3 * i + 2] = c[2];
      }
    }
  }

  // Box filter ss × ss samples -> one pixel, in linear RGB, then sRGB.
  double bg[3];
  for (int k = 0; k < 3; ++k) bg[k] = srgb_to_linear(params.background_srgb[k] / 255.0);
  Image& img = result.image;
  img.width = W;
  img.height = H;
  img.rgb.assign(static_cast<std::size_t>(W) * static_cast<std::size_t>(H) * 3, 0);
  const double per = 1.0 / (ss * ss);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      double acc[3] = {0, 0, 0};
      bool covered = false;
      for (int sy = 0; sy < ss; ++sy)
        for (int sx = 0; sx < ss; ++sx) {
          const std::size_t i = static_cast<std::size_t>(y * ss + sy) * static_cast<std::size_t>(Ws) +
                                static_cast<std::size_t>(x * ss + sx);
          if (depth[i] == -std::numeric_limits<float>::infinity()) {
            for (int k = 0; k < 3; ++k) acc[k] += bg[k];
          } else {
            covered = true;
            for (int k = 0; k < 3; ++k) acc[k] += colour[3 * i + k];
          }
        }
      if (covered) ++rep.pixels_covered;
      const std::size_t o = (static_cast<std::size_t>(y) * static_cast<std::size_t>(W) + static_cast<std::size_t>(x)) * 3;
      for (int k = 0; k < 3; ++k)
        img.rgb[o + k] = static_cast<std::uint8_t>(std::lround(255.0 * linear_to_srgb(acc[k] * per)));
    }
  return result;
}

std::vector<std::uint8_t> encode_png(const Image& image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgb.size() != static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.height) * 3)
    throw InvalidInput("encode_png: image " + std::to_string(image.width) + "x" + std::to_string(image.height) +
                       " with " + std::to_string(image.rgb.size()) + " bytes");
  cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.rgb.data()));
  cv::Mat bgr(image.height, image.width, CV_8UC3);
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) {
      const cv::Vec3b p = rgb.at<cv::Vec3b>(y, x);
      bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(p[2], p[1], p[0]);
    }
  std::vector<uchar> out;
  try {
    if (!cv::imencode(".png", bgr, out)) throw ExternalToolError("encode_png: OpenCV imencode failed");
  } catch (const cv::Exception& e) {
    throw ExternalToolError(std::string("encode_png: OpenCV: ") + e.what());
  }
  return std::vector<std::uint8_t>(out.begin(), out.end());
}

void write_png(const Image& image, const std::filesystem::path& path) {
  const std::vector<std::uint8_t> png = encode_png(image);
  write_file_atomically(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(reinterpret_cast<const char*>(png.data()), static_cast<std::streamsize>(png.size()));
    f.close();
    if (!f) throw IoError(path.string() + ": cannot write the PNG file");
  });
}


void HistogramParams::validate() const {
  const std::string w = "HistogramParams";
  require(std::isfinite(lo), w, "lo", "finite", lo);
  require(std::isfinite(hi) && hi > lo, w, "hi", "finite and > lo", hi);
  require(width_px >= 120 && width_px <= 4000, w, "width_px", "in [120, 4000]", width_px);
  require(height_px >= 100 && height_px <= 4000, w, "height_px", "in [100, 4000]", height_px);
}

std::string histogram_svg(const std::vector<std::size_t>& counts, const HistogramParams& params) {
  params.validate();
  if (counts.empty()) throw InvalidParameter("histogram_svg: no bins");
  const std::size_t bins = counts.size();
  std::size_t total = 0, peak = 0;
  for (std::size_t c : counts) {
    total += c;
    peak = std::max(peak, c);
  }
  const auto value = [&](std::size_t c) {
    return params.percent ? (total ? 100.0 * static_cast<double>(c) / static_cast<double>(total) : 0.0)
                          : static_cast<double>(c);
  };
  // y axis: the smallest 1/2/5 × 10^k at or above the peak (at least 1).
  const double top_value = std::max(value(peak), 1.0);
  const double mag = std::pow(10.0, std::floor(std::log10(top_value)));
  double y_max = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= top_value - 1e-12 * top_value) {
      y_max = m * mag;
      break;
    }
  const double tick_step = y_max / 5.0;

  const double left = 52, right = 12, top = params.title.empty() ? 12 : 30, bottom = 44;
  const double pw = params.width_px - left - right, ph = params.height_px - top - bottom;
  const double bw = pw / static_cast<double>(bins);
  std::ostringstream o;
  o.imbue(std::locale::classic());
  o << std::fixed << std::setprecision(2);
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"histogram\" width=\"" << params.width_px << "\" height=\""
    << params.height_px << "\" viewBox=\"0 0 " << params.width_px << ' ' << params.height_px
    << "\" font-family=\"sans-serif\" font-size=\"11\">\n";
  o << "<rect x=\"0\" y=\"0\" width=\"" << params.width_px << "\" height=\"" << params.height_px
    << "\" fill=\"#ffffff\"/>\n";
  if (!params.title.empty())
    o << "<text x=\"" << params.width_px / 2.0 << "\" y=\"18\" text-anchor=\"middle\" font-size=\"13\">"
      << xml_escape(params.title) << "</text>\n";
  // Horizontal grid and y labels.
  for (int k = 0; k <= 5; ++k) {
    const double v = k * tick_step;
    const double y = top + ph - ph * v / y_max;
    o << "<line x1=\"" << left << "\" y1=\"" << y << "\" x2=\"" << left + pw << "\" y2=\"" << y
      << "\" stroke=\"#dddddd\"/>\n";
    o << "<text x=\"" << left - 4 << "\" y=\"" << y + 4 << "\" text-anchor=\"end\">" << num(v)
      << (params.percent ? "%" : "") << "</text>\n";
  }
  const double w = (params.hi - params.lo) / static_cast<double>(bins);
  for (std::size_t b = 0; b < bins; ++b) {
    const double v = value(counts[b]);
    const double h = ph * v / y_max;
    const double x = left + bw * static_cast<double>(b);
    const std::string range = "[" + num(params.lo + w * static_cast<double>(b)) + ", " +
                              num(params.lo + w * static_cast<double>(b + 1)) + ")";
    o << "<rect class=\"bar\" data-bin=\"" << b << "\" data-count=\"" << counts[b] << "\" x=\"" << x + 0.5
      << "\" y=\"" << top + ph - h << "\" width=\"" << std::max(0.0, bw - 1.0) << "\" height=\"" << h
      << "\" fill=\"" << xml_escape(params.bar_colour) << "\"><title>" << xml_escape(range) << ": " << counts[b]
      << " (" << num(total ? 100.0 * static_cast<double>(counts[b]) / static_cast<double>(total) : 0.0)
      << "%)</title></rect>\n";
  }
  // Axes, x ticks at every bin edge (labels thinned so that they do not overlap).
  o << "<line x1=\"" << left << "\" y1=\"" << top + ph << "\" x2=\"" << left + pw << "\" y2=\"" << top + ph
    << "\" stroke=\"#000000\"/>\n";
  o << "<line x1=\"" << left << "\" y1=\"" << top << "\" x2=\"" << left << "\" y2=\"" << top + ph
    << "\" stroke=\"#000000\"/>\n";
  const std::size_t label_every = std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(28.0 / bw)));
  for (std::size_t b = 0; b <= bins; ++b) {
    const double x = left + bw * static_cast<double>(b);
    o << "<line x1=\"" << x << "\" y1=\"" << top + ph << "\" x2=\"" << x << "\" y2=\"" << top + ph + 4
      << "\" stroke=\"#000000\"/>\n";
    if (b % label_every == 0)
      o << "<text x=\"" << x << "\" y=\"" << top + ph + 16 << "\" text-anchor=\"middle\">"
        << num(params.lo + w * static_cast<double>(b)) << "</text>\n";
  }
  o << "<text x=\"" << left + pw / 2 << "\" y=\"" << params.height_px - 8 << "\" text-anchor=\"middle\">"
    << xml_escape(params.x_label) << " (" << total << " in total)</text>\n";
  o << "</svg>\n";
  return o.str();
}

nlohmann::json to_json(const RenderReport& r) {
  return {{"triangles", r.triangles},
          {"triangles_drawn", r.triangles_drawn},
          {"pixels_covered", r.pixels_covered},
          {"pixels_per_mm", r.pixels_per_mm},
          {"azimuth_deg", r.azimuth_deg},
          {"elevation_deg", r.elevation_deg},
          {"width_px", r.width_px},
          {"height_px", r.height_px},
          {"supersample", r.supersample},
          {"centre_mm", r.centre_mm}};
}

}  // namespace ctmesh::render
