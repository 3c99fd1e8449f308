#pragma once
/// \file materials.h
/// HU-based material mapping for FE models, Bonemat-style (Taddei et al. 2004,
/// 2007): the CT value at each element gives an apparent density, the density a
/// Young's modulus by a power law, and the moduli are binned into a few materials.
///
/// Defaults: rho_app [g/cm^3] = density_intercept + density_slope * HU, clamped to
/// >= min_density (0.0012 g/cm^3 per HU maps 1500 HU to 1.8 g/cm^3, dense cortex,
/// and 200 HU to 0.24 g/cm^3, cancellous bone); E [MPa] = modulus_coefficient *
/// rho^modulus_exponent with Morgan et al. 2003's pooled-site law E = 6850 rho^1.49
/// (1.8 g/cm^3 -> 16.4 GPa). Both laws are calibration-dependent: set them from
/// the scanner's phantom calibration for real studies.

#include <nlohmann/json_fwd.hpp>

#include <vector>

#include "core/tet_mesh.h"
#include "core/volume.h"
#include "exporters/fe_params.h"

namespace ctmesh::tetmesh {

struct MaterialParams {
  int bins = 10;                       ///< number of materials, [1, 1000]
  double density_intercept_g_cm3 = 0.0;   ///< rho at 0 HU
  double density_slope_g_cm3_per_hu = 0.0012;  ///< d rho / d HU, > 0
  double min_density_g_cm3 = 0.01;     ///< lower clamp of rho, > 0
  double modulus_coefficient_mpa = 6850.0;  ///< c in E = c rho^d, > 0
  double modulus_exponent = 1.49;      ///< d in E = c rho^d, > 0
  double poisson_ratio = 0.3;          ///< nu of every bin, (-1, 0.5)
  /// Throws InvalidParameter naming the field.
  void validate() const;
};

struct MaterialReport {
  std::size_t tets = 0;
  std::size_t tets_outside_volume = 0;  ///< centroids outside the CT grid (sampled at the border)
  double hu_min = 0, hu_max = 0, hu_mean = 0;
  double modulus_min_mpa = 0, modulus_max_mpa = 0;
  std::vector<double> bin_modulus_mpa;   ///< modulus assigned to each bin (mean of its tets)
  std::vector<std::size_t> bin_tets;     ///< tets per bin
};

struct MaterialResult {
  std::vector<exporters::MaterialBin> bins;  ///< only non-empty bins, named BONE_<k>
  MaterialReport report;
};

/// Samples `ct` (trilinear, in its LPS frame) at each tet centroid of `mesh`
/// (mm, LPS) and bins the resulting moduli uniformly between their min and max.
/// \throws InvalidParameter for bad params, InvalidInput when `ct` is not in HU.
MaterialResult assign_hu_materials(const TetMesh& mesh, const Volume& ct, const MaterialParams& params = {});

/// Trilinear sample of `volume` at an LPS point (clamped to the grid; true slice positions).
double sample_trilinear(const Volume& volume, const Eigen::Vector3d& lps_mm, bool* inside = nullptr);

nlohmann::json to_json(const MaterialReport& report);

}  // namespace ctmesh::tetmesh
