#pragma once
/// \file compare.h
/// Evaluation of meshes against a reference mesh and against a phantom's analytic truth
/// (ALGORITHMS §12): measures (V, F, χ, components, genus, bounding box, area, volume, from
/// check/), one-sided Hausdorff distances mesh → reference (max, mean, RMS) and the symmetric
/// one, the distance to the true surface and the angle between face normals and true normals,
/// and radius-ratio statistics. `ctmesh compare` prints the result as the paper's tables.
/// terrace_index() measures how much a surface knows where the slices are (issue #25).
///
/// Sampling (§12.1), identical for every mesh and printed with the results:
/// * area samples: per triangle t, ⌊A_t ρ_s⌋ points plus one more with probability equal to the
///   fractional part, at (1−√r1) a + √r1 (1−r2) b + √r1 r2 c with r1, r2 uniform; the random
///   numbers of face f come from a SplitMix64 stream seeded by (seed, f), so samples do not
///   depend on the thread count. They are area-uniform, so plain means over them are
///   area-weighted means over the surface.
/// * vertex samples: every vertex used by a triangle (CompareParams::include_vertices).
/// * statistics: max over vertex and area samples; mean and RMS over the area samples only
///   (over the vertex samples when a mesh is so small that it got no area sample).
/// Distances are exact point-to-triangle distances (closest point on a triangle, Ericson 2005,
/// §5.1.5), found with the AABB tree of src/check (nearest-box-first search, warm-started with
/// the previous sample's face), in parallel with TBB. Frames: the meshes and the truth must be
/// in the same frame; `ctmesh mc`, `ctmesh reconstruct` and the phantom truth are all LPS mm.

#include "check/check_mesh.h"
#include "check/measures.h"
#include "core/mesh.h"
#include "core/volume.h"
#include "phantom/phantom.h"

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace ctmesh::compare {

/// Parameters of compare_meshes() and of the sampling functions.
struct CompareParams {
  /// Area-sample density ρ_s in samples per mm², > 0. Default 20 (§12.1: ≥ 20; about 10⁵
  /// samples for a C1 vertebra).
  double samples_per_mm2 = 20.0;
  bool include_vertices = true;  ///< add every referenced vertex to the samples (for the max); default true
  std::uint64_t seed = 1;        ///< seed of the area samples (fixed: identical runs give identical numbers)
  bool symmetric = true;         ///< also measure reference → mesh and report H = max of both; default true
  int radius_ratio_bins = 20;    ///< radius-ratio histogram bins over [0, 1], in [1, 1000]; default 20 (width 0.05)
  /// Refuse a mesh that would get more area samples than this (memory guard: 24 bytes each). > 0.
  std::size_t max_samples = 200'000'000;

  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// Points on a mesh: the area samples first, then the vertex samples.
struct SurfaceSamples {
  std::vector<Eigen::Vector3d> points;  ///< mm
  std::vector<int> faces;               ///< face of each area sample (size area_samples)
  std::size_t area_samples = 0;
  std::size_t vertex_samples = 0;
};

/// Samples `mesh` as described in the file comment. Triangles with an invalid index are skipped.
/// \throws InvalidParameter if `params` is invalid or the sample count exceeds max_samples.
SurfaceSamples sample_surface(const TriangleMesh& mesh, const CompareParams& params = {});

/// Exact unsigned distance from points to a triangle mesh (an AABB tree over its triangles).
/// Triangles with an out-of-range index or a non-finite vertex are ignored.
class SurfaceDistance {
 public:
  /// Builds the tree (parallel). Keeps a copy of the mesh. \throws InvalidInput if the mesh has
  /// no usable triangle.
  explicit SurfaceDistance(const TriangleMesh& mesh);
  ~SurfaceDistance();
  SurfaceDistance(SurfaceDistance&&) noexcept;
  SurfaceDistance& operator=(SurfaceDistance&&) noexcept;

  /// Distance (mm) from p to the surface; optionally the closest point and its face.
  double distance_mm(const Eigen::Vector3d& p, Eigen::Vector3d* closest = nullptr, int* face = nullptr) const;
  /// distance_mm() of every point, in parallel (coherent point order makes it faster).
  std::vector<double> distances_mm(const std::vector<Eigen::Vector3d>& points) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// One-sided distance statistics d(S → R) in mm.
struct DistanceStats {
  std::size_t area_samples = 0;
  std::size_t vertex_samples = 0;
  double max_mm = 0.0;   ///< over vertex and area samples
  double mean_mm = 0.0;  ///< over area samples (area-weighted)
  double rms_mm = 0.0;   ///< over area samples
  double seconds = 0.0;
};

/// d(S → R): samples `mesh` and measures their distances to `reference`.
DistanceStats one_sided_distance(const TriangleMesh& mesh, const SurfaceDistance& reference,
                                 const CompareParams& params = {});

/// Distance from a mesh to a phantom's true surface and the normal deviation.
struct TruthStats {
  std::size_t area_samples = 0;
  std::size_t vertex_samples = 0;
  double mean_mm = 0.0;         ///< mean |signed distance| over the area samples
  double rms_mm = 0.0;          ///< RMS over the area samples
  double max_mm = 0.0;          ///< max |distance| over vertex and area samples
  double mean_signed_mm = 0.0;  ///< mean signed distance (negative = the mesh lies inside: shrinkage)
  /// Area-weighted RMS (and max) of the angle between each face normal and the true outward
  /// normal at the foot point of the face centroid, degrees. Degenerate faces are skipped.
  double normal_rms_deg = 0.0;
  double normal_max_deg = 0.0;
  double seconds = 0.0;
};

/// Distances of the samples of `mesh` to `truth` (Shape::signed_distance_mm, LPS mm).
TruthStats distance_to_truth(const TriangleMesh& mesh, const phantom::Shape& truth, const CompareParams& params = {});

/// Measures of one mesh (check::check_mesh without the self-intersection test).
struct MeshSummary {
  std::size_t vertices = 0;
  std::size_t faces = 0;
  std::size_t edges = 0;
  int euler_characteristic = 0;    ///< χ = V − E + F
  int components = 0;              ///< edge-connected components
  std::optional<int> genus;        ///< sum of the components' genera when every one is closed, manifold, oriented
  bool closed = false, manifold = false, oriented = false;
  check::BoundingBox bbox;
  double area_mm2 = 0.0;
  double volume_mm3 = 0.0;         ///< signed, divergence theorem
  check::QualityStats quality;     ///< radius-ratio statistics and histogram
};

/// \throws InvalidParameter if `params` is invalid.
MeshSummary summarize_mesh(const TriangleMesh& mesh, const CompareParams& params = {});

/// A mesh to compare and the name that labels its row.
struct NamedMesh {
  std::string name;
  const TriangleMesh* mesh = nullptr;  ///< not owned, not null
};

/// One row of the comparison.
struct MeshComparison {
  std::string name;
  bool is_reference = false;
  MeshSummary summary;
  std::optional<DistanceStats> to_reference;    ///< d(S → R) (not for the reference row)
  std::optional<DistanceStats> from_reference;  ///< d(R → S), with CompareParams::symmetric
  std::optional<double> symmetric_mm;           ///< max(d(S→R).max, d(R→S).max)
  std::optional<TruthStats> truth;              ///< with a truth
  double seconds = 0.0;
};

/// What compare_meshes() measured: the reference's row first (when there is one), then the meshes.
struct CompareReport {
  CompareParams params;
  std::string reference_name;   ///< empty without reference
  std::string truth_name;       ///< e.g. "vertebra (analytic)", empty without truth
  double truth_volume_mm3 = 0.0;  ///< the truth's exact volume (0 without truth)
  double truth_area_mm2 = 0.0;    ///< the truth's exact area (0 without truth)
  std::vector<MeshComparison> rows;
  double seconds = 0.0;
};

/// Compares every mesh with the reference and/or the truth (at least one of them).
/// \throws InvalidParameter if `params` is invalid, neither reference nor truth is given or a
/// NamedMesh has no mesh; InvalidInput if the reference has no usable triangle.
CompareReport compare_meshes(const std::vector<NamedMesh>& meshes, const NamedMesh* reference,
                             const phantom::Shape* truth, const CompareParams& params = {});

/// Parameters of terrace_index(). Bands are in units of the local slice step: a vertex at grid
/// z between slices k and k+1 has phase t = (z − z_k)/(z_{k+1} − z_k) and distance
/// d = min(t, 1 − t) ∈ [0, ½] to the nearest slice centre (uneven steps are handled per gap).
struct TerraceParams {
  /// Half-width of the "at a slice centre" band (d ≤ this) and of the "half-way" band
  /// (d ≥ ½ − this), in steps, in (0, 0.25). Default 0.1 (issue #25).
  double band_steps = 0.1;
  /// The reference band of |H|: reference_lo_steps ≤ d ≤ reference_hi_steps, 0 ≤ lo < hi ≤ ½.
  /// Defaults 0.2 and 0.3 (issue #25): away from both slices and the half-way plane.
  double reference_lo_steps = 0.2;
  double reference_hi_steps = 0.3;
  /// Vertices whose area-weighted normal is within this angle of the slice normal (±) are left
  /// out: a surface parallel to the slices lies at one phase, so its |H| says nothing about
  /// terraces and would bias the band it falls in. Degrees in [0, 90). Default 25 (issue #25).
  double exclude_normal_deg = 25.0;
  /// |H| is clipped at this quantile of the used vertices' |H| before the means, in (0.5, 1]
  /// (1: no clipping). Default 0.995: the slivers of marching cubes give a few vertices a
  /// cotangent |H| of 10²–10³ mm⁻¹ that would decide a mean alone (docs/thick_slices.md §1).
  double clip_quantile = 0.995;
  /// Number of equal phase bins over d ∈ [0, ½] of TerraceStats::profile, in [1, 100]. Default 5.
  int profile_bins = 5;
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// The terrace index of a mesh on a slice grid (issue #25): how much more curved the surface is
/// at the slice centres (a staircase's edges) or half-way between them (the kinks of a surface
/// that interpolates linearly between slice contours) than in between. A surface that does not
/// know where the slices are gives ≈ 1 (a sphere 1 within sampling noise); marching cubes on
/// 5 mm slices gives far more.
struct TerraceStats {
  double index = std::numeric_limits<double>::quiet_NaN();  ///< max(centre, halfway) / reference; NaN if a band is empty or reference = 0
  double centre_ratio = std::numeric_limits<double>::quiet_NaN();   ///< centre / reference
  double halfway_ratio = std::numeric_limits<double>::quiet_NaN();  ///< halfway / reference
  double centre_mean_abs_h_per_mm = 0.0;     ///< mean |H| of the used vertices with d ≤ band_steps
  double halfway_mean_abs_h_per_mm = 0.0;    ///< mean |H| of the used vertices with d ≥ ½ − band_steps
  double reference_mean_abs_h_per_mm = 0.0;  ///< mean |H| of the used vertices in the reference band
  std::size_t centre_vertices = 0, halfway_vertices = 0, reference_vertices = 0;
  std::size_t used_vertices = 0;           ///< interior vertices inside the slice range, normal not excluded
  std::size_t excluded_normal = 0;         ///< normal within exclude_normal_deg of the slice normal
  std::size_t excluded_outside = 0;        ///< before the first or after the last slice centre
  std::size_t excluded_boundary = 0;       ///< on a boundary or non-manifold edge, or without a valid face
  std::vector<double> profile_mean_abs_h_per_mm;  ///< mean |H| per phase bin (d from 0 to ½), 0 for an empty bin
  std::vector<std::size_t> profile_vertices;      ///< used vertices per phase bin
  double mean_slice_step_mm = 0.0;  ///< of the grid
  double clip_per_mm = 0.0;         ///< the |H| at which values were clipped (TerraceParams::clip_quantile)
};

/// Terrace index of `mesh` (LPS mm) on the slices of `grid` (slice positions along
/// grid.axes.col(2) from grid.origin_lps_mm, Grid::fractional_slice). |H| from
/// curvature::mean_curvature() (cotangent Laplacian), plain vertex means as in the issue.
/// \throws InvalidParameter if `params` is invalid; InvalidInput if the grid has fewer than 2
/// slices.
TerraceStats terrace_index(const TriangleMesh& mesh, const Grid& grid, const TerraceParams& params = {});

nlohmann::json to_json(const TerraceStats& stats);
/// One Markdown table, a row per named terrace result (index, centre/half-way/reference |H|,
/// vertex counts, exclusions).
std::string format_terrace_markdown(const std::vector<std::pair<std::string, TerraceStats>>& rows);

nlohmann::json to_json(const CompareParams& params);
nlohmann::json to_json(const DistanceStats& stats);
nlohmann::json to_json(const TruthStats& stats);
nlohmann::json to_json(const MeshSummary& summary);
nlohmann::json to_json(const CompareReport& report);

/// The paper's layout (ALGORITHMS §12.5) as Markdown: Table 1 (V, F, χ, components, genus,
/// bounding box, area, volume and their change vs the reference), Table 2 (distances: one-sided
/// and symmetric Hausdorff with sample counts; with a truth, distance to the true surface and
/// normal error), Table 3 (radius-ratio statistics), then the sampling settings.
std::string format_markdown(const CompareReport& report);
/// One CSV row per mesh with every figure; header line first.
std::string format_csv(const CompareReport& report);

}  // namespace ctmesh::compare
