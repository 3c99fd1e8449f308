#include "tetmesh/materials.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "core/errors.h"

namespace ctmesh::tetmesh {

void MaterialParams::validate() const {
  auto bad = [](const std::string& field, double v) {
    std::ostringstream s;
    s << "MaterialParams." << field << " = " << v << " is out of range";
    throw InvalidParameter(s.str());
  };
  if (bins < 1 || bins > 1000) bad("bins", bins);
  if (!(density_slope_g_cm3_per_hu > 0)) bad("density_slope_g_cm3_per_hu", density_slope_g_cm3_per_hu);
  if (!std::isfinite(density_intercept_g_cm3)) bad("density_intercept_g_cm3", density_intercept_g_cm3);
  if (!(min_density_g_cm3 > 0)) bad("min_density_g_cm3", min_density_g_cm3);
  if (!(modulus_coefficient_mpa > 0)) bad("modulus_coefficient_mpa", modulus_coefficient_mpa);
  if (!(modulus_exponent > 0)) bad("modulus_exponent", modulus_exponent);
  if (!(poisson_ratio > -1 && poisson_ratio < 0.5)) bad("poisson_ratio", poisson_ratio);
}

double sample_trilinear(const Volume& volume, const Eigen::Vector3d& lps_mm, bool* inside) {
  return volume.sample_grid_mm(volume.grid.to_grid(lps_mm), inside);
}

MaterialResult assign_hu_materials(const TetMesh& mesh, const Volume& ct, const MaterialParams& params) {
  params.validate();
  if (ct.unit != ValueUnit::hounsfield)
    throw InvalidInput((ct.source.empty() ? std::string("volume") : ct.source) +
                       ": HU-based materials need a volume in Hounsfield units (this one is in raw scanner units)");
  MaterialResult result;
  MaterialReport& rep = result.report;
  rep.tets = mesh.tets.size();
  std::vector<double> modulus(mesh.tets.size());
  rep.hu_min = std::numeric_limits<double>::infinity();
  rep.hu_max = -rep.hu_min;
  double hu_sum = 0;
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int v : mesh.tets[t]) c += mesh.nodes[static_cast<std::size_t>(v)];
    c /= 4.0;
    bool inside = false;
    const double hu = sample_trilinear(ct, c, &inside);
    if (!inside) ++rep.tets_outside_volume;
    rep.hu_min = std::min(rep.hu_min, hu);
    rep.hu_max = std::max(rep.hu_max, hu);
    hu_sum += hu;
    const double rho = std::max(params.min_density_g_cm3, params.density_intercept_g_cm3 + params.density_slope_g_cm3_per_hu * hu);
    modulus[t] = params.modulus_coefficient_mpa * std::pow(rho, params.modulus_exponent);
  }
  if (mesh.tets.empty()) return result;
  rep.hu_mean = hu_sum / static_cast<double>(mesh.tets.size());
  rep.modulus_min_mpa = *std::min_element(modulus.begin(), modulus.end());
  rep.modulus_max_mpa = *std::max_element(modulus.begin(), modulus.end());
  const double width = (rep.modulus_max_mpa - rep.modulus_min_mpa) / params.bins;
  std::vector<std::vector<int>> members(static_cast<std::size_t>(params.bins));
  for (std::size_t t = 0; t < modulus.size(); ++t) {
    const int b = width > 0 ? std::min(params.bins - 1, static_cast<int>((modulus[t] - rep.modulus_min_mpa) / width)) : 0;
    members[static_cast<std::size_t>(b)].push_back(static_cast<int>(t));
  }
  for (std::size_t b = 0; b < members.size(); ++b) {
    if (members[b].empty()) continue;
    double sum = 0;
    for (int t : members[b]) sum += modulus[static_cast<std::size_t>(t)];
    exporters::MaterialBin bin;
    bin.material.name = "BONE_" + std::to_string(result.bins.size() + 1);
    bin.material.youngs_modulus_mpa = sum / static_cast<double>(members[b].size());
    bin.material.poisson_ratio = params.poisson_ratio;
    bin.tets = members[b];
    rep.bin_modulus_mpa.push_back(bin.material.youngs_modulus_mpa);
    rep.bin_tets.push_back(members[b].size());
    result.bins.push_back(std::move(bin));
  }
  return result;
}

nlohmann::json to_json(const MaterialReport& r) {
  return {{"tets", r.tets}, {"tets_outside_volume", r.tets_outside_volume},
          {"hu", {{"min", r.hu_min}, {"max", r.hu_max}, {"mean", r.hu_mean}}},
          {"modulus_mpa", {{"min", r.modulus_min_mpa}, {"max", r.modulus_max_mpa}}},
          {"bin_modulus_mpa", r.bin_modulus_mpa}, {"bin_tets", r.bin_tets}};
}

}  // namespace ctmesh::tetmesh
