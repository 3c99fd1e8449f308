#pragma once
/// \file export_params.h
/// Options shared by every mesh writer of exporters/.

#include <array>
#include <string>
#include <vector>

namespace ctmesh::exporters {

/// Quality gate that export_mesh() applies before writing (check/check_mesh.h profiles).
enum class GateProfile {
  print,  ///< default: closed, manifold, outward oriented, no self-intersections, no degenerate faces or tiny shells
  fem,    ///< print + the radius-ratio / angle / near-fold thresholds of the fem profile
  none,   ///< no gate: the mesh is written as it is (the float32 check is still reported)
};

/// Options of export_mesh(), write_mesh() and the per-format writers.
struct ExportParams {
  /// export_mesh() only: gate the mesh must pass before anything is written. Default print.
  GateProfile gate = GateProfile::print;
  /// export_mesh() only: translate the mesh so that its bounding-box centre is at the origin
  /// (the offset is reported and appended to source_description). Default false: coordinates
  /// stay in the scanner (LPS) frame in mm.
  bool recenter = false;
  /// Optional colour per vertex, linear RGB with components in [0, 1] (curvature/curvature.h
  /// colour_map()); size 0 (default: no colours) or the mesh's vertex count. Written as glTF
  /// COLOR_0 (linear float), PLY `red green blue` (uchar, sRGB-encoded) and OBJ `v x y z r g b`
  /// (sRGB in [0, 1]); STL, OFF and 3MF ignore it.
  std::vector<std::array<float, 3>> vertex_colors;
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
