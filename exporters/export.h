#pragma once
/// \file export.h
/// write_mesh(): picks the mesh writer by the output's lower-cased extension.
///
/// Supported: .stl (binary; ASCII with ExportParams::ascii), .ply (binary little
/// endian; ASCII with ascii), .obj, .off, .3mf (exporters/threemf.h: millimetres,
/// one object per connected component), .glb and .gltf (exporters/gltf.h: metres,
/// +Y up, LPS rotated as documented there). To add a format, add its writer to the
/// table in export.cpp (one line); supported_mesh_extensions() and the error
/// message follow from that table.

#include <filesystem>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "exporters/export_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` (mm, counter-clockwise seen from outside) to `path`, choosing the
/// format by the lower-cased extension; the file is written atomically.
/// \throws InvalidParameter if the extension is not supported (the message lists the supported ones).
/// \throws InvalidInput if the mesh has an out-of-range index or a non-finite coordinate.
/// \throws IoError if the file cannot be written (no partial file is left).
void write_mesh(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params = {});

/// The extensions write_mesh() accepts, lower case with the dot (".stl", ...).
std::vector<std::string> supported_mesh_extensions();

/// True when write_mesh() has a writer for the extension of `path`.
bool is_supported_mesh_path(const std::filesystem::path& path);

}  // namespace ctmesh::exporters
