#pragma once
/// \file inp.h
/// Abaqus / CalculiX input deck (.inp) of a tetrahedral mesh: nodes, C3D4 or
/// C3D10 elements, element sets per region, a node set of the surface nodes, the
/// outer surface in the solver's face numbering, and optional materials.
///
/// Sets written: ELSET=PART (all elements), ELSET=REGION_<n> (region n), NSET=SURFACE_NODES,
/// ELSET=OUTER_S1..S4 and *SURFACE, NAME=OUTER, TYPE=ELEMENT, and with materials
/// *SOLID SECTION per part or per bin (ELSET=MAT_<k>). Units: mm, N, MPa.
/// Face numbering (Abaqus C3D4/C3D10): S1 = (1,2,3), S2 = (1,4,2), S3 = (2,4,3), S4 = (3,4,1).
/// C3D10 mid-side nodes 5..10 sit on edges (1,2), (2,3), (3,1), (1,4), (2,4), (3,4).

#include <filesystem>

#include "core/tet_mesh.h"
#include "exporters/fe_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` as an INP deck (atomically). C3D10 when mesh.tet_mid_nodes is filled.
/// \throws InvalidInput for an empty or inconsistent mesh, IoError when the file cannot be written.
void write_inp(const TetMesh& mesh, const std::filesystem::path& path, const FeExportParams& params = {});

}  // namespace ctmesh::exporters
