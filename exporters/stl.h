#pragma once
/// \file stl.h
/// STL writer (binary by default, ASCII on request).

#include <filesystem>

#include "core/mesh.h"
#include "exporters/export_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` as STL, atomically.
///
/// Binary (default): 80-byte header "ctmesh STL, units mm, source: <source_description>"
/// (cut to 80 bytes, zero padded), uint32 triangle count, then per triangle the unit
/// facet normal and three vertices as float32 little endian and a zero attribute word.
/// ASCII (`params.ascii`): "solid ctmesh_mm ..." with float32-exact coordinates, so the
/// binary and the ASCII file of a mesh read back to the same vertices.
/// Coordinates are millimetres; winding is kept (counter-clockwise seen from outside).
/// Degenerate triangles get a zero normal.
/// \throws InvalidInput if an index is out of range or a coordinate is not finite.
/// \throws IoError if the file cannot be written (no partial file is left).
void write_stl(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params = {});

}  // namespace ctmesh::exporters
