#include "pointcloud/knn.h"

#include "core/errors.h"

#include <nanoflann.hpp>

#include <algorithm>
#include <string>

namespace ctmesh::pointcloud {

namespace {

// nanoflann dataset adaptor over a std::vector<Eigen::Vector3d>.
struct Cloud3 {
  const std::vector<Eigen::Vector3d>* pts;
  std::size_t kdtree_get_point_count() const { return pts->size(); }
  double kdtree_get_pt(std::size_t idx, std::size_t dim) const { return (*pts)[idx][static_cast<int>(dim)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Cloud3>, Cloud3, 3, std::size_t>;

// Leaf size 16: ALGORITHMS.md §5 recommends 10-20; larger leaves build faster, search
// barely slower for k = 10.
constexpr std::size_t kLeafSize = 16;

}  // namespace

struct KdTree::Impl {
  std::vector<Eigen::Vector3d> points;
  Cloud3 adaptor;
  std::unique_ptr<Tree> tree;
};

KdTree::KdTree(std::vector<Eigen::Vector3d> points) : impl_(std::make_unique<Impl>()) {
  impl_->points = std::move(points);
  impl_->adaptor.pts = &impl_->points;
  if (!impl_->points.empty()) {
    impl_->tree = std::make_unique<Tree>(3, impl_->adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(kLeafSize));
    impl_->tree->buildIndex();
  }
}

KdTree::~KdTree() = default;
KdTree::KdTree(KdTree&&) noexcept = default;
KdTree& KdTree::operator=(KdTree&&) noexcept = default;

std::size_t KdTree::size() const { return impl_->points.size(); }
const std::vector<Eigen::Vector3d>& KdTree::points() const { return impl_->points; }

std::vector<Neighbour> KdTree::knn(const Eigen::Vector3d& query, int k, int exclude) const {
  std::vector<Neighbour> out;
  if (!impl_->tree || k <= 0) return out;
  // Ask for one more than needed when excluding: the excluded point may be among them.
  std::size_t want = static_cast<std::size_t>(k) + (exclude >= 0 ? 1u : 0u);
  want = std::min(want, impl_->points.size());
  std::vector<std::size_t> idx(want);
  std::vector<double> d2(want);
  const double q[3] = {query.x(), query.y(), query.z()};
  const std::size_t found = impl_->tree->knnSearch(q, want, idx.data(), d2.data());
  out.reserve(found);
  for (std::size_t n = 0; n < found && static_cast<int>(out.size()) < k; ++n) {
    if (static_cast<int>(idx[n]) == exclude) continue;
    out.push_back({static_cast<int>(idx[n]), d2[n]});
  }
  return out;
}

void KdTree::knn(const Eigen::Vector3d& query, std::size_t k, std::vector<std::size_t>& indices,
                 std::vector<double>& distance_sq_mm2) const {
  const std::size_t want = impl_->tree ? std::min(k, impl_->points.size()) : 0;
  indices.resize(want);
  distance_sq_mm2.resize(want);
  if (want == 0) return;
  const double q[3] = {query.x(), query.y(), query.z()};
  const std::size_t found = impl_->tree->knnSearch(q, want, indices.data(), distance_sq_mm2.data());
  indices.resize(found);
  distance_sq_mm2.resize(found);
}

std::vector<Neighbour> KdTree::radius(const Eigen::Vector3d& query, double radius_mm, int exclude) const {
  std::vector<Neighbour> out;
  if (!impl_->tree || !(radius_mm >= 0.0)) return out;
  std::vector<std::pair<std::size_t, double>> matches;
  const double q[3] = {query.x(), query.y(), query.z()};
  // nanoflann's L2 metrics compare squared distances: pass r².
  impl_->tree->radiusSearch(q, radius_mm * radius_mm, matches, nanoflann::SearchParams(32, 0.0f, true));
  out.reserve(matches.size());
  for (const auto& m : matches)
    if (static_cast<int>(m.first) != exclude) out.push_back({static_cast<int>(m.first), m.second});
  return out;
}

void NeighbourhoodParams::validate() const {
  if (k < 3) throw InvalidParameter("NeighbourhoodParams.k must be >= 3, got " + std::to_string(k));
  if (own_slice < 0 || own_slice > k)
    throw InvalidParameter("NeighbourhoodParams.own_slice must be in [0, k], got " + std::to_string(own_slice));
}

std::vector<Neighbour> neighbourhood(const PointCloud& cloud, const KdTree& tree, int i,
                                     const NeighbourhoodParams& params, std::vector<Neighbour>* plain) {
  const Eigen::Vector3d& p = cloud.points[static_cast<std::size_t>(i)];
  const int s = cloud.slice.empty() ? -1 : cloud.slice[static_cast<std::size_t>(i)];
  if (!params.slice_balanced || s < 0) {
    std::vector<Neighbour> nb = tree.knn(p, params.k, i);
    if (plain) *plain = nb;
    return nb;
  }
  const int want_own = params.own_slice;
  const int want_other = params.k - params.own_slice;
  const int n = static_cast<int>(tree.size());
  // Widen the query until both groups are full (usually the first query suffices:
  // a slice contour is a curve, so its 4 * k nearest reach the adjacent slices).
  // Capped at 256 k candidates so that a cloud without adjacent slices stays O(n k log n).
  for (int query_k = 4 * params.k;; query_k *= 4) {
    const int qk = std::min(query_k, n - 1);
    const std::vector<Neighbour> cand = tree.knn(p, qk, i);
    if (plain && query_k == 4 * params.k) {
      // nanoflann keeps the nearest in order of (distance, discovery), and the discovery order of
      // a depth-first search does not depend on k: the k nearest are a prefix of the qk nearest.
      // (qk < k only when the cloud has fewer points: then both are all of them.)
      plain->assign(cand.begin(), cand.begin() + std::min<std::ptrdiff_t>(params.k, static_cast<std::ptrdiff_t>(cand.size())));
    }
    std::vector<Neighbour> own, other;
    for (const Neighbour& c : cand) {
      const bool same = cloud.slice[static_cast<std::size_t>(c.index)] == s;
      if (same && static_cast<int>(own.size()) < want_own) own.push_back(c);
      if (!same && static_cast<int>(other.size()) < want_other) other.push_back(c);
    }
    if (static_cast<int>(own.size()) == want_own && static_cast<int>(other.size()) == want_other) {
      own.insert(own.end(), other.begin(), other.end());
      return own;
    }
    if (qk >= n - 1 || query_k >= 256 * params.k) return tree.knn(p, params.k, i);  // a group cannot be filled: plain kNN
  }
}

}  // namespace ctmesh::pointcloud
