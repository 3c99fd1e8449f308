#pragma once
/// \file normals.h
/// Stage E of ALGORITHMS.md (§6): weighted-covariance normals on slice-balanced
/// neighbourhoods, outlier rejection and outward orientation.

#include "core/point_cloud.h"
#include "core/volume.h"
#include "pointcloud/knn.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <vector>

namespace ctmesh::pointcloud {

/// A scalar field on a grid whose gradient tells outward from inward, e.g. the 3-D signed
/// distance of the mask (segment::signed_distance_mm, positive outside) or the grey volume
/// (HU increase into bone). Non-owning; the vectors must outlive the call.
struct OrientationField {
  const Grid* grid = nullptr;                 ///< grid of `values` (grid frame, mm)
  const std::vector<float>* values = nullptr; ///< grid->voxel_count() samples, or box->voxel_count()
  bool increases_outward = true;              ///< true for a signed distance positive outside, false for HU
  /// When set, `values` cover only this box of `grid` (in box order) and the field reads
  /// +infinity outside it (segment::signed_distance_near_mm()); the gradient is then zero there.
  const VoxelBox* box = nullptr;

  /// Outward unit gradient at a grid-frame point by central differences of trilinear
  /// interpolation (step half a pixel); zero vector outside the grid or where flat.
  Eigen::Vector3d outward(const Eigen::Vector3d& p_mm) const;
  /// Trilinear interpolation at a grid-frame point (clamped to the grid).
  double sample(const Eigen::Vector3d& p_mm) const;
};

/// Parameters of estimate_normals().
struct NormalParams {
  NeighbourhoodParams neighbourhood;  ///< default k = 10, 4 on the own slice + 6 others (§5)
  /// A neighbourhood is line-like (unreliable) when λ1 < ratio · λ2; its normal is then the
  /// orientation field's gradient (§6.1). In (0, 1). Default 0.05.
  double unreliable_ratio = 0.05;
  bool remove_outliers = true;  ///< apply the two outlier tests of §6.2
  /// Test (a): r_i > median(r) + factor · 1.4826 · MAD(r), r_i = mean kNN distance of i over the
  /// median of its neighbours' (density-relative, since gap / cap samples are sparser), and r_i > 2 median(r).
  /// > 0. Default 3.
  double outlier_mad_factor = 3.0;
  /// Test (b): surface variation λ0 / (λ0 + λ1 + λ2) above this is an outlier. In (0, 1/3]. Default 0.25.
  double max_surface_variation = 0.25;
  /// |n · g| below this cosine (g the unit outward field gradient, or the previous normal)
  /// does not decide the orientation (§6.3). In [0, 1). Default 0.3.
  double ambiguous_cos = 0.3;
  /// Only when the input has 3-D normals from an earlier estimate (set by the bilateral filter
  /// between passes): neighbours with n_i · n_j <= this are dropped (§5 compatibility gate),
  /// which keeps the two faces of a thin plate apart. In [-1, 1]; -1 disables. Default -1.
  double compatibility_gate_cos = -1.0;

  /// Throws InvalidParameter naming the bad field.
  void validate() const;
};

/// What estimate_normals() did.
struct NormalReport {
  std::size_t points_in = 0;
  std::size_t points_out = 0;
  std::size_t outliers_distance = 0;   ///< removed by test (a)
  std::size_t outliers_variation = 0;  ///< removed by test (b)
  std::size_t unreliable = 0;          ///< line-like neighbourhoods (field gradient used when available)
  std::size_t oriented_by_field = 0;
  std::size_t oriented_by_previous = 0;     ///< by the input normal (contour normal, earlier estimate)
  std::size_t oriented_by_propagation = 0;  ///< Hoppe-style minimum spanning tree from confident points
  std::size_t unoriented = 0;               ///< no confident path: sign left as computed
  double seconds = 0.0;
};
nlohmann::json to_json(const NormalReport& report);

struct NormalResult {
  PointCloud cloud;               ///< the input without outliers, with unit outward normals
  std::vector<std::size_t> kept;  ///< for every output point, its index in the input
  NormalReport report;
};

/// Estimates unit outward normals: weighted centroid and covariance with g_j = exp(−d_j²/μ²)
/// (μ the mean neighbour distance; Eigen's iterative SelfAdjointEigenSolver), the eigenvector of
/// the smallest eigenvalue, oriented by `field` when given and confident, else by the input
/// normal (if the input has normals), else by propagation over the neighbourhood graph.
/// \param field optional orientation aid (nullptr: use the input normals and propagation only).
/// \throws InvalidParameter for bad params; InvalidInput if the field's size does not match its grid.
NormalResult estimate_normals(const PointCloud& input, const OrientationField* field, const NormalParams& params = {});

}  // namespace ctmesh::pointcloud
