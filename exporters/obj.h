#pragma once
/// \file obj.h
/// Wavefront OBJ writer (text).

#include <filesystem>

#include "core/mesh.h"
#include "exporters/export_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` as OBJ, atomically: a `#` header naming the source and the unit (mm),
/// `v x y z` lines (shortest round-trip decimal text, exact in double) and `f a b c`
/// lines with 1-based indices. `params.ascii` is ignored (OBJ is always text). With
/// ExportParams::vertex_colors the vertex lines are `v x y z r g b` (the common extension read by
/// MeshLab, Blender and trimesh; sRGB-encoded, three decimals).
/// \throws InvalidParameter if vertex_colors is neither empty nor one per vertex.
/// \throws InvalidInput if an index is out of range or a coordinate is not finite.
/// \throws IoError if the file cannot be written (no partial file is left).
void write_obj(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params = {});

}  // namespace ctmesh::exporters
