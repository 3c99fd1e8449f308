// mesh_report() (report.h): gathers the pictures of one mesh from the stages that compute them
// (curvature, check, render, exporters) and lays them out with build_report(). Nothing is computed
// here that a stage already computes; the distance metrics come in as JSON tables from
// `ctmesh compare`.

#include <unistd.h>

#include <atomic>
#include <cctype>
#include <set>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iterator>
#include <locale>
#include <sstream>

#include "check/check_mesh.h"
#include "check/measures.h"
#include "core/atomic_file.h"
#include "core/errors.h"
#include "curvature/curvature.h"
#include "exporters/gltf.h"
#include "render/render.h"
#include "report/report.h"

namespace ctmesh::report {

namespace {

std::string num(double v) {
  std::ostringstream s;
  s.imbue(std::locale::classic());
  s << std::setprecision(3) << v;
  return s.str();
}

void require(bool ok, const std::string& field, const std::string& cond, double v) {
  if (!ok) throw InvalidParameter("MeshReportParams." + field + " = " + num(v) + ": must be " + cond);
}

std::filesystem::path temp_glb_path() {
  static std::atomic<int> counter{0};
  return std::filesystem::temp_directory_path() /
         ("ctmesh-report-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + ".glb");
}

std::vector<std::uint8_t> read_bytes(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  if (!f) throw IoError(p.string() + ": cannot read back the GLB");
  return std::vector<std::uint8_t>(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void require_mesh(const NamedMesh& m) {
  if (m.mesh->triangles.empty()) throw InvalidInput(m.name + ": the mesh has no triangle");
  const auto nv = static_cast<long long>(m.mesh->vertices.size());
  for (std::size_t f = 0; f < m.mesh->triangles.size(); ++f)
    for (int k : m.mesh->triangles[f])
      if (k < 0 || k >= nv)
        throw InvalidInput(m.name + ": triangle " + std::to_string(f) + " has vertex index " + std::to_string(k) +
                           " outside [0, " + std::to_string(nv) + ")");
}

}  // namespace

void MeshReportParams::validate() const {
  require(!views.empty(), "views", "at least one view", 0);
  for (const auto& v : views) render::parse_view(v);
  require(render_width_px >= 16 && render_width_px <= 4096, "render_width_px", "in [16, 4096]", render_width_px);
  require(render_height_px >= 16 && render_height_px <= 4096, "render_height_px", "in [16, 4096]", render_height_px);
  require(render_supersample >= 1 && render_supersample <= 8, "render_supersample", "in [1, 8]", render_supersample);
  require(histogram_bins >= 1 && histogram_bins <= 1000, "histogram_bins", "in [1, 1000]", histogram_bins);
  require(curvature_clamp_percentile >= 0.0 && curvature_clamp_percentile < 0.5, "curvature_clamp_percentile",
          "in [0, 0.5)", curvature_clamp_percentile);
  page.validate();
}

MeshReportResult mesh_report(const NamedMesh& mesh, const NamedMesh& reference, const std::vector<Table>& tables,
                             const MeshReportParams& params) {
  params.validate();
  if (!mesh.mesh) throw InvalidParameter("mesh_report: no mesh");
  require_mesh(mesh);
  if (reference.mesh) require_mesh(reference);
  std::vector<NamedMesh> meshes = {mesh};
  if (reference.mesh) meshes.push_back(reference);

  MeshReportResult result;
  nlohmann::json& log = result.log;
  ReportContent content;
  content.title = params.title;

  // Mean curvature: the colour range of `mesh` (clamped, symmetric about 0) for every mesh (§12.4).
  curvature::CurvatureParams cp;
  cp.clamp_percentile = params.curvature_clamp_percentile;
  std::vector<curvature::CurvatureResult> curv;
  for (const auto& m : meshes) curv.push_back(curvature::mean_curvature(*m.mesh, cp));
  const double scale = std::max(std::abs(curv[0].report.lo_per_mm), std::abs(curv[0].report.hi_per_mm));
  const std::string range = "blue -" + num(scale) + " ... white 0 ... red +" + num(scale) + " 1/mm";
  content.notes.push_back("Mean curvature H per vertex (cotangent formula, mixed Voronoi areas; positive = convex): " +
                          range + " (the " + num(100 * params.curvature_clamp_percentile) + "/" +
                          num(100 * (1 - params.curvature_clamp_percentile)) + " % quantiles of " + mesh.name +
                          ", the same range for every mesh). Radius ratio 2 r_in / r_circ per vertex (mean over "
                          "its faces): viridis over [0, 1]. Views: orthographic, LPS frame; anterior = seen from "
                          "the front, the patient's left on the right.");
  std::vector<std::vector<std::array<float, 3>>> curv_colours;
  for (const auto& c : curv)
    curv_colours.push_back(curvature::colour_map(c.mean_curvature_per_mm, -scale, scale, curvature::ColourMap::diverging));
  const auto quality_colours =
      curvature::colour_map(curvature::vertex_radius_ratio(*mesh.mesh), 0.0, 1.0, curvature::ColourMap::sequential);

  // Renders.
  render::RenderParams rp;
  rp.width_px = params.render_width_px;
  rp.height_px = params.render_height_px;
  rp.supersample = params.render_supersample;
  log["renders"] = nlohmann::json::array();
  auto add_render = [&](const NamedMesh& m, const std::vector<std::array<float, 3>>& colours, const std::string& view,
                        const std::string& what) {
    const auto [az, el] = render::view_angles_deg(render::parse_view(view));
    rp.azimuth_deg = az;
    rp.elevation_deg = el;
    const render::RenderResult r = render::render_mesh(*m.mesh, colours, rp);
    content.pictures.push_back({m.name + ": " + what + ", " + render::view_name(render::parse_view(view)) + " view",
                                render::encode_png(r.image)});
    nlohmann::json j = render::to_json(r.report);
    j["mesh"] = m.name;
    j["colours"] = what;
    log["renders"].push_back(j);
  };
  for (std::size_t i = 0; i < meshes.size(); ++i)
    for (const auto& v : params.views) add_render(meshes[i], curv_colours[i], v, "mean curvature");
  add_render(mesh, quality_colours, params.views.front(), "radius ratio");

  // Radius-ratio histograms and a quality table (check_mesh without the slow self-intersection test).
  check::CheckParams chp;
  chp.self_intersections = false;
  chp.radius_ratio_bins = params.histogram_bins;
  nlohmann::json rows = nlohmann::json::array();
  for (std::size_t i = 0; i < meshes.size(); ++i) {
    const auto& m = meshes[i];
    const check::CheckReport cr = check::check_mesh(*m.mesh, chp);
    render::HistogramParams hp;
    hp.title = m.name;
    content.figures.push_back({"Radius ratio of " + m.name + " (share of faces per bin)",
                               render::histogram_svg(cr.quality.radius_ratio_histogram, hp)});
    nlohmann::json q = check::to_json(cr.quality);
    rows.push_back({{"name", m.name},
                    {"vertices", m.mesh->vertices.size()},
                    {"triangles", m.mesh->triangles.size()},
                    {"area_mm2", check::surface_area_mm2(*m.mesh)},
                    {"volume_mm3", check::signed_volume_mm3(*m.mesh)},
                    {"radius_ratio", q["radius_ratio"]},
                    {"min_angle_deg", q["min_angle_deg"]},
                    {"edge_length_mm", q["edge_length_mm"]},
                    {"mean_curvature", curvature::to_json(curv[i].report)}});
  }
  for (auto& r : rows) {
    r["radius_ratio"].erase("worst_face");
    r["radius_ratio"].erase("worst_face_position_mm");
  }
  content.tables.push_back({"Meshes", rows});
  for (const auto& t : tables) content.tables.push_back(t);

  // GLB with curvature colours for the viewer (COLOR_0), plus the radius-ratio layer.
  const bool keep = !params.glb_path.empty();
  const std::filesystem::path glb = keep ? params.glb_path : temp_glb_path();
  exporters::GltfParams gp;
  gp.vertex_colors = curv_colours[0];
  gp.name = mesh.name;
  gp.source = mesh.name;
  try {
    log["glb"] = exporters::to_json(exporters::write_gltf(*mesh.mesh, glb, gp));
    content.glb = read_bytes(glb);
  } catch (...) {
    if (!keep) std::filesystem::remove(glb);
    throw;
  }
  if (!keep) std::filesystem::remove(glb);
  content.glb_caption = mesh.name + ": coloured by mean curvature (" + range + ").";
  content.colour_layers.push_back({"mean curvature", range, curv_colours[0]});
  content.colour_layers.push_back({"radius ratio", "radius ratio: viridis, dark purple 0 ... yellow 1", quality_colours});

  result.pictures = content.pictures;
  result.figures = content.figures;
  ReportResult page = build_report(content, params.page);
  log["curvature_scale_per_mm"] = scale;
  log["page"] = to_json(page.report);
  result.html = std::move(page.html);
  return result;
}

namespace {
std::string stem_of(const std::string& caption) {
  std::string out;
  for (char c : caption) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (std::isalnum(u)) out += static_cast<char>(std::tolower(u));
    else if (!out.empty() && out.back() != '_') out += '_';
    if (out.size() >= 80) break;
  }
  while (!out.empty() && out.back() == '_') out.pop_back();
  return out.empty() ? "image" : out;
}

void write_bytes(const std::filesystem::path& path, const char* data, std::size_t size) {
  write_file_atomically(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(data, static_cast<std::streamsize>(size));
    f.close();
    if (!f) throw IoError(path.string() + ": cannot write the image");
  });
}
}  // namespace

std::vector<std::filesystem::path> write_images(const MeshReportResult& result, const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (!std::filesystem::is_directory(dir)) throw IoError(dir.string() + ": cannot create the image folder");
  std::vector<std::filesystem::path> written;
  std::set<std::string> used;
  auto unique = [&used](std::string stem) {
    std::string s = stem;
    for (int n = 2; !used.insert(s).second; ++n) s = stem + "_" + std::to_string(n);
    return s;
  };
  for (const auto& p : result.pictures) {
    const auto path = dir / (unique(stem_of(p.caption)) + ".png");
    write_bytes(path, reinterpret_cast<const char*>(p.png.data()), p.png.size());
    written.push_back(path);
  }
  for (const auto& f : result.figures) {
    const auto path = dir / (unique(stem_of(f.caption)) + ".svg");
    write_bytes(path, f.svg.data(), f.svg.size());
    written.push_back(path);
  }
  return written;
}

}  // namespace ctmesh::report
