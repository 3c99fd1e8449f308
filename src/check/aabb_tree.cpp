// Faces are sorted along a Morton (Z-order) curve of their centroids, then every node splits
// its range at the middle index (a linear BVH). Node indices are a function of the range sizes
// alone, so both halves are built concurrently into a pre-sized node array.
#include "check/aabb_tree.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>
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

namespace {
// Spreads the low 21 bits of x to every third bit.
std::uint64_t spread(std::uint64_t x) {
  x &= 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}
Eigen::Vector3f round_down(const Eigen::Vector3d& v) {
  Eigen::Vector3f r;
  for (int i = 0; i < 3; ++i) {
    float f = static_cast<float>(v[i]);
    if (static_cast<double>(f) > v[i]) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
    r[i] = f;
  }
  return r;
}
Eigen::Vector3f round_up(const Eigen::Vector3d& v) {
  Eigen::Vector3f r;
  for (int i = 0; i < 3; ++i) {
    float f = static_cast<float>(v[i]);
    if (static_cast<double>(f) < v[i]) f = std::nextafter(f, std::numeric_limits<float>::infinity());
    r[i] = f;
  }
  return r;
}
}  // namespace

Box face_box(const TriangleMesh& mesh, int f, double margin_mm) {
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(margin_mm);
  const auto& t = mesh.triangles[static_cast<std::size_t>(f)];
  const auto &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
  return {round_down(a.cwiseMin(b).cwiseMin(c) - margin), round_up(a.cwiseMax(b).cwiseMax(c) + margin)};
}

AabbTree::AabbTree(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face, double margin_mm) {
  const int nf = static_cast<int>(mesh.triangles.size());
  boxes_.resize(nf);
  for (int f = 0; f < nf; ++f)
    if (use_face[f]) items_.push_back(f);
  if (items_.empty()) return;
  const int n = static_cast<int>(items_.size());
  std::vector<Eigen::Vector3d> centroid(n);
  tbb::parallel_for(tbb::blocked_range<int>(0, n, 8192), [&](const tbb::blocked_range<int>& r) {
    for (int k = r.begin(); k < r.end(); ++k) {
      const int f = items_[k];
      const auto& t = mesh.triangles[f];
      boxes_[f] = detail::face_box(mesh, f, margin_mm);
      centroid[k] = (mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) / 3.0;
    }
  });
  Eigen::Vector3d lo = centroid[0], hi = lo;
  for (const auto& c : centroid) {
    lo = lo.cwiseMin(c);
    hi = hi.cwiseMax(c);
  }
  const Eigen::Vector3d ext = (hi - lo).cwiseMax(Eigen::Vector3d::Constant(1e-300));
  std::vector<std::pair<std::uint64_t, int>> keyed(n);
  tbb::parallel_for(tbb::blocked_range<int>(0, n, 8192), [&](const tbb::blocked_range<int>& r) {
    for (int k = r.begin(); k < r.end(); ++k) {
      std::uint64_t code = 0;
      for (int i = 0; i < 3; ++i) {
        const double u = std::clamp((centroid[k][i] - lo[i]) / ext[i], 0.0, 1.0);
        code |= spread(static_cast<std::uint64_t>(u * 2097151.0)) << i;
      }
      keyed[k] = {code, items_[k]};
    }
  });
  tbb::parallel_sort(keyed.begin(), keyed.end());
  for (int k = 0; k < n; ++k) items_[k] = keyed[k].second;
  nodes_.resize(node_count(n));
  build(0, 0, n);
}

void AabbTree::build(int node, int begin, int end) {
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
  const int mid = begin + count / 2;
  const int left = node + 1, right = node + 1 + node_count(mid - begin);
  n.first = left;
  n.right = right;
  n.count = 0;
  if (count > 20000) {
    tbb::parallel_invoke([&] { build(left, begin, mid); }, [&] { build(right, mid, end); });
  } else {
    build(left, begin, mid);
    build(right, mid, end);
  }
  n.box.lo = nodes_[left].box.lo.cwiseMin(nodes_[right].box.lo);
  n.box.hi = nodes_[left].box.hi.cwiseMax(nodes_[right].box.hi);
}

void AabbTree::parallel_2(const std::function<void()>& f, const std::function<void()>& g) {
  tbb::parallel_invoke(f, g);
}
void AabbTree::parallel_3(const std::function<void()>& f, const std::function<void()>& g,
                          const std::function<void()>& h) {
  tbb::parallel_invoke(f, g, h);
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
