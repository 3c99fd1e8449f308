#pragma once
/// \file off.h
/// Object File Format (OFF) writer (text).

#include <filesystem>

#include "core/mesh.h"
#include "exporters/export_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` as OFF, atomically: "OFF", "V F 0", one "x y z" line per vertex (shortest round-trip decimal text) and one
/// "3 a b c" line per triangle (0-based). `params` is ignored: OFF is always text, and no
/// comment lines are written because several OFF readers (OpenMesh's) refuse them.
/// \throws InvalidInput if an index is out of range or a coordinate is not finite.
/// \throws IoError if the file cannot be written (no partial file is left).
void write_off(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params = {});

}  // namespace ctmesh::exporters
