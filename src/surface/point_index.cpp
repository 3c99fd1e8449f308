#include "surface/point_index.h"

#include <nanoflann.hpp>

namespace ctmesh::surface::detail {

namespace {
struct Adaptor {
  const std::vector<Eigen::Vector3d>* pts;
  std::size_t kdtree_get_point_count() const { return pts->size(); }
  double kdtree_get_pt(std::size_t i, std::size_t d) const { return (*pts)[i][static_cast<int>(d)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const { return false; }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Adaptor>, Adaptor, 3,
                                                 std::size_t>;
}  // namespace

struct PointIndex::Impl {
  std::vector<Eigen::Vector3d> points;
  Adaptor adaptor;
  Tree tree;
  explicit Impl(std::vector<Eigen::Vector3d> p)
      : points(std::move(p)), adaptor{&points}, tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10)) {
    tree.buildIndex();
  }
};

PointIndex::PointIndex(std::vector<Eigen::Vector3d> points) : impl_(std::make_unique<Impl>(std::move(points))) {}
PointIndex::~PointIndex() = default;
PointIndex::PointIndex(PointIndex&&) noexcept = default;
PointIndex& PointIndex::operator=(PointIndex&&) noexcept = default;

std::size_t PointIndex::size() const { return impl_->points.size(); }
const Eigen::Vector3d& PointIndex::point(std::size_t i) const { return impl_->points[i]; }

void PointIndex::knn(const Eigen::Vector3d& q, std::size_t k, std::vector<std::size_t>& indices,
                     std::vector<double>& dist2) const {
  k = std::min(k, impl_->points.size());
  indices.resize(k);
  dist2.resize(k);
  if (k == 0) return;
  const std::size_t n = impl_->tree.knnSearch(q.data(), k, indices.data(), dist2.data());
  indices.resize(n);
  dist2.resize(n);
}

void PointIndex::radius(const Eigen::Vector3d& q, double radius_mm,
                        std::vector<std::pair<std::size_t, double>>& out) const {
  out.clear();
  if (impl_->points.empty()) return;
  nanoflann::SearchParams sp(32, 0.0f, true);
  impl_->tree.radiusSearch(q.data(), radius_mm * radius_mm, out, sp);
}

}  // namespace ctmesh::surface::detail
