#include "surface/point_index.h"

#include "pointcloud/knn.h"

namespace ctmesh::surface::detail {

// Thin adapter over the project's one kd-tree wrapper (pointcloud::KdTree), so that
// src/surface keeps size_t indices and its buffer-reusing call style.
struct PointIndex::Impl {
  pointcloud::KdTree tree;
  explicit Impl(std::vector<Eigen::Vector3d> p) : tree(std::move(p)) {}
};

PointIndex::PointIndex(std::vector<Eigen::Vector3d> points) : impl_(std::make_unique<Impl>(std::move(points))) {}
PointIndex::~PointIndex() = default;
PointIndex::PointIndex(PointIndex&&) noexcept = default;
PointIndex& PointIndex::operator=(PointIndex&&) noexcept = default;

std::size_t PointIndex::size() const { return impl_->tree.size(); }
const Eigen::Vector3d& PointIndex::point(std::size_t i) const { return impl_->tree.points()[i]; }

void PointIndex::knn(const Eigen::Vector3d& q, std::size_t k, std::vector<std::size_t>& indices,
                     std::vector<double>& dist2) const {
  impl_->tree.knn(q, k, indices, dist2);
}

void PointIndex::radius(const Eigen::Vector3d& q, double radius_mm,
                        std::vector<std::pair<std::size_t, double>>& out) const {
  const auto nb = impl_->tree.radius(q, radius_mm);
  out.resize(nb.size());
  for (std::size_t i = 0; i < nb.size(); ++i) out[i] = {static_cast<std::size_t>(nb[i].index), nb[i].distance_sq_mm2};
}

}  // namespace ctmesh::surface::detail
