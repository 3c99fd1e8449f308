#pragma once
/// \file knn.h
/// Static 3-D kd-tree over a point set and the neighbourhoods of ALGORITHMS.md §5.
/// nanoflann is hidden behind a PImpl (STYLE §9.3); indices are positions in the
/// point array the tree was built from.

#include "core/point_cloud.h"

#include <Eigen/Core>

#include <cstddef>
#include <memory>
#include <utility>
#include <vector>

namespace ctmesh::pointcloud {

/// One neighbour: index into the tree's point array and its squared distance (mm²).
struct Neighbour {
  int index = -1;
  double distance_sq_mm2 = 0.0;
};

/// Exact kd-tree (nanoflann KDTreeSingleIndexAdaptor, leaf size 16) over a copy of the points.
/// Queries are const and thread-safe.
class KdTree {
 public:
  /// Builds the tree; O(n log n). An empty point set gives a tree whose queries return nothing.
  explicit KdTree(std::vector<Eigen::Vector3d> points);
  ~KdTree();
  KdTree(KdTree&&) noexcept;
  KdTree& operator=(KdTree&&) noexcept;
  KdTree(const KdTree&) = delete;
  KdTree& operator=(const KdTree&) = delete;

  std::size_t size() const;
  const std::vector<Eigen::Vector3d>& points() const;

  /// The k nearest points to `query`, nearest first. `exclude` (an index, or -1) is
  /// left out of the result (use it to exclude the query point itself: nanoflann
  /// returns it at distance 0). Returns fewer than k only when the tree is smaller.
  std::vector<Neighbour> knn(const Eigen::Vector3d& query, int k, int exclude = -1) const;
  /// The same without exclusion, into the caller's buffers (resized to the count found): the
  /// same neighbours in the same order, without allocating once the buffers have grown (for
  /// the millions of queries of the surface stages).
  void knn(const Eigen::Vector3d& query, std::size_t k, std::vector<std::size_t>& indices,
           std::vector<double>& distance_sq_mm2) const;

  /// All points within `radius_mm` (inclusive) of `query`, nearest first, `exclude` left out.
  /// (nanoflann takes the squared radius; this function squares it.)
  std::vector<Neighbour> radius(const Eigen::Vector3d& query, double radius_mm, int exclude = -1) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Sizes of the slice-balanced neighbourhood of ALGORITHMS.md §5.
struct NeighbourhoodParams {
  int k = 10;            ///< neighbours in total, >= 3 (plain kNN size for gap / cap points)
  int own_slice = 4;     ///< nearest neighbours taken from the point's own slice, in [0, k]
  bool slice_balanced = true;  ///< false: plain kNN for every point
  /// Throws InvalidParameter naming the bad field.
  void validate() const;
};

/// Neighbourhood of point `i` of `cloud` (the tree must be built over cloud.points).
/// Slice-balanced for contour points (slice >= 0): the `own_slice` nearest on the own
/// slice, then the k - own_slice nearest among all points NOT on the own slice
/// (adjacent slices and gap / cap samples), so the neighbourhood is not collinear.
/// Plain kNN (self excluded) for other points, when balancing is off, or when one of
/// the two groups cannot be filled. Nearest first within each group.
/// `plain` (optional): also the plain k nearest of the point (self excluded), exactly what
/// `tree.knn(cloud.points[i], params.k, i)` returns, taken from the same query where it can be
/// (the k nearest are the first k of the 4 k nearest, ties in the same order: one kd-tree query
/// per point instead of two).
std::vector<Neighbour> neighbourhood(const PointCloud& cloud, const KdTree& tree, int i,
                                     const NeighbourhoodParams& params, std::vector<Neighbour>* plain = nullptr);

}  // namespace ctmesh::pointcloud
