#pragma once
/// \file aabb_tree.h
/// Internal to ctmesh::check: a bounding-volume hierarchy over triangles (Morton-ordered
/// centroids split at the middle index, ≤ 4 triangles per leaf), built in parallel. Used for the
/// self-intersection broad phase, for ray parity (shell nesting) and, through nearest(), for the
/// exact point-to-surface distances of src/compare.

#include "core/mesh.h"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

namespace ctmesh::check::detail {

/// Single-precision box, rounded outward from the exact double extents (conservative: the exact
/// predicates decide; smaller boxes halve the memory traffic of the traversal).
struct Box {
  Eigen::Vector3f lo, hi;
  bool overlaps(const Box& o) const {
    return lo.x() <= o.hi.x() && o.lo.x() <= hi.x() && lo.y() <= o.hi.y() && o.lo.y() <= hi.y() &&
           lo.z() <= o.hi.z() && o.lo.z() <= hi.z();
  }
};

/// The box of face f (valid indices), grown by margin_mm on each side.
Box face_box(const TriangleMesh& mesh, int f, double margin_mm = 0.0);

class AabbTree {
 public:
  /// Builds the tree over faces with use_face[f] != 0 (valid indices, finite vertices). Every
  /// box is grown by `margin_mm` on each side, so that self_pairs() also returns the pairs of
  /// faces closer than 2 × margin_mm.
  AabbTree(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face, double margin_mm = 0.0);

  /// Faces in leaf order (spatially coherent).
  const std::vector<int>& items() const { return items_; }
  const Box& face_box(int f) const { return boxes_[f]; }

  /// Calls visit(f) for every face whose box overlaps `query`.
  template <class F>
  void query(const Box& query, F&& visit) const {
    if (nodes_.empty()) return;
    int stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& n = nodes_[stack[--top]];
      if (!n.box.overlaps(query)) continue;
      if (n.count > 0) {
        for (int k = n.first; k < n.first + n.count; ++k)
          if (boxes_[items_[k]].overlaps(query)) visit(items_[k]);
      } else {
        stack[top++] = n.first;   // left child index
        stack[top++] = n.right;
      }
    }
  }

  /// Calls visit(f, g) once for every unordered pair of distinct faces whose boxes overlap, by a
  /// simultaneous descent of the tree against itself (each overlapping node pair visited once).
  /// visit is called concurrently from several threads.
  template <class F>
  void self_pairs(const F& visit) const {
    if (!nodes_.empty()) self_join(0, visit, 0);
  }

  /// Calls visit(f) for every face whose box is hit by the ray origin + t·dir, t ≥ 0.
  template <class F>
  void ray(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, F&& visit) const {
    if (nodes_.empty()) return;
    const Eigen::Vector3d inv = dir.cwiseInverse();
    int stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& n = nodes_[stack[--top]];
      if (!hits(n.box, origin, inv)) continue;
      if (n.count > 0) {
        for (int k = n.first; k < n.first + n.count; ++k)
          if (hits(boxes_[items_[k]], origin, inv)) visit(items_[k]);
      } else {
        stack[top++] = n.first;
        stack[top++] = n.right;
      }
    }
  }

  /// Squared distance from p to the box (0 inside), in double from the float bounds.
  static double distance_sq(const Box& b, const Eigen::Vector3d& p) {
    double d = 0.0;
    for (int i = 0; i < 3; ++i) {
      const double lo = b.lo[i], hi = b.hi[i];
      const double e = p[i] < lo ? lo - p[i] : (p[i] > hi ? p[i] - hi : 0.0);
      d += e * e;
    }
    return d;
  }

  /// Nearest face to p: minimises face_distance_sq(f), which must return the exact squared
  /// distance from p to face f (at least the box distance). Nodes are visited nearest box first
  /// and pruned when their box is farther than the best so far, so the result is exact.
  /// `best_sq` / `best_face` are the starting bound and its face (e.g. a neighbouring query's
  /// answer: a warm start); returns the best face, or best_face when none is nearer.
  template <class F>
  int nearest(const Eigen::Vector3d& p, F&& face_distance_sq, double& best_sq, int best_face = -1) const {
    if (nodes_.empty()) return best_face;
    int stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& n = nodes_[stack[--top]];
      if (distance_sq(n.box, p) >= best_sq) continue;
      if (n.count > 0) {
        for (int k = n.first; k < n.first + n.count; ++k) {
          const int f = items_[k];
          if (f == best_face || distance_sq(boxes_[f], p) >= best_sq) continue;
          const double d = face_distance_sq(f);
          if (d < best_sq) {
            best_sq = d;
            best_face = f;
          }
        }
      } else {
        // Push the farther child first so that the nearer one is searched first.
        const double dl = distance_sq(nodes_[n.first].box, p), dr = distance_sq(nodes_[n.right].box, p);
        if (dl <= dr) {
          if (dr < best_sq) stack[top++] = n.right;
          if (dl < best_sq) stack[top++] = n.first;
        } else {
          if (dl < best_sq) stack[top++] = n.first;
          if (dr < best_sq) stack[top++] = n.right;
        }
      }
    }
    return best_face;
  }

 private:
  struct Node {
    Box box;
    int first = 0;   ///< leaf: first item; inner: left child
    int count = 0;   ///< leaf: item count (> 0); inner: 0
    int right = 0;   ///< inner: right child
  };
  static constexpr int kParallelDepth = 9;  // spawn tasks above this depth (2^9 subtrees)

  template <class F>
  void self_join(int a, const F& visit, int depth) const {
    const Node& n = nodes_[a];
    if (n.count > 0) {
      for (int i = n.first; i < n.first + n.count; ++i)
        for (int j = i + 1; j < n.first + n.count; ++j)
          if (boxes_[items_[i]].overlaps(boxes_[items_[j]])) visit(items_[i], items_[j]);
      return;
    }
    if (depth < kParallelDepth) {
      parallel_3([&] { self_join(n.first, visit, depth + 1); }, [&] { self_join(n.right, visit, depth + 1); },
                 [&] { cross(n.first, n.right, visit, depth + 1); });
    } else {
      self_join(n.first, visit, depth + 1);
      self_join(n.right, visit, depth + 1);
      cross(n.first, n.right, visit, depth + 1);
    }
  }

  template <class F>
  void cross(int a, int b, const F& visit, int depth) const {
    const Node& A = nodes_[a];
    const Node& B = nodes_[b];
    if (!A.box.overlaps(B.box)) return;
    if (A.count > 0 && B.count > 0) {
      for (int i = A.first; i < A.first + A.count; ++i) {
        const Box& bi = boxes_[items_[i]];
        if (!bi.overlaps(B.box)) continue;
        for (int j = B.first; j < B.first + B.count; ++j)
          if (bi.overlaps(boxes_[items_[j]])) visit(items_[i], items_[j]);
      }
      return;
    }
    // Descend the inner node with the larger box (the only inner node if one is a leaf).
    const bool split_a = B.count > 0 || (A.count == 0 && (A.box.hi - A.box.lo).sum() >= (B.box.hi - B.box.lo).sum());
    if (split_a) {
      if (depth < kParallelDepth)
        parallel_2([&] { cross(A.first, b, visit, depth + 1); }, [&] { cross(A.right, b, visit, depth + 1); });
      else {
        cross(A.first, b, visit, depth + 1);
        cross(A.right, b, visit, depth + 1);
      }
    } else {
      if (depth < kParallelDepth)
        parallel_2([&] { cross(a, B.first, visit, depth + 1); }, [&] { cross(a, B.right, visit, depth + 1); });
      else {
        cross(a, B.first, visit, depth + 1);
        cross(a, B.right, visit, depth + 1);
      }
    }
  }

  // tbb::parallel_invoke, kept out of this header's includes.
  static void parallel_2(const std::function<void()>& f, const std::function<void()>& g);
  static void parallel_3(const std::function<void()>& f, const std::function<void()>& g, const std::function<void()>& h);

  static bool hits(const Box& b, const Eigen::Vector3d& o, const Eigen::Vector3d& inv);
  void build(int node, int begin, int end);

  std::vector<Box> boxes_;   // per face (unused faces: empty)
  std::vector<int> items_;
  std::vector<Node> nodes_;
};

}  // namespace ctmesh::check::detail
