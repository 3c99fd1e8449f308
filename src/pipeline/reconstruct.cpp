#include "pipeline/reconstruct.h"

#include "check/measures.h"
#include "check/topology.h"

#include "core/errors.h"
#include "core/progress.h"
#include "core/timer.h"
#include "segment/distance.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace ctmesh::pipeline {

void ReconstructParams::validate() const {
  segment.validate();
  contours.validate();
  normals.validate();
  bilateral.validate();
  blur.validate();
  psf_estimate.validate();
  carrier.validate();
  surface.validate();
  image_fit_params.validate();
  repair.validate();
  check.validate();
  slice_interp_params.validate();
  if (!(sigma_c_px > 0) || !std::isfinite(sigma_c_px))
    throw InvalidParameter("ReconstructParams.sigma_c_px must be > 0, got " + std::to_string(sigma_c_px));
  if (!(sigma_s_px > 0) || !std::isfinite(sigma_s_px))
    throw InvalidParameter("ReconstructParams.sigma_s_px must be > 0, got " + std::to_string(sigma_s_px));
  if (psf_mode != PsfMode::off && psf_mode != PsfMode::when_blurred && psf_mode != PsfMode::always)
    throw InvalidParameter("ReconstructParams.psf_mode must be off, when_blurred or always");
  if (!std::isfinite(metal_hu)) throw InvalidParameter("ReconstructParams.metal_hu must be finite");
  if (!(volume_change_warn_fraction > 0) || !std::isfinite(volume_change_warn_fraction))
    throw InvalidParameter("ReconstructParams.volume_change_warn_fraction must be > 0, got " +
                           std::to_string(volume_change_warn_fraction));
  if (!(psf_min_blur_px > 0) || !std::isfinite(psf_min_blur_px))
    throw InvalidParameter("ReconstructParams.psf_min_blur_px must be > 0, got " + std::to_string(psf_min_blur_px));
}

repair::RepairParams ReconstructParams::default_repair_params() {
  repair::RepairParams p;
  p.profile = check::Profile::kFem;
  p.min_radius_ratio = 0.1;
  p.min_angle_deg = 5.0;
  p.shape_radius_ratio = 0.3;
  return p;
}

nlohmann::json to_json(const ReconstructReport& r) {
  nlohmann::json j;
  j["segment"] = segment::to_json(r.segment);
  j["contours"] = pointcloud::to_json(r.contours);
  j["normals"] = pointcloud::to_json(r.normals);
  j["bilateral"] = r.bilateral_run ? pointcloud::to_json(r.bilateral) : nlohmann::json(nullptr);
  j["bilateral_sigma_c_mm"] = r.sigma_c_mm;
  j["bilateral_sigma_s_mm"] = r.sigma_s_mm;
  j["blur"] = pointcloud::to_json(r.blur);
  j["psf_estimate"] = r.psf_estimated ? pointcloud::to_json(r.psf_estimate) : nlohmann::json(nullptr);
  j["psf_compensated"] = r.psf_compensated;
  j["psf_not_compensated_because"] =
      r.psf_not_compensated_because.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.psf_not_compensated_because);
  j["carrier"] = mc::to_json(r.carrier);
  j["carrier_genus"] = r.carrier_genus;
  j["genus"] = r.genus;
  j["surface"] = surface::to_json(r.surface);
  j["t_a"] = r.t_a;
  j["image_fit"] = imagefit::to_json(r.image_fit);
  j["check"] = r.check_run ? check::to_json(r.check) : nlohmann::json(nullptr);
  j["points_raw"] = r.points_raw;
  j["points_filtered"] = r.points_filtered;
  j["vertices"] = r.vertices;
  j["triangles"] = r.triangles;
  j["mirrored_grid"] = r.mirrored_grid;
  j["slice_interp"] = interp::to_json(r.slice_interp);
  j["tiny_shells_dropped"] = r.tiny_shells_dropped;
  j["value_range"] = {r.value_min, r.value_max};
  j["metal_voxels"] = r.metal_voxels;
  j["metal_max_hu"] = r.metal_max_hu;
  j["volume_mm3"] = {{"surface", r.volume_surface_mm3}, {"image_fit", r.volume_image_fit_mm3}, {"final", r.volume_final_mm3}};
  j["warnings"] = r.warnings;
  j["repair"] = r.repair_run ? repair::to_json(r.repair) : nlohmann::json(nullptr);
  j["seconds"] = {{"segment", r.seconds_segment}, {"points", r.seconds_points}, {"normals", r.seconds_normals},
                  {"bilateral", r.seconds_bilateral}, {"blur", r.seconds_blur}, {"carrier", r.seconds_carrier}, {"surface", r.seconds_surface}, {"image_fit", r.seconds_image_fit}, {"repair", r.seconds_repair},
                  {"check", r.seconds_check}, {"total", r.seconds_total}};
  return j;
}

namespace {
// The genus summed over the shells, or −1 when one of them has none (ReconstructReport).
int genus_of_all_shells(const check::TopologyReport& topology) {
  int without = 0;
  const int genus = check::genus_sum(topology, &without);
  return without == 0 ? genus : -1;
}

std::size_t drop_tiny_shells(TriangleMesh& mesh, const check::CheckParams& cp) {
  const check::Components comp = check::face_components(mesh);
  if (comp.count <= 1) return 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& v : mesh.vertices) centre += v;
  centre /= static_cast<double>(std::max<std::size_t>(mesh.vertices.size(), 1));
  std::vector<double> vol(static_cast<std::size_t>(comp.count), 0.0);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    vol[static_cast<std::size_t>(comp.face_component[f])] += check::signed_volume_term_mm3(
        mesh.vertices[static_cast<std::size_t>(t[0])], mesh.vertices[static_cast<std::size_t>(t[1])],
        mesh.vertices[static_cast<std::size_t>(t[2])], centre);
  }
  double largest = 0;
  for (double v : vol) largest = std::max(largest, std::abs(v));
  const double limit = std::max(cp.tiny_shell_volume_mm3, cp.tiny_shell_fraction * largest);
  std::vector<char> drop(vol.size(), 0);
  std::size_t dropped = 0;
  for (std::size_t c = 0; c < vol.size(); ++c)
    if (std::abs(vol[c]) < limit && std::abs(vol[c]) < largest) {
      drop[c] = 1;
      ++dropped;
    }
  if (dropped == 0) return 0;
  TriangleMesh out;
  std::vector<int> remap(mesh.vertices.size(), -1);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    if (drop[static_cast<std::size_t>(comp.face_component[f])]) continue;
    std::array<int, 3> t = mesh.triangles[f];
    for (int& v : t) {
      int& r = remap[static_cast<std::size_t>(v)];
      if (r < 0) {
        r = static_cast<int>(out.vertices.size());
        out.vertices.push_back(mesh.vertices[static_cast<std::size_t>(v)]);
      }
      v = r;
    }
    out.triangles.push_back(t);
  }
  mesh = std::move(out);
  return dropped;
}
// Frees what `value` holds (clear() keeps a vector's capacity): for the locals of
// run_reconstruction() that no later stage reads, so that they do not add to the peak.
template <class T>
void release(T& value) {
  T().swap(value);
}
void release(PointCloud& cloud) {
  release(cloud.points);
  release(cloud.normals);
  release(cloud.slice);
  release(cloud.source);
}

// "12.3 %" of a change from `before` to `after`.
std::string percent_change(double before, double after) {
  char text[32];
  std::snprintf(text, sizeof text, "%+.1f %%", before != 0 ? 100.0 * (after - before) / std::abs(before) : 0.0);
  return text;
}

// The one-line reason why nothing was selected, naming the volume's range and how much lies
// above the threshold, so that the advice fits the case (above the maximum, or a selection
// that drops every component).
std::string nothing_selected(const std::string& where, const Volume& volume, const segment::SegmentParams& sp,
                             const segment::SegmentReport& seg, double lo, double hi) {
  const char* unit = volume.unit == ValueUnit::hounsfield ? "HU" : "(the volume's units)";
  char text[512];
  if (sp.threshold >= hi)
    std::snprintf(text, sizeof text,
                  "%s: no bone selected: the threshold %g %s is at or above the volume's maximum %g (range %g .. %g); "
                  "lower --threshold",
                  where.c_str(), sp.threshold, unit, hi, lo, hi);
  else {
    const double share = volume.values.empty() ? 0.0
                                               : 100.0 * static_cast<double>(seg.voxels_above_threshold) /
                                                     static_cast<double>(volume.values.size());
    std::snprintf(text, sizeof text,
                  "%s: no bone selected: %.3g %% of the voxels are above the threshold %g %s (range %g .. %g), but "
                  "no component of them is kept by --selection %s; try --selection all, or a threshold nearer the bone's",
                  where.c_str(), share, sp.threshold, unit, lo, hi, segment::to_string(sp.selection));
  }
  return text;
}
}  // namespace

ReconstructResult run_reconstruction(const Volume& volume, const ReconstructParams& params) {
  params.validate();
  volume.validate();

  // --- A2: thick slices (issue #25, src/interp): run on a volume resampled between the slices.
  if (params.slice_interp) {
    interp::ResampleParams ip = params.slice_interp_params;
    ip.threshold = params.segment.threshold;
    if (interp::needs_resampling(volume.grid, ip)) {
      const interp::ResampleResult rs = interp::resample_slices(volume, ip);
      ReconstructParams inner = params;
      inner.slice_interp = false;
      inner.contours.gap_height = pointcloud::ContourParams::GapHeight::field_linear;
      inner.psf_mode = ReconstructParams::PsfMode::off;
      inner.blur.psf_sigma_mm = 0.0;
      inner.slice_profile = false;
      inner.image_fit = false;
      ReconstructResult r = run_reconstruction(rs.volume, inner);
      r.report.slice_interp = rs.report;
      return r;
    }
  }
  // --- end A2

  Stopwatch total;
  ReconstructResult result;
  ReconstructReport& rep = result.report;
  const Grid& g = volume.grid;
  const std::string where = volume.source.empty() ? std::string("volume") : volume.source;

  // Progress by stages, weighted by their share of a reconstruction (per mille; the 45-part
  // phantom's and the head phantom's profiles, docs/performance.md): the bar and its estimate.
  Progress bar("reconstruct", 1000);
  std::size_t weight_now = 0;
  auto stage = [&](const char* name, std::size_t weight) {
    bar.advance(weight_now);
    weight_now = weight;
    bar.set_stage(name);
  };
  // B: segmentation.
  stage("segment", 60);
  Stopwatch clock;
  const auto range = std::minmax_element(volume.values.begin(), volume.values.end());
  rep.value_min = *range.first;
  rep.value_max = *range.second;
  segment::SegmentResult seg = segment::segment(volume, params.segment);
  rep.segment = seg.report;
  rep.seconds_segment = clock.seconds();
  if (seg.report.voxels == 0)
    throw InvalidInput(nothing_selected(where, volume, params.segment, seg.report, rep.value_min, rep.value_max));
  rep.warnings = seg.report.warnings;
  if (params.segment.threshold <= rep.value_min) {
    char text[200];
    std::snprintf(text, sizeof text, "the threshold %g %s is at or below the volume's minimum %g: everything is above it",
                  params.segment.threshold, volume.unit == ValueUnit::hounsfield ? "HU" : "(the volume's units)",
                  rep.value_min);
    rep.warnings.emplace_back(text);
  }
  if (volume.unit == ValueUnit::hounsfield) {
    for (std::size_t v = 0; v < volume.values.size(); ++v)
      if (seg.mask.labels[v] && volume.values[v] > params.metal_hu) {
        ++rep.metal_voxels;
        rep.metal_max_hu = std::max(rep.metal_max_hu, static_cast<double>(volume.values[v]));
      }
    if (rep.metal_voxels > 0) {
      char text[256];
      std::snprintf(text, sizeof text,
                    "metal: %zu selected voxels above %g HU (up to %g HU) are meshed as bone, and their streaks distort "
                    "the bone surface near them",
                    rep.metal_voxels, params.metal_hu, rep.metal_max_hu);
      rep.warnings.emplace_back(text);
    }
  }

  // C: contours and points.
  stage("contours", 40);
  clock.restart();
  pointcloud::ContourParams cp = params.contours;
  const bool have_level_set = !seg.level_set.empty() && seg.level_set.size() == g.voxel_count();
  if (params.contour_source_auto) {
    cp.source = (params.segment.method == segment::Method::chan_vese && have_level_set)
                    ? pointcloud::ContourParams::Source::level_set
                    : pointcloud::ContourParams::Source::grey;
    cp.iso_value = params.segment.threshold;
  }
  pointcloud::ContourResult pts = pointcloud::extract_points(volume, seg.mask, have_level_set ? &seg.level_set : nullptr, cp);
  rep.contours = pts.report;
  rep.points_raw = pts.cloud.size();
  rep.seconds_points = clock.seconds();
  if (pts.cloud.size() < 10) throw InvalidInput(where + ": the selected bone is too small to reconstruct (" +
                                                std::to_string(pts.cloud.size()) + " surface points)");
  release(seg.level_set);  // read by the contours only

  // E: normals, oriented by the mask's 3-D signed distance (§6.3).
  stage("normals", 50);
  clock.restart();
  // The field is sampled within a voxel of the points (half-pixel central differences), so the
  // distance is computed near the bone only; 4 voxels of margin leave room for cap samples.
  segment::BoxField sd = segment::signed_distance_near_mm(seg.mask, 4);
  const pointcloud::OrientationField field{&seg.mask.grid, &sd.values, true, &sd.box};
  pointcloud::NormalResult nr = pointcloud::estimate_normals(pts.cloud, &field, params.normals);
  rep.normals = nr.report;
  release(pts.cloud);  // the normals' output is the cloud from here on
  rep.seconds_normals = clock.seconds();

  // F: bilateral filter.
  stage("bilateral filter", 60);
  clock.restart();
  PointCloud filtered;
  if (params.use_bilateral) {
    pointcloud::BilateralParams bp = params.bilateral;
    if (params.bilateral_sigmas_from_pixels) {
      const double h = std::min(g.spacing_x_mm, g.spacing_y_mm);
      bp.sigma_c_mm = params.sigma_c_px * h;
      bp.sigma_s_mm = params.sigma_s_px * h;
    }
    bp.normals = params.normals;
    pointcloud::BilateralResult br = pointcloud::bilateral_filter(nr.cloud, &field, bp);
    rep.bilateral = br.report;
    rep.bilateral_run = true;
    rep.sigma_c_mm = bp.sigma_c_mm;
    rep.sigma_s_mm = bp.sigma_s_mm;
    filtered = std::move(br.cloud);
  } else {
    filtered = std::move(nr.cloud);
  }
  // The orientation field (a float per voxel of the bone's box: 300 MB on a 512 x 512 x 300
  // grid with parts everywhere) and the unfiltered cloud are not read after the filter.
  release(sd.values);
  release(nr.cloud);
  release(nr.kept);
  rep.points_filtered = filtered.size();
  rep.seconds_bilateral = clock.seconds();

  // F2: compensation of the slice profile and of the scanner's PSF (when given or estimated).
  stage("blur compensation", 100);
  pointcloud::BlurParams blur = pointcloud::blur_params_for_grid(params.blur, g, params.slice_profile);
  const double pixel = 0.5 * (g.spacing_x_mm + g.spacing_y_mm);
  if (!(params.blur.psf_sigma_mm > 0) && params.psf_mode != ReconstructParams::PsfMode::off) {
    rep.psf_estimate = pointcloud::estimate_psf(volume, filtered, params.psf_estimate);
    rep.psf_estimated = true;
    const pointcloud::PsfEstimate& e = rep.psf_estimate;
    char text[160] = "";
    if (!e.ok && e.sigma_mm > 0)
      std::snprintf(text, sizeof text, "not resolved: measured sigma %.3f mm is below 0.4 pixel", e.sigma_mm);
    else if (!e.ok)
      std::snprintf(text, sizeof text, "not measured: %zu of %zu profiles fitted (%zu needed)", e.fitted, e.profiles,
                    pointcloud::kMinPsfProfiles);
    else if (params.psf_mode == ReconstructParams::PsfMode::when_blurred && e.sigma_mm < params.psf_min_blur_px * pixel)
      std::snprintf(text, sizeof text, "sigma %.2f mm is %.2f pixels, below %.2f", e.sigma_mm, e.sigma_mm / pixel,
                    params.psf_min_blur_px);
    rep.psf_not_compensated_because = text;
    if (rep.psf_not_compensated_because.empty()) {
      rep.psf_compensated = true;
      blur.psf_sigma_mm = rep.psf_estimate.sigma_mm;
      blur.psf_sigma_axial_mm = rep.psf_estimate.sigma_axial_mm;
      blur.slice_thickness_mm = 0.0;  // the estimate's axial σ includes the slice profile
    }
  }
  if (blur.psf_sigma_mm > 0 || blur.slice_thickness_mm > 0) {
    clock.restart();
    pointcloud::BlurResult blurred = pointcloud::compensate_blur(filtered, blur);
    rep.blur = blurred.report;
    filtered = std::move(blurred.cloud);
    rep.seconds_blur = clock.seconds();
  }

  // Carrier: marching cubes of the selected mask (closed, same topology as the selection).
  clock.restart();
  mc::McParams mp = params.carrier;
  mc::McResult carrier = mc::marching_cubes(seg.mask, mp);
  rep.carrier = carrier.report;
  rep.carrier_genus = genus_of_all_shells(check::topology(carrier.mesh));
  rep.seconds_carrier = clock.seconds();

  // G + H: spherical cover, connectivity, optimisation.
  stage("cover and optimisation", 460);
  clock.restart();
  surface::SurfaceParams sp = params.surface;
  if (params.t_a_from_slice_step) sp.cover.t_a = g.nz >= 2 && g.mean_slice_step_mm() <= 0.6 ? 3.0 : 2.0;
  rep.t_a = sp.cover.t_a;
  surface::SurfaceResult surf = surface::reconstruct_surface(filtered, carrier.mesh, sp);
  rep.surface = surf.report;
  release(carrier.mesh.vertices);  // the carrier is read by the cover and the dual mesh only
  release(carrier.mesh.triangles);
  rep.seconds_surface = clock.seconds();
  rep.volume_surface_mm3 = check::signed_volume_mm3(surf.mesh);
  rep.volume_image_fit_mm3 = rep.volume_surface_mm3;
  // One line for a stage that moved the enclosed volume by more than the warning fraction.
  auto warn_volume_change = [&](const char* stage, double before, double after, const std::string& why) {
    if (!(std::abs(after - before) > params.volume_change_warn_fraction * std::abs(before))) return;
    std::string text = std::string(stage) + " changed the enclosed volume by " + percent_change(before, after);
    char figures[96];
    std::snprintf(figures, sizeof figures, " (%.1f -> %.1f cm3)", before / 1000.0, after / 1000.0);
    text += figures;
    if (!why.empty()) text += ": " + why;
    rep.warnings.push_back(std::move(text));
  };

  // H0: the surface fitted to the grey values through the imaging model, where the PSF is known.
  stage("image fit", 40);
  if (params.image_fit) {
    clock.restart();
    imagefit::ImageFitParams fp = params.image_fit_params;
    fp.sigma_mm = 0.0;
    if (rep.psf_compensated) {
      fp.sigma_mm = rep.psf_estimate.sigma_mm;  // the edge's: the PSF with the pixel's box
      fp.sigma_axial_mm = rep.psf_estimate.sigma_axial_mm;
    } else if (params.blur.psf_sigma_mm > 0) {
      // The given PSF with the pixel's box in-plane; along the slices what F2 compensated.
      const double s = params.blur.psf_sigma_mm;
      fp.sigma_mm = std::sqrt(s * s + pixel * pixel / 12.0);
      fp.sigma_axial_mm = rep.blur.sigma_axial_total_mm;
    }
    if (std::isnan(fp.foreign_above)) fp.foreign_above = params.segment.threshold;
    if (fp.sigma_mm > 0) {
      imagefit::ImageFitResult fitted = imagefit::fit_to_image(surf.mesh, volume, fp, &seg.mask);
      rep.image_fit = fitted.report;
      surf.mesh = std::move(fitted.mesh);
      if (rep.image_fit.refused) {
        rep.warnings.push_back("image fit " + rep.image_fit.why);
      } else {
        rep.volume_image_fit_mm3 = rep.volume_surface_mm3 + rep.image_fit.volume_change_mm3;
        warn_volume_change("the image fit", rep.volume_surface_mm3, rep.volume_image_fit_mm3, rep.image_fit.why);
      }
    } else {
      rep.image_fit.skipped_because = rep.psf_estimated ? "the PSF is not compensated: " + rep.psf_not_compensated_because
                                                        : std::string("the PSF is not known (--psf-sigma-mm S or auto)");
    }
    rep.seconds_image_fit = clock.seconds();
  }

  // Shells that the print gate would call tiny (a rib fragment whose smooth surface encloses
  // much less than its voxels, *measured* on LIDC2) are dropped, with the gate's own thresholds.
  rep.tiny_shells_dropped = drop_tiny_shells(surf.mesh, params.check);
  // To the patient frame (winding flipped for mirrored grids), then I: validity.
  rep.mirrored_grid = g.mirrored();
  result.mesh = to_patient_frame(std::move(surf.mesh), g);
  stage("repair", 160);
  // H2: local repair of what the optimisation left. repair_mesh() checks first and returns a
  // mesh that passes unchanged.
  if (params.repair_defects) {
    clock.restart();
    repair::RepairParams rp = params.repair;
    rp.check = params.check;
    repair::RepairResult fixed = repair::repair_mesh(result.mesh, rp);
    rep.repair_run = !fixed.report.input_passed_gate || fixed.report.changed;
    rep.repair = fixed.report;
    result.mesh = std::move(fixed.mesh);
    rep.seconds_repair = clock.seconds();
  }
  rep.volume_final_mm3 = check::signed_volume_mm3(result.mesh);
  warn_volume_change("the repair and the tiny-shell filter", rep.volume_image_fit_mm3, rep.volume_final_mm3, "");
  rep.vertices = result.mesh.vertices.size();
  rep.triangles = result.mesh.triangles.size();
  stage("check", 30);
  if (params.run_check) {
    clock.restart();
    rep.check = check::check_mesh(result.mesh, params.check);
    rep.check_run = true;
    rep.genus = genus_of_all_shells(rep.check.topology);
    rep.seconds_check = clock.seconds();
  }
  result.points = std::move(filtered);
  result.mask = std::move(seg.mask);
  rep.seconds_total = total.seconds();
  return result;
}

}  // namespace ctmesh::pipeline
