#pragma once
/// \file msh.h
/// Gmsh mesh file (.msh), ASCII, version 4.1 (default) or 2.2: one volume entity
/// and physical group per region (physical tag = region id, name "REGION_<n>"),
/// tetrahedra of type 4 (linear) or 11 (quadratic, Gmsh node order).

#include <filesystem>

#include "core/tet_mesh.h"
#include "exporters/fe_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` as Gmsh MSH (atomically); params.msh_version selects 4.1 or 2.2.
void write_msh(const TetMesh& mesh, const std::filesystem::path& path, const FeExportParams& params = {});

}  // namespace ctmesh::exporters
