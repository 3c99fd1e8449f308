#pragma once
/// \file threemf.h
/// 3MF writer (3MF Core Specification 1.2.3, no extensions).
///
/// The package is a zip (libzip, deflate) holding the three OPC parts a consumer needs:
/// `[Content_Types].xml`, `_rels/.rels` and `3D/3dmodel.model`. The model uses
/// `unit="millimeter"` and keeps the input coordinates as they are (millimetres in the LPS
/// patient frame; LPS is right-handed with +z superior, which matches the 3MF build
/// coordinate system with +z up, so no transform and no winding flip is needed).
///
/// The mesh is split into shells, the connected components (triangles joined through shared
/// edges; with per-triangle regions, the connected components of each region). Every outward
/// shell (positive signed volume) becomes one `<object type="model">`; every inward shell (a
/// cavity, negative volume) goes into the object of the smallest outward shell of its region
/// that encloses it (generalised winding number > 1/2 at a point of the cavity), so that it
/// stays a hole in its bone: a slicer would turn an inside-out object of its own into a solid
/// part. A cavity enclosed by nothing stays an object of its own. Cost: one winding-number
/// pass over a candidate enclosing shell (bounding boxes filter) per cavity.
/// With one object it is the build item itself; with several,
/// a `<components>` object named after the title groups them and is the one build item,
/// so a slicer loads the scan as one object with several parts.
///
/// Metadata written: Title, Application, CreationDate (well-known 3MF names) and
/// ctmesh:SourceSeries, ctmesh:VoxelSpacing (namespaced, as the core spec requires for
/// names it does not define).

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "exporters/export_params.h"

namespace ctmesh::exporters {

/// Parameters of write_3mf().
struct ThreeMfParams {
  /// `Title` metadata and the name of the grouping object; default empty = the file
  /// stem of the output path. Control characters are replaced by spaces.
  std::string title;
  /// `Application` metadata; default "ctmesh".
  std::string application = "ctmesh";
  /// `ctmesh:SourceSeries` metadata: where the mesh came from (series UID, input file);
  /// default empty = not written.
  std::string source_series;
  /// `ctmesh:VoxelSpacing` metadata, free text such as "0.352 x 0.352 x 0.5 mm";
  /// default empty = not written.
  std::string voxel_spacing;
  /// `CreationDate` metadata and the zip entries' modification time, "YYYY-MM-DD" or
  /// "YYYY-MM-DDThh:mm:ssZ" (UTC). Default empty = the current UTC time. Fix it to make
  /// the output byte-for-byte reproducible.
  std::string creation_date;
  /// Optional region label per triangle (size 0 or the mesh's triangle count, labels
  /// >= 0). Triangles of different regions never share an object. Default empty = one region.
  std::vector<int> triangle_regions;
  /// Optional object names per region label (index = label); a component of region r is
  /// named `region_names[r]` (plus " k" when the region has several components).
  /// Default empty = objects are named "<title> component k".
  std::vector<std::string> region_names;
  /// Deflate level of the zip entries, 1 (fastest) .. 9 (smallest); default 6.
  int deflate_level = 6;

  /// Throws InvalidParameter naming the field when creation_date is not one of the two
  /// accepted forms, a region label is negative or deflate_level is outside [1, 9].
  /// (The size of triangle_regions is checked by write_3mf() against the mesh.)
  void validate() const;
};

/// What write_3mf() wrote.
struct ThreeMfReport {
  std::size_t objects = 0;               ///< mesh objects written (outer shells with their cavities)
  std::size_t shells = 0;                ///< connected components (shells) found
  std::size_t vertices = 0;              ///< vertices written (summed over objects)
  std::size_t triangles = 0;             ///< triangles written
  std::size_t degenerate_dropped = 0;    ///< triangles with a repeated vertex index, not written
                                         ///< (the core spec forbids them)
  double signed_volume_mm3 = 0.0;        ///< divergence-theorem volume of what was written
  std::uintmax_t file_bytes = 0;         ///< size of the package
  std::string creation_date;             ///< the CreationDate that was written
};

/// Writes `mesh` (mm, LPS, counter-clockwise seen from outside) as a 3MF package at `path`,
/// atomically (core/atomic_file.h: temp file + rename, no partial file on failure).
/// \throws InvalidParameter if `params` is invalid.
/// \throws InvalidInput if the mesh has no triangle, an index out of range, a non-finite
///         coordinate, or triangle_regions has the wrong size.
/// \throws IoError if the file cannot be written.
/// \throws ExternalToolError if libzip fails to build the package.
ThreeMfReport write_3mf(const TriangleMesh& mesh, const std::filesystem::path& path,
                        const ThreeMfParams& params = {});

/// The write_mesh() table entry (exporters/export.h): write_3mf() with default ThreeMfParams
/// except source_series = ExportParams::source_description and title, voxel_spacing and
/// creation_date copied from ExportParams. ExportParams::ascii does not apply (3MF is always
/// XML in a zip).
void write_3mf(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params);

/// The report as JSON (for --report and --json).
nlohmann::json to_json(const ThreeMfReport& report);

}  // namespace ctmesh::exporters
