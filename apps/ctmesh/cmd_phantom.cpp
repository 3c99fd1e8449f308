// `ctmesh phantom --shape S -o ph.nrrd`: writes a CT-like phantom volume (NRRD) and,
// beside it, ph.json with the analytic truth (shape, pose, exact volume / area, genus).

#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "commands.h"
#include "core/atomic_file.h"
#include "core/errors.h"
#include "io/write_nrrd.h"
#include "phantom/phantom.h"

namespace ctmesh::cli {

namespace {

struct PhantomOptions {
  std::string shape = "sphere";
  std::string output;
  std::string truth;
  std::string spacing = "0.352,0.352,1.0";
  std::string dims;
  std::string center;
  std::string semi_axes;
  double slice_thickness_mm = 0.0;
  double noise_hu = 20.0;
  double psf_mm = 0.0;
  double rotate_deg = 10.0;
  std::uint64_t seed = 1;
  double bone_hu = 1200.0;
  double tissue_hu = 40.0;
  double margin_mm = 4.0;
  int supersample = 4;
  double radius_mm = -1.0, major_radius_mm = -1.0, minor_radius_mm = -1.0, half_length_mm = -1.0, scale = -1.0;
  bool realistic = false;
  bool raw = false;
  double measure_step_mm = 0.0;
  int parts = 0;
  double part_gap_mm = 2.0;
  double outer_radius_mm = -1.0, thickness_mm = -1.0, half_angle_deg = -1.0;  // vault; < 0 = default
  double tilt_deg = -1.0;  // < 0 = the random rotation
  CommonOptions common;
};

// The vault's dimensions and the explicit tilt (issue 25's shell phantom at chosen tilts).
void apply_vault_options(const PhantomOptions& o, phantom::PhantomParams& p) {
  if (o.outer_radius_mm >= 0) p.dims.outer_radius_mm = o.outer_radius_mm;
  if (o.thickness_mm >= 0) p.dims.thickness_mm = o.thickness_mm;
  if (o.half_angle_deg >= 0) p.dims.half_angle_deg = o.half_angle_deg;
  if (o.tilt_deg >= 0) p.tilt_deg = o.tilt_deg;
}

void add_vault_options(CLI::App* cmd, PhantomOptions* opts) {
  cmd->add_option("--outer-radius-mm", opts->outer_radius_mm, "vault outer sphere radius (default 90)");
  cmd->add_option("--thickness-mm", opts->thickness_mm, "vault shell thickness, < outer radius (default 5)");
  cmd->add_option("--half-angle-deg", opts->half_angle_deg, "vault opening half-angle, (0, 150] (default 60)");
  cmd->add_option("--tilt-deg", opts->tilt_deg,
                  "Rotate by exactly this angle about the LPS x axis instead of --rotate-deg about a random axis: "
                  "the shape's local z (the vault's apex direction) then makes this angle with the slice normal; [0, 180]");
}

std::string fmt(double v, int prec = 6) {
  std::ostringstream s;
  s << std::setprecision(prec) << v;
  return s.str();
}

std::array<int, 3> parse_dims(const std::string& text) {
  const auto t = parse_triple(text, "--dims");
  std::array<int, 3> d{};
  for (int a = 0; a < 3; ++a) {
    const double v = t[static_cast<std::size_t>(a)];
    if (v < 1 || v > 100000 || v != static_cast<double>(static_cast<int>(v)))
      throw InvalidParameter("--dims: expected three positive integers NX,NY,NZ, got '" + text + "'");
    d[static_cast<std::size_t>(a)] = static_cast<int>(v);
  }
  return d;
}

std::filesystem::path truth_path_for(const std::filesystem::path& out) {
  std::filesystem::path p = out;
  return p.replace_extension(".json");
}

// Writes the volume and the truth file together: both are prepared as temporaries and renamed
// only when both are complete.
void write_volume_and_truth(const Volume& volume, const nlohmann::json& truth, const std::string& output,
                            const std::filesystem::path& truth_path, bool raw) {
  AtomicFile volume_file(output), truth_file(truth_path);
  io::WriteNrrdParams wp;
  wp.gzip = !raw;
  io::write_nrrd(volume, volume_file.temp_path(), wp);
  {
    std::ofstream out(truth_file.temp_path());
    out << std::setprecision(17) << truth.dump(2) << "\n";
    out.close();
    if (!out) throw IoError(truth_path.string() + ": cannot write the truth file");
  }
  volume_file.commit();
  truth_file.commit();
}

// `--parts N`: N disjoint posed copies of the shape in the --dims grid (issue 26's many-part
// benchmark volume).
void run_many_parts(const PhantomOptions& o, const phantom::PhantomParams& p) {
  if (o.dims.empty()) throw InvalidParameter("--parts needs --dims NX,NY,NZ: the parts are placed in a fixed grid");
  if (o.measure_step_mm > 0.0) throw InvalidParameter("--measure-step-mm measures one solid; it does not combine with --parts");
  phantom::ManyPartsParams mp;
  mp.base = p;
  mp.parts = o.parts;
  mp.gap_mm = o.part_gap_mm;
  if (o.scale >= 0) mp.scale = o.scale;
  const phantom::ManyPartsResult r = phantom::make_many_part_phantom(mp);
  const nlohmann::json truth = phantom::truth_to_json(r, mp);
  const std::filesystem::path truth_path = o.truth.empty() ? truth_path_for(o.output) : std::filesystem::path(o.truth);
  nlohmann::json report;
  report["output"] = o.output;
  report["truth"] = truth_path.string();
  report["shape"] = o.shape;
  report["parts"] = o.parts;
  report["phantom"] = phantom::to_json(r.report);
  report["exact_volume_mm3"] = truth["exact_volume_mm3"];
  report["exact_area_mm2"] = truth["exact_area_mm2"];
  report["genus"] = truth["genus"];
  write_volume_and_truth(r.volume, truth, o.output, truth_path, o.raw);

  std::ostringstream human;
  const auto& rep = r.report.phantom;
  human << "phantom " << o.parts << " x " << o.shape << " (scale " << fmt(r.report.scale, 4) << ", lattice "
        << r.report.lattice[0] << " x " << r.report.lattice[1] << " x " << r.report.lattice[2] << " cells of "
        << fmt(r.report.cell_mm[0], 4) << " x " << fmt(r.report.cell_mm[1], 4) << " x " << fmt(r.report.cell_mm[2], 4)
        << " mm): " << rep.dims_vox[0] << " x " << rep.dims_vox[1] << " x " << rep.dims_vox[2] << " voxels at "
        << fmt(p.spacing_mm[0]) << " x " << fmt(p.spacing_mm[1]) << " x " << fmt(p.spacing_mm[2]) << " mm (slice thickness "
        << fmt(rep.slice_thickness_mm) << " mm)\n"
        << "  each rotated " << fmt(p.rotate_deg) << " deg about its own random axis, noise " << fmt(p.noise_hu) << " HU\n"
        << "  exact volume " << fmt(rep.exact_volume_mm3, 8) << " mm^3 (sum of the parts), voxel sum "
        << fmt(rep.occupied_volume_mm3, 8) << " mm^3, area " << fmt(truth["exact_area_mm2"].get<double>(), 8)
        << " mm^2, genus " << truth["genus"].get<int>() << " in " << o.parts << " components\n"
        << "  " << rep.voxels_partial << " partial-volume voxels, " << fmt(rep.seconds, 3) << " s\n"
        << "  wrote " << o.output << " and " << truth_path.string() << "\n";
  emit_report(o.common, report, human.str());
}

void run_phantom(const PhantomOptions& o, const CLI::App& cmd) {
  apply_common_options(o.common);
  if (lower_extension(o.output) != ".nrrd")
    throw InvalidParameter("-o " + o.output + ": the phantom is written as NRRD, use a .nrrd file name");

  phantom::PhantomParams p;
  if (o.realistic) p = phantom::realistic_imaging(p);
  p.shape = phantom::shape_kind_from_string(o.shape);
  // Explicit options win over the --realistic preset.
  if (!o.realistic || cmd.count("--spacing") > 0) p.spacing_mm = parse_triple(o.spacing, "--spacing");
  if (!o.realistic || cmd.count("--noise-hu") > 0) p.noise_hu = o.noise_hu;
  if (!o.realistic || cmd.count("--psf-mm") > 0) p.psf_sigma_mm = o.psf_mm;
  p.slice_thickness_mm = o.slice_thickness_mm;
  p.rotate_deg = o.rotate_deg;
  p.seed = o.seed;
  p.bone_hu = o.bone_hu;
  p.tissue_hu = o.tissue_hu;
  p.margin_mm = o.margin_mm;
  p.supersample = o.supersample;
  if (!o.dims.empty()) p.dims_vox = parse_dims(o.dims);
  if (!o.center.empty()) {
    const auto c = parse_triple(o.center, "--center");
    p.center_lps_mm = Eigen::Vector3d(c[0], c[1], c[2]);
  }
  if (o.radius_mm >= 0) p.dims.radius_mm = o.radius_mm;
  if (o.major_radius_mm >= 0) p.dims.major_radius_mm = o.major_radius_mm;
  if (o.minor_radius_mm >= 0) p.dims.minor_radius_mm = o.minor_radius_mm;
  if (o.half_length_mm >= 0) p.dims.half_length_mm = o.half_length_mm;
  if (o.scale >= 0) p.dims.scale = o.scale;
  if (!o.semi_axes.empty()) p.dims.semi_axes_mm = parse_triple(o.semi_axes, "--semi-axes-mm");
  apply_vault_options(o, p);
  p.validate();
  if (o.parts > 0) {
    run_many_parts(o, p);
    return;
  }

  const phantom::PhantomResult r = phantom::make_phantom(p);
  nlohmann::json truth = phantom::truth_to_json(r, p);

  nlohmann::json report;
  report["output"] = o.output;
  const std::filesystem::path truth_path = o.truth.empty() ? truth_path_for(o.output) : std::filesystem::path(o.truth);
  report["truth"] = truth_path.string();
  report["shape"] = o.shape;
  report["phantom"] = phantom::to_json(r.report);
  report["exact_volume_mm3"] = r.truth.exact_volume_mm3();
  report["exact_area_mm2"] = r.truth.exact_area_mm2();
  report["genus"] = r.truth.genus();
  if (o.measure_step_mm > 0.0) {
    const phantom::SurfaceMeasure m = phantom::measure_surface(r.truth, o.measure_step_mm);
    const nlohmann::json mj = {{"step_mm", o.measure_step_mm},
                               {"volume_mm3", m.volume_mm3},
                               {"volume_half_step_mm3", m.volume_half_mm3},
                               {"volume_extrapolated_mm3", m.volume_extrapolated_mm3},
                               {"area_mm2", m.area_mm2},
                               {"area_half_step_mm2", m.area_half_mm2},
                               {"area_extrapolated_mm2", m.area_extrapolated_mm2},
                               {"relative_volume_difference", m.volume_extrapolated_mm3 / r.truth.exact_volume_mm3() - 1.0},
                               {"relative_area_difference", m.area_extrapolated_mm2 / r.truth.exact_area_mm2() - 1.0},
                               {"closure_residual_mm2", m.closure_residual_mm2},
                               {"seconds", m.seconds}};
    report["numerical_measure"] = mj;
    truth["numerical_measure"] = mj;
  }

  write_volume_and_truth(r.volume, truth, o.output, truth_path, o.raw);

  std::ostringstream human;
  const auto& rep = r.report;
  human << "phantom " << o.shape << ": " << rep.dims_vox[0] << " x " << rep.dims_vox[1] << " x " << rep.dims_vox[2]
        << " voxels at " << fmt(p.spacing_mm[0]) << " x " << fmt(p.spacing_mm[1]) << " x " << fmt(p.spacing_mm[2])
        << " mm (slice thickness " << fmt(rep.slice_thickness_mm) << " mm)\n"
        << "  rotation " << fmt(rep.rotation_angle_deg) << " deg about (" << fmt(rep.rotation_axis[0], 4) << ", "
        << fmt(rep.rotation_axis[1], 4) << ", " << fmt(rep.rotation_axis[2], 4) << "), PSF " << fmt(p.psf_sigma_mm)
        << " mm, noise " << fmt(p.noise_hu) << " HU\n"
        << "  exact volume " << fmt(r.truth.exact_volume_mm3(), 8) << " mm^3, voxel sum "
        << fmt(rep.occupied_volume_mm3, 8) << " mm^3, area " << fmt(r.truth.exact_area_mm2(), 8) << " mm^2, genus "
        << r.truth.genus() << "\n"
        << "  " << rep.voxels_partial << " partial-volume voxels, " << fmt(rep.seconds, 3) << " s\n"
        << "  wrote " << o.output << " and " << truth_path.string() << "\n";
  emit_report(o.common, report, human.str());
}

}  // namespace

void register_phantom(CLI::App& app) {
  auto opts = std::make_shared<PhantomOptions>();
  auto* cmd = app.add_subcommand(
      "phantom",
      "Write a CT-like phantom volume (NRRD) and its analytic truth (JSON beside it): bone in soft tissue, "
      "partial volume, slice integration, optional PSF, noise and a seeded random rotation");
  cmd->add_option("--shape", opts->shape, "sphere | torus | ellipsoid | capsule | cylinder | vertebra | vault")
      ->capture_default_str()
      ->check(CLI::IsMember({"sphere", "torus", "ellipsoid", "capsule", "cylinder", "vertebra", "vault"}));
  add_vault_options(cmd, opts.get());
  cmd->add_option("-o,--output", opts->output, "Output volume, .nrrd")->required();
  cmd->add_option("--truth", opts->truth, "Truth JSON (default: the output name with .json)");
  cmd->add_option("--spacing", opts->spacing, "Voxel spacing X,Y,Z in mm (Z = slice step), each > 0")->capture_default_str();
  cmd->add_option("--slice-thickness-mm", opts->slice_thickness_mm, "Slice thickness in mm; 0 = slice step")
      ->capture_default_str();
  cmd->add_option("--noise-hu", opts->noise_hu, "Gaussian noise std. dev. in HU, >= 0")->capture_default_str();
  cmd->add_option("--psf-mm", opts->psf_mm, "Gaussian PSF sigma in mm, >= 0 (0 = none)")->capture_default_str();
  cmd->add_flag("--realistic", opts->realistic,
                "Realistic imaging preset: PSF 0.5 mm, noise 60 HU, 1.0 mm slices (explicit options win)");
  cmd->add_option("--rotate-deg", opts->rotate_deg, "Rotation angle about a random axis, [0, 180] deg")
      ->capture_default_str();
  cmd->add_option("--seed", opts->seed, "Seed of the rotation axis and the noise")->capture_default_str();
  cmd->add_option("--bone-hu", opts->bone_hu, "Bone value in HU")->capture_default_str();
  cmd->add_option("--tissue-hu", opts->tissue_hu, "Soft-tissue (background) value in HU")->capture_default_str();
  cmd->add_option("--margin-mm", opts->margin_mm, "Margin around the shape's bounding box in mm, >= 0")
      ->capture_default_str();
  cmd->add_option("--supersample", opts->supersample, "Partial-volume subsamples per voxel along x and y, [1, 32]")
      ->capture_default_str();
  cmd->add_option("--dims", opts->dims, "Fixed grid size NX,NY,NZ (shape centred, must fit); default from the margin");
  cmd->add_option("--center", opts->center, "LPS position (mm) of the shape's local origin; default 0,0,0");
  cmd->add_option("--radius-mm", opts->radius_mm, "sphere / capsule / cylinder radius (default 10)");
  cmd->add_option("--major-radius-mm", opts->major_radius_mm, "torus major radius (default 12)");
  cmd->add_option("--minor-radius-mm", opts->minor_radius_mm, "torus tube radius (default 4)");
  cmd->add_option("--semi-axes-mm", opts->semi_axes, "ellipsoid semi-axes A,B,C (default 12,9,6)");
  cmd->add_option("--half-length-mm", opts->half_length_mm, "capsule segment / cylinder half length (default 10)");
  cmd->add_option("--scale", opts->scale,
                  "vertebra scale (default 1: about 44 mm wide; with --parts, default: the largest that fits)");
  cmd->add_option("--parts", opts->parts,
                  "Place this many disjoint, seeded, each randomly rotated copies of the shape in the --dims grid "
                  "(one per cell of a lattice; e.g. 45 vertebrae in 512,512,300 at 0.352,0.352,0.5 mm); "
                  "the truth JSON lists the parts")
      ->check(CLI::Range(1, 10000));
  cmd->add_option("--part-gap-mm", opts->part_gap_mm,
                  "With --parts: least distance between the parts' bounding boxes in mm, > the voxel footprint")
      ->capture_default_str();
  cmd->add_flag("--raw", opts->raw, "Write the NRRD without gzip");
  cmd->add_option("--measure-step-mm", opts->measure_step_mm,
                  "Also measure volume and area numerically (marching tetrahedra at this step and half of it) "
                  "and report them next to the exact values; slow below 0.1 mm");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts, cmd]() { run_phantom(*opts, *cmd); });
}

}  // namespace ctmesh::cli
