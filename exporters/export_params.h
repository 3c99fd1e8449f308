#pragma once
/// \file export_params.h
/// Options shared by every mesh writer of exporters/.

#include <string>

namespace ctmesh::exporters {

/// Options of write_mesh() and of the per-format writers.
struct ExportParams {
  /// Write the text variant where the format has one (STL, PLY); default false:
  /// binary STL and binary little-endian PLY. OBJ and OFF are always text.
  bool ascii = false;
  /// Free text naming where the mesh came from (input file, command); it goes into
  /// the STL header / solid name, a PLY comment and the OBJ header comment (OFF has none).
  /// Line breaks are replaced by spaces. Default empty.
  std::string source_description;
  /// Metadata of the formats that carry it (used by .3mf; title also names the glTF
  /// mesh/node). All default empty. title: empty = the output's file stem.
  std::string title;
  /// Free text such as "0.352 x 0.352 x 0.5 mm" (3MF ctmesh:VoxelSpacing); empty = omitted.
  std::string voxel_spacing;
  /// 3MF CreationDate, "YYYY-MM-DD" or "YYYY-MM-DDThh:mm:ssZ"; empty = now (UTC). Fix it
  /// for byte-identical output.
  std::string creation_date;
};

}  // namespace ctmesh::exporters
