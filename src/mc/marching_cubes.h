#pragma once
/// \file marching_cubes.h
/// Marching-cubes reference surface of a CT volume or a mask (ALGORITHMS §11.1, §4.1).
///
/// Properties of every output (verified by the tests on all 256 cube configurations,
/// random volumes and analytic phantoms):
/// * closed: the volume is padded virtually by one background voxel on every side, so
///   surfaces cut by the volume border are capped half a voxel outside the outermost samples
///   (vertices on edges to the padding sit at the edge midpoint; the padding slices are one
///   first / last slice step outside, or half the smaller pixel spacing for a single slice);
/// * a 2-manifold, consistently and outwardly oriented (positive signed volume of every outer
///   shell, counter-clockwise seen from outside), with no duplicate triangles and no two
///   vertices at the same position;
/// * crack-free: on a cube face with two diagonal inside corners the inside corners are
///   separated (foreground 6-connected, the rule of ALGORITHMS §11.1 for masks, also used for
///   grey values), the same decision in both cubes sharing the face. Each cube's surface is one
///   disk per closed loop of face segments, triangulated without chords between two vertices of
///   one cube face, so every mesh edge has exactly two triangles;
/// * vertices shared by cube-edge id, never welded by coordinates.
///
/// Inside is `value >= threshold` (bone brighter than its surroundings). Coordinates are mm in
/// the GRID frame of core/volume.h (true slice positions: vertex z is interpolated between the
/// actual positions of the two slices, so uneven slice spacing is kept); map them to LPS with
/// to_patient_frame(), which also fixes the winding of mirrored grids.

#include <nlohmann/json_fwd.hpp>

#include <cstddef>

#include "core/mesh.h"
#include "core/volume.h"

namespace ctmesh::mc {

/// Parameters of marching_cubes().
struct McParams {
  /// Iso value in the volume's units (HU for ValueUnit::hounsfield); inside = value >= threshold.
  /// Default 200 HU (cancellous bone, ALGORITHMS §14 / data SOURCES.md). Must be finite.
  /// Ignored for a Mask (inside = label != 0).
  double threshold = 200.0;
  /// How vertices are placed on cube edges.
  enum class Mode {
    grey,    ///< linear interpolation of the grey values at the threshold (sub-voxel; default)
    binary,  ///< threshold first, then every vertex at the edge midpoint (MC on the binary mask, iso 0.5)
  };
  Mode mode = Mode::grey;  ///< default grey: far more accurate than binary (ALGORITHMS §4.1, measured)
  /// Keep only the component with the largest signed volume. Default false.
  bool keep_largest_component = false;
  /// Drop components whose |signed volume| is below this (mm³), >= 0; 0 (default) keeps all.
  /// Applied before keep_largest_component.
  double min_component_volume_mm3 = 0.0;
  /// Grey mode: the interpolation parameter along a cube edge is clamped to
  /// [t_clamp, 1 - t_clamp], so a sample equal to the threshold never puts two vertices of the
  /// cubes around it on the same point (no zero-area triangles). In (0, 0.1]; default 1e-3
  /// (at most 0.1 % of a voxel edge of displacement).
  double t_clamp = 1e-3;

  /// \throws InvalidParameter naming the field when a value is out of its documented range.
  void validate() const;
};

/// What marching_cubes() did.
struct McReport {
  std::size_t voxels = 0;             ///< samples of the input (without padding)
  std::size_t vertices = 0;           ///< vertices of the output mesh
  std::size_t triangles = 0;          ///< triangles of the output mesh
  int components = 0;                 ///< edge-connected components before filtering
  int components_kept = 0;            ///< components in the output
  int components_dropped = 0;         ///< components removed by the two filters
  std::size_t triangles_dropped = 0;  ///< triangles of the removed components
  double area_mm2 = 0.0;              ///< surface area of the output
  double volume_mm3 = 0.0;            ///< signed volume of the output (divergence theorem)
  double min_triangle_area_mm2 = 0.0; ///< smallest triangle area of the output (0 if empty)
  double extract_seconds = 0.0;       ///< wall time of the surface extraction alone
  double seconds = 0.0;               ///< total wall time including component filtering and measures
  double mvoxel_per_second = 0.0;     ///< voxels / extract_seconds / 1e6
  bool binary = false;                ///< vertices at edge midpoints (binary mode or Mask input)
  double threshold = 0.0;             ///< iso value used (0.5 for a Mask)
};

struct McResult {
  TriangleMesh mesh;  ///< grid frame, mm, outward, closed 2-manifold
  McReport report;
};

/// Marching cubes on the grey values (or, with Mode::binary, on the thresholded volume).
/// Parallel over slabs of slices (TBB).
/// \throws InvalidParameter if `params` is invalid; InvalidInput if the volume is invalid.
McResult marching_cubes(const Volume& volume, const McParams& params = {});

/// Marching cubes on a mask: inside = label != 0, vertices at edge midpoints (iso 0.5).
/// `params.threshold` and `params.mode` are ignored; the component filters apply.
/// \throws InvalidParameter if `params` is invalid; InvalidInput if the grid or the label count is invalid.
McResult marching_cubes(const Mask& mask, const McParams& params = {});

/// Marching cubes on the grey values, restricted to a region: samples farther than
/// `margin_voxels` voxels (chessboard distance in index space) from every labelled voxel of
/// `region` are treated as below the threshold, and so are those of the margin that are not
/// connected to a labelled voxel above the threshold (6-connected, MC's foreground rule): the
/// edge of a neighbouring structure, not the region's surface (*measured* on LIDC2 at 120 HU:
/// 1,152 such shells, 0.9 % of the volume, without this rule). This is the marching-cubes reference of one
/// selected bone (the couch, the table and other bones above the threshold are left out), at
/// the sub-voxel accuracy of grey-value MC. `region` must have the volume's grid dimensions.
/// \throws InvalidParameter if `params` is invalid or margin_voxels < 1; InvalidInput if the
///         volume is invalid or the region's dimensions differ.
McResult marching_cubes_within(const Volume& volume, const Mask& region, int margin_voxels, const McParams& params = {});

nlohmann::json to_json(const McReport& report);

}  // namespace ctmesh::mc
