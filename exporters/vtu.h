#pragma once
/// \file vtu.h
/// VTK XML unstructured grid (.vtu, ParaView) of a tetrahedral mesh: VTK_TETRA (10)
/// or VTK_QUADRATIC_TETRA (24) cells, with the cell data array "region".

#include <filesystem>

#include "core/tet_mesh.h"
#include "exporters/fe_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` as ASCII VTU (atomically).
void write_vtu(const TetMesh& mesh, const std::filesystem::path& path, const FeExportParams& params = {});

}  // namespace ctmesh::exporters
