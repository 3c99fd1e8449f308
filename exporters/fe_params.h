#pragma once
/// \file fe_params.h
/// Options shared by the finite-element writers (INP, VTU, MSH).

#include <string>
#include <vector>

namespace ctmesh::exporters {

/// One linear-elastic isotropic material.
struct Material {
  std::string name = "CORTICAL_BONE";  ///< material name (letters, digits, '_')
  double youngs_modulus_mpa = 17000.0; ///< E in MPa; default 17 GPa, cortical bone
  double poisson_ratio = 0.3;          ///< nu, (-1, 0.5)
};

/// Element set with its own material (HU-based material bins, Bonemat-style).
struct MaterialBin {
  Material material;
  std::vector<int> tets;  ///< 0-based tet indices in this bin
};

/// Options of write_inp(), write_vtu() and write_msh().
struct FeExportParams {
  /// Free text naming the source (input file, command line); goes into *HEADING / comments.
  std::string source_description;
  /// Frame description written to the header (units are always mm, N, MPa).
  std::string frame_description = "LPS patient frame (x left, y posterior, z superior)";
  /// Write *MATERIAL / *SOLID SECTION for the whole part (INP only); default true.
  bool write_material = true;
  Material material;  ///< used when `bins` is empty
  /// HU-based material bins (INP only): one ELSET, *MATERIAL and *SOLID SECTION per bin;
  /// every tet must be in exactly one bin. Empty = one material for the part.
  std::vector<MaterialBin> bins;
  /// Gmsh MSH version: 4.1 (default) or 2.2.
  double msh_version = 4.1;
};

}  // namespace ctmesh::exporters
