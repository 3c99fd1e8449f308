#pragma once
/// \file point_index.h
/// INTERNAL to src/surface (not for other stages): an adapter over the
/// project's one kd-tree wrapper, pointcloud::KdTree (src/pointcloud/knn.h),
/// with size_t indices and caller-owned result buffers.

#include <Eigen/Core>

#include <memory>
#include <utility>
#include <vector>

namespace ctmesh::surface::detail {

class PointIndex {
 public:
  /// Builds the tree over a copy of `points` (mm).
  explicit PointIndex(std::vector<Eigen::Vector3d> points);
  ~PointIndex();
  PointIndex(PointIndex&&) noexcept;
  PointIndex& operator=(PointIndex&&) noexcept;

  std::size_t size() const;
  const Eigen::Vector3d& point(std::size_t i) const;

  /// The k nearest points to q (fewer when the tree is smaller), nearest first;
  /// fills indices and squared distances (mm²).
  void knn(const Eigen::Vector3d& q, std::size_t k, std::vector<std::size_t>& indices,
           std::vector<double>& dist2) const;

  /// All points with ‖p − q‖ ≤ radius_mm, sorted by distance: (index, squared distance).
  void radius(const Eigen::Vector3d& q, double radius_mm,
              std::vector<std::pair<std::size_t, double>>& out) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ctmesh::surface::detail
