#pragma once
/// \file gltf.h
/// glTF 2.0 writer: binary `.glb` (default) or `.gltf` JSON with the buffer embedded as a
/// base64 data URI, written with tinygltf (Debian libtinygltf, linked privately).
///
/// Units and frame. glTF uses metres, is right-handed, +Y is up and the front of an asset
/// faces +Z. The input is in millimetres in the LPS patient frame (x to the patient's Left,
/// y Posterior, z Superior). A position is written as
///
///     p_gltf [m] = 0.001 * M * p_lps [mm],   M = | 1  0  0 |
///                                                | 0  0  1 |
///                                                | 0 -1  0 |
///
/// i.e. glTF +X = patient left, +Y = superior (up), +Z = anterior (the patient faces +Z, the
/// glTF "front"). M is a proper rotation (det M = +1, M M^T = I): a 90 degree turn about the
/// x axis, so counter-clockwise triangles stay counter-clockwise and outward normals stay
/// outward. (Equivalently: LPS -> RAS is diag(-1,-1,1); RAS -> glTF is (x,y,z) -> (-x, z, y).)
/// The scale is recorded in asset.extras.unit_scale = "1 glTF unit = 1 m; source coordinates
/// in mm, LPS" together with the matrix.
///
/// Content: one scene, one node, one mesh with one indexed triangle primitive: POSITION
/// (float32, accessor min/max taken from the float32 values written), NORMAL (area-weighted
/// vertex normals computed in the glTF frame, unit length), optional COLOR_0 (float32 RGB),
/// indices as uint16 when every index fits below 65535 (the primitive-restart value) and
/// uint32 otherwise; one PBR material; asset.generator = "ctmesh".

#include <nlohmann/json_fwd.hpp>

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "exporters/export_params.h"

namespace ctmesh::exporters {

/// The rotation M from LPS to the glTF axes documented above (without the mm -> m scale).
Eigen::Matrix3d lps_to_gltf_rotation();

/// Parameters of write_gltf().
struct GltfParams {
  /// Optional linear RGB colour per vertex, components in [0, 1]; written as COLOR_0 and
  /// the material's base colour becomes white so the colours show unmodified. Size 0 (default,
  /// no COLOR_0) or the mesh's vertex count. curvature::colour_map() (curvature/curvature.h)
  /// turns mean curvature or radius-ratio quality into such colours.
  std::vector<std::array<float, 3>> vertex_colors;
  /// Name of the mesh and node; default empty = the file stem of the output path.
  std::string name;
  /// asset.extras.source: where the mesh came from (input file, series); default empty = omitted.
  std::string source;

  /// Throws InvalidParameter naming the entry when a colour component is outside [0, 1] or
  /// not finite. (The size of vertex_colors is checked by write_gltf() against the mesh.)
  void validate() const;
};

/// What write_gltf() wrote.
struct GltfReport {
  bool binary = true;                  ///< GLB (true) or .gltf with a data URI (false)
  std::size_t vertices = 0;            ///< vertices written (all input vertices)
  std::size_t triangles = 0;           ///< triangles written
  std::size_t degenerate_dropped = 0;  ///< triangles with a repeated vertex index, not written
  int index_bits = 32;                 ///< 16 or 32
  bool has_colors = false;             ///< COLOR_0 written
  std::array<double, 3> min_m{};       ///< POSITION accessor min, metres, glTF frame
  std::array<double, 3> max_m{};       ///< POSITION accessor max, metres, glTF frame
  std::uintmax_t file_bytes = 0;       ///< size of the file
};

/// Writes `mesh` (mm, LPS, counter-clockwise seen from outside) as glTF 2.0 at `path`:
/// JSON `.gltf` with an embedded buffer when the lower-cased extension is ".gltf", binary GLB
/// otherwise. Written atomically (temp file + rename).
/// \throws InvalidParameter if `params` is invalid.
/// \throws InvalidInput if the mesh has no triangle, an index out of range, a non-finite
///         coordinate (also after the conversion to float32 metres), more than 2^32 - 1
///         vertices, or vertex_colors has the wrong size.
/// \throws IoError if the file cannot be written.
/// \throws ExternalToolError if tinygltf fails to serialise the model.
GltfReport write_gltf(const TriangleMesh& mesh, const std::filesystem::path& path, const GltfParams& params = {});

/// The write_mesh() table entry (exporters/export.h): write_gltf() with default GltfParams
/// except source = ExportParams::source_description, name = ExportParams::title and
/// vertex_colors = ExportParams::vertex_colors.
/// ExportParams::ascii does not apply (the extension chooses .glb or .gltf).
void write_gltf(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params);

/// The report as JSON (for --report and --json).
nlohmann::json to_json(const GltfReport& report);

}  // namespace ctmesh::exporters
