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
///
/// export_mesh() is the entry point of every command that writes a surface mesh (`ctmesh export`,
/// `ctmesh reconstruct -o`): it applies the quality gate (check/check_mesh.h), rounds the
/// vertices the way a float32 format stores them and checks the rounded mesh again, refuses a
/// failing mesh (GateFailed, no file written), then calls write_mesh(). write_mesh() itself is
/// the ungated dispatcher.

#include <nlohmann/json_fwd.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "check/check_mesh.h"
#include "core/mesh.h"
#include "exporters/export_params.h"

namespace ctmesh::exporters {

/// Writes `mesh` (mm, counter-clockwise seen from outside) to `path`, choosing the
/// format by the lower-cased extension; the file is written atomically.
/// \throws InvalidParameter if the extension is not supported (the message lists the supported ones).
/// \throws InvalidInput if the mesh has an out-of-range index or a non-finite coordinate.
/// \throws IoError if the file cannot be written (no partial file is left).
void write_mesh(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params = {});

/// What rounding the vertices to float32 does to a mesh (export_mesh(), float32_check()).
/// The rounded mesh is welded the way STL readers weld (exactly equal float32 positions become one
/// vertex) and checked again; every count is "added by the rounding" (rounded minus original).
struct Float32Check {
  bool applies = false;                    ///< the format stores float32 coordinates (STL, 3MF, glTF)
  std::string frame;                       ///< where the rounding happens: "mm" or "glTF m (0.001 * M * LPS)"
  std::size_t merged_vertices = 0;         ///< distinct vertices that round to the same float32 position
  std::size_t degenerate_faces_added = 0;  ///< faces that become degenerate (collapsed, zero area, ρ < 1e-3)
  std::size_t open_edges_added = 0;        ///< boundary edges added
  std::size_t non_manifold_edges_added = 0;  ///< edges with 3+ faces added
  std::size_t inconsistent_edges_added = 0;  ///< wrongly oriented edges added
  double max_rounding_error_mm = 0.0;      ///< largest coordinate change, mm
  /// Nothing added (true when the check does not apply).
  bool passed() const {
    return merged_vertices == 0 && degenerate_faces_added == 0 && open_edges_added == 0 &&
           non_manifold_edges_added == 0 && inconsistent_edges_added == 0;
  }
};

/// What export_mesh() did.
struct ExportReport {
  std::string format;                 ///< lower-cased extension without the dot: "stl", "glb", ...
  bool ascii = false;                 ///< text variant (STL/PLY with ExportParams::ascii; OBJ, OFF, glTF JSON)
  std::filesystem::path path;         ///< output file
  bool written = false;               ///< false when the mesh was refused
  std::uintmax_t bytes = 0;           ///< file size
  std::size_t vertices = 0;           ///< of the input mesh
  std::size_t triangles = 0;
  GateProfile gate_profile = GateProfile::print;
  bool gate_run = false;              ///< false for GateProfile::none
  check::GateResult gate;             ///< valid when gate_run
  double area_mm2 = 0.0;              ///< from the check
  double volume_mm3 = 0.0;            ///< signed, from the check
  Float32Check float32;
  bool recentred = false;
  Eigen::Vector3d offset_mm = Eigen::Vector3d::Zero();  ///< added to every vertex (−bbox centre) when recentred
  bool has_colors = false;            ///< per-vertex colours written (glTF, PLY, OBJ)
  std::string refusal;                ///< the reason when refused (also the GateFailed message)
};

/// Rounds the vertices to float32 in the frame of `format` ("stl", "3mf": mm; "glb", "gltf":
/// metres in the glTF frame, exporters/gltf.h) and compares the welded, rounded mesh with
/// `mesh` (check_mesh without the self-intersection test). For other formats `applies` is false.
Float32Check float32_check(const TriangleMesh& mesh, const std::string& format);

/// Gated export: validates `params`, recentres when asked, runs check_mesh() and apply_gate() with
/// GateParams::for_profile(params.gate) (skipped for GateProfile::none), runs float32_check(), and
/// writes with write_mesh() only when the gate passed and the float32 check passed (with
/// GateProfile::none both are only reported). A refused mesh leaves no file: an existing file at
/// `path` is left untouched. `report`, when given, is filled also when the mesh is refused.
/// \throws GateFailed naming the file and the first failed rule (or the float32 damage).
/// \throws InvalidParameter for an unsupported extension or vertex_colors of the wrong size / range.
/// \throws InvalidInput, IoError as write_mesh().
ExportReport export_mesh(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params = {},
                         ExportReport* report = nullptr);

/// "print" / "fem" / "none"; parse_gate_profile throws InvalidParameter on anything else.
std::string to_string(GateProfile profile);
GateProfile parse_gate_profile(const std::string& name);

nlohmann::json to_json(const Float32Check& check);
nlohmann::json to_json(const ExportReport& report);

/// One or two lines for the CLI: "wrote OUT (stl, 12.3 kB, V vertices, F triangles), gate print passed, float32 ok".
std::string format_report(const ExportReport& report);

/// The extensions write_mesh() accepts, lower case with the dot (".stl", ...).
std::vector<std::string> supported_mesh_extensions();

/// True when write_mesh() has a writer for the extension of `path`.
bool is_supported_mesh_path(const std::filesystem::path& path);

}  // namespace ctmesh::exporters
