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
  /// the STL header / solid name, PLY and OFF comments and the OBJ header comment.
  /// Line breaks are replaced by spaces. Default empty.
  std::string source_description;
};

}  // namespace ctmesh::exporters
