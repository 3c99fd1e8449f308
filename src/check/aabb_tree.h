#pragma once
/// \file aabb_tree.h
/// Internal to ctmesh::check: a bounding-volume hierarchy over triangles (median split on the
/// longest centroid axis, ≤ 4 triangles per leaf), built in parallel. Used for the
/// self-intersection broad phase and for ray parity (shell nesting).

#include "core/mesh.h"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <vector>

namespace ctmesh::check::detail {

struct Box {
  Eigen::Vector3d lo, hi;
  bool overlaps(const Box& o) const {
    return lo.x() <= o.hi.x() && o.lo.x() <= hi.x() && lo.y() <= o.hi.y() && o.lo.y() <= hi.y() &&
           lo.z() <= o.hi.z() && o.lo.z() <= hi.z();
  }
};

class AabbTree {
 public:
  /// Builds the tree over faces with use_face[f] != 0 (valid indices, finite vertices).
  AabbTree(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face);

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

 private:
  struct Node {
    Box box;
    int first = 0;   ///< leaf: first item; inner: left child
    int count = 0;   ///< leaf: item count (> 0); inner: 0
    int right = 0;   ///< inner: right child
  };
  static bool hits(const Box& b, const Eigen::Vector3d& o, const Eigen::Vector3d& inv);
  void build(int node, int begin, int end, std::vector<Eigen::Vector3d>& centroid);

  std::vector<Box> boxes_;   // per face (unused faces: empty)
  std::vector<int> items_;
  std::vector<Node> nodes_;
};

}  // namespace ctmesh::check::detail
