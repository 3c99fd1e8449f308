#pragma once
/// \file export_tets.h
/// write_tet_mesh(): picks the finite-element writer by lower-cased extension:
/// .inp (Abaqus / CalculiX), .vtu (ParaView), .msh (Gmsh).

#include <filesystem>
#include <string>
#include <vector>

#include "core/tet_mesh.h"
#include "exporters/fe_params.h"

namespace ctmesh::exporters {

/// \throws InvalidParameter for an unsupported extension (the message lists the supported ones).
void write_tet_mesh(const TetMesh& mesh, const std::filesystem::path& path, const FeExportParams& params = {});

std::vector<std::string> supported_tet_extensions();

}  // namespace ctmesh::exporters
