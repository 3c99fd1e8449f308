#pragma once
/// \file tetrahedralize.h
/// Stage: closed surface mesh -> quality tetrahedral mesh, through TetGen 1.5
/// (Si 2015, "TetGen, a Delaunay-based quality tetrahedral mesh generator").
/// TetGen is AGPL-licensed and only this stage links it (tetgen.h stays in the .cpp).

#include <nlohmann/json_fwd.hpp>

#include <array>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/tet_mesh.h"

namespace ctmesh::tetmesh {

/// Parameters of tetrahedralize().
struct TetParams {
  /// Upper bound on the radius-edge ratio (circumradius / shortest edge) of every
  /// tetrahedron: TetGen's -q first value. Default 1.414; valid [1.0, 10].
  double radius_edge_ratio = 1.414;
  /// Lower bound on the dihedral angle in degrees (TetGen's -q second value).
  /// Default 0 = TetGen's own default (no dihedral bound beyond the ratio); valid [0, 30].
  double min_dihedral_deg = 0.0;
  /// Upper bound on every tetrahedron's volume in mm^3 (TetGen -a). 0 = unbounded; >= 0.
  double max_volume_mm3 = 0.0;
  /// Keep the surface triangulation exactly: no Steiner points on the boundary (TetGen -Y).
  /// Then the tetrahedra fill exactly the enclosed volume. Default true.
  bool preserve_surface = true;
  /// Throws InvalidParameter naming the field when a value is out of range.
  void validate() const;
};

/// Quality statistics of a tetrahedral mesh (also used on meshes from elsewhere).
struct TetQuality {
  std::size_t nodes = 0;
  std::size_t tets = 0;
  double radius_edge_min = 0, radius_edge_mean = 0, radius_edge_max = 0;
  /// Histogram of the radius-edge ratio: bins of 0.1 from 0.6 (the regular tet is 0.612) to 2.6; the last bin holds the rest.
  std::vector<std::size_t> radius_edge_histogram;
  double dihedral_min_deg = 0, dihedral_max_deg = 0;
  /// Histogram of all 6 dihedral angles per tet: 18 bins of 10 degrees over [0, 180].
  std::vector<std::size_t> dihedral_histogram;
  double volume_min_mm3 = 0, volume_max_mm3 = 0, volume_sum_mm3 = 0;
  std::size_t nonpositive_tets = 0;  ///< tets with volume <= 0 (inverted or flat)
};

/// What tetrahedralize() did.
struct TetReport {
  std::string switches;              ///< the TetGen switch string used
  TetQuality quality;
  std::size_t surface_triangles = 0;
  std::size_t boundary_faces = 0;    ///< boundary faces of the tet mesh (== surface_triangles when preserved)
  std::size_t regions = 0;           ///< closed shells / subdomains found
  std::size_t inverted_from_tetgen = 0;  ///< tets TetGen returned with negative orientation (re-oriented)
  double surface_volume_mm3 = 0;     ///< enclosed volume of the input surface (divergence theorem)
  double volume_relative_difference = 0;  ///< (sum of tet volumes - surface volume) / surface volume
  /// Regions TetGen filled that lie inside a cavity shell (generalised winding number 0 at
  /// a tet there); their tets are dropped so that cavities stay empty.
  std::size_t cavity_regions_removed = 0;
  double seconds = 0;                ///< wall time of tetrahedralize()
  double seconds_tetgen = 0;         ///< of it: TetGen in the child process, including the transfer back
  double seconds_boundary = 0;       ///< of it: boundary faces and regions
  double seconds_quality = 0;        ///< of it: tet_quality()
};

struct TetResult {
  TetMesh mesh;
  TetReport report;
};

/// Tetrahedralises the solid bounded by a closed, consistently outward-oriented,
/// self-intersection-free triangle mesh (run check::check_mesh with the fem
/// profile first). Several closed shells give several regions; a cavity (an inward shell
/// inside an outer one) stays empty. Boundary faces come from TetGen's neighbour list (-n).
/// \throws InvalidParameter for bad params, InvalidInput for an empty surface,
///         ExternalToolError when TetGen fails (code and TetGen's reason), or when
///         it produces no tetrahedra.
TetResult tetrahedralize(const TriangleMesh& surface, const TetParams& params = {});

/// Quality statistics of any tetrahedral mesh.
TetQuality tet_quality(const TetMesh& mesh);

nlohmann::json to_json(const TetQuality& quality);
nlohmann::json to_json(const TetReport& report);

}  // namespace ctmesh::tetmesh
