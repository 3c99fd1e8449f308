#pragma once
/// \file ply.h
/// PLY writer (binary little endian by default, ASCII on request).

#include <filesystem>

#include "core/mesh.h"
#include "exporters/export_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` as PLY 1.0, atomically: `element vertex` with `property double x/y/z`
/// (mm) and `element face` with `property list uchar int vertex_indices`; a
/// `comment units mm` and a `comment source ...` line. Binary little endian by default,
/// `format ascii 1.0` when `params.ascii` (shortest round-trip decimal text). Vertex
/// positions are written in double precision, so a round trip is exact (PLY is therefore not
/// a float32 format for export_mesh()'s float32 check). With ExportParams::vertex_colors,
/// `property uchar red/green/blue` follow the coordinates (8-bit sRGB encoding of the linear colours).
/// \throws InvalidParameter if vertex_colors is neither empty nor one per vertex.
/// \throws InvalidInput if an index is out of range or a coordinate is not finite.
/// \throws IoError if the file cannot be written (no partial file is left).
void write_ply(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params = {});

}  // namespace ctmesh::exporters
