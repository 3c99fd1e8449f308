// Node indices are a function of the range sizes alone (median splits), so both halves can be
// built concurrently into a pre-sized node array without synchronisation.
#include "check/aabb_tree.h"

#include <tbb/parallel_invoke.h>

#include <algorithm>
#include <limits>
#include <utility>

namespace ctmesh::check::detail {

namespace {
constexpr int kLeafSize = 4;

// (N(n), N(n + 1)) where N(m) is the node count of a subtree over m items: the halves of n
// and n + 1 are both among {k, k + 1} with k = n / 2, so one recursion step per level.
std::pair<int, int> node_counts(int n) {
  if (n + 1 <= kLeafSize) return {1, 1};
  const int k = n / 2;
  const auto [nk, nk1] = node_counts(k);
  const int a = n <= kLeafSize ? 1 : (n % 2 == 0 ? 1 + 2 * nk : 1 + nk + nk1);
  const int b = (n + 1) % 2 == 0 ? 1 + 2 * nk1 : 1 + nk + nk1;
  return {a, b};
}
int node_count(int n) { return node_counts(n).first; }
}  // namespace

AabbTree::AabbTree(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face) {
  const int nf = static_cast<int>(mesh.triangles.size());
  boxes_.resize(nf);
  std::vector<Eigen::Vector3d> centroid(nf);
  for (int f = 0; f < nf; ++f) {
    if (!use_face[f]) continue;
    const auto& t = mesh.triangles[f];
    const auto &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
    boxes_[f].lo = a.cwiseMin(b).cwiseMin(c);
    boxes_[f].hi = a.cwiseMax(b).cwiseMax(c);
    centroid[f] = (a + b + c) / 3.0;
    items_.push_back(f);
  }
  if (items_.empty()) return;
  nodes_.resize(node_count(static_cast<int>(items_.size())));
  build(0, 0, static_cast<int>(items_.size()), centroid);
}

void AabbTree::build(int node, int begin, int end, std::vector<Eigen::Vector3d>& centroid) {
  Node& n = nodes_[node];
  const int count = end - begin;
  if (count <= kLeafSize) {
    n.first = begin;
    n.count = count;
    n.box = boxes_[items_[begin]];
    for (int k = begin + 1; k < end; ++k) {
      n.box.lo = n.box.lo.cwiseMin(boxes_[items_[k]].lo);
      n.box.hi = n.box.hi.cwiseMax(boxes_[items_[k]].hi);
    }
    return;
  }
  Eigen::Vector3d lo = centroid[items_[begin]], hi = lo;
  for (int k = begin + 1; k < end; ++k) {
    lo = lo.cwiseMin(centroid[items_[k]]);
    hi = hi.cwiseMax(centroid[items_[k]]);
  }
  int axis = 0;
  (hi - lo).maxCoeff(&axis);
  const int mid = begin + count / 2;
  std::nth_element(items_.begin() + begin, items_.begin() + mid, items_.begin() + end,
                   [&](int x, int y) { return centroid[x][axis] < centroid[y][axis]; });
  const int left = node + 1, right = node + 1 + node_count(mid - begin);
  n.first = left;
  n.right = right;
  n.count = 0;
  if (count > 20000) {
    tbb::parallel_invoke([&] { build(left, begin, mid, centroid); }, [&] { build(right, mid, end, centroid); });
  } else {
    build(left, begin, mid, centroid);
    build(right, mid, end, centroid);
  }
  n.box.lo = nodes_[left].box.lo.cwiseMin(nodes_[right].box.lo);
  n.box.hi = nodes_[left].box.hi.cwiseMax(nodes_[right].box.hi);
}

bool AabbTree::hits(const Box& b, const Eigen::Vector3d& o, const Eigen::Vector3d& inv) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    double a = (b.lo[i] - o[i]) * inv[i], c = (b.hi[i] - o[i]) * inv[i];
    if (a > c) std::swap(a, c);
    t0 = std::max(t0, a);
    t1 = std::min(t1, c);
  }
  // Slightly generous: the exact triangle test decides.
  return t0 <= t1 * (1 + 1e-12) + 1e-300;
}

}  // namespace ctmesh::check::detail
