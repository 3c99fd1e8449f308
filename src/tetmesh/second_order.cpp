#include "tetmesh/second_order.h"

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <unordered_map>

namespace ctmesh::tetmesh {
namespace {

constexpr std::array<std::array<int, 2>, 6> kEdges = {{{0, 1}, {1, 2}, {2, 0}, {0, 3}, {1, 3}, {2, 3}}};

std::uint64_t edge_key(int a, int b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) | static_cast<std::uint32_t>(b);
}

// Jacobian of the straight tet on the corners x[0..3]: the linear part of jacobian_det(), and
// (its determinant) the reference of quadratic_jacobian_ratio(), computed the same way so that
// a straight element has ratio 1 exactly.
Eigen::Matrix3d straight_jacobian(const std::array<Eigen::Vector3d, 10>& x) {
  Eigen::Matrix3d J;
  J << x[1] - x[0], x[2] - x[0], x[3] - x[0];
  return J;
}

// Jacobian of the 10-node tet at barycentric (l1, l2, l3) with l0 = 1 - l1 - l2 - l3, written as
// the straight tet's plus the mid nodes' offsets from their edge midpoints: quadratic shape
// functions reproduce the linear map, so x(ξ) = x_lin(ξ) + Σ_e N_e δ_e with N_ij = 4 l_i l_j.
// The sum over all ten shape functions would cancel terms of the size of the element to leave
// the volume; on a TetGen sliver (1e-15 mm³ beside 1 mm edges) that rounding alone gave a
// straight element a ratio of −0.81 (*measured* on TotalSegmentator).
double jacobian_det(const std::array<Eigen::Vector3d, 10>& x, double l1, double l2, double l3) {
  const double l0 = 1.0 - l1 - l2 - l3;
  const std::array<double, 4> l{l0, l1, l2, l3};
  // d l_i / d xi_k: l0 -> (-1,-1,-1), l1 -> e1, l2 -> e2, l3 -> e3.
  const std::array<Eigen::Vector3d, 4> dl{Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 0, 0),
                                          Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(0, 0, 1)};
  Eigen::Matrix3d J = straight_jacobian(x);
  for (int e = 0; e < 6; ++e) {
    const int a = kEdges[static_cast<std::size_t>(e)][0], b = kEdges[static_cast<std::size_t>(e)][1];
    const Eigen::Vector3d delta = x[4 + static_cast<std::size_t>(e)] - 0.5 * (x[static_cast<std::size_t>(a)] + x[static_cast<std::size_t>(b)]);
    if (delta.squaredNorm() == 0) continue;
    const Eigen::Vector3d g = 4.0 * (l[static_cast<std::size_t>(a)] * dl[static_cast<std::size_t>(b)] + l[static_cast<std::size_t>(b)] * dl[static_cast<std::size_t>(a)]);
    J += delta * g.transpose();
  }
  return J.determinant();
}

}  // namespace

double quadratic_jacobian_ratio(const TetMesh& mesh, std::size_t t) {
  std::array<Eigen::Vector3d, 10> x;
  for (int i = 0; i < 4; ++i) x[static_cast<std::size_t>(i)] = mesh.nodes[static_cast<std::size_t>(mesh.tets[t][static_cast<std::size_t>(i)])];
  for (int e = 0; e < 6; ++e) x[4 + static_cast<std::size_t>(e)] = mesh.nodes[static_cast<std::size_t>(mesh.tet_mid_nodes[t][static_cast<std::size_t>(e)])];
  const double linear = straight_jacobian(x).determinant();
  if (!(linear > 0)) return 0.0;
  // Samples: corners, edge midpoints and the 4-point Gauss rule (a = 0.1381966, b = 0.5854102).
  static const std::vector<std::array<double, 3>> samples = [] {
    std::vector<std::array<double, 3>> s = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1},
                                            {0.5, 0, 0}, {0.5, 0.5, 0}, {0, 0.5, 0}, {0, 0, 0.5}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
    const double a = 0.1381966011250105, b = 0.5854101966249685;
    s.push_back({a, a, a});
    s.push_back({b, a, a});
    s.push_back({a, b, a});
    s.push_back({a, a, b});
    return s;
  }();
  double worst = std::numeric_limits<double>::infinity();
  for (const auto& s : samples) worst = std::min(worst, jacobian_det(x, s[0], s[1], s[2]));
  return worst / linear;
}

SecondOrderReport make_second_order(TetMesh& mesh, const SecondOrderParams& params) {
  params.validate();
  SecondOrderReport report;
  const std::size_t corner_nodes = mesh.nodes.size();

  // Area-weighted outward vertex normals of the boundary.
  std::vector<Eigen::Vector3d> normal(corner_nodes, Eigen::Vector3d::Zero());
  std::unordered_map<std::uint64_t, bool> boundary_edge;
  for (const auto& f : mesh.boundary_faces) {
    const Eigen::Vector3d n = (mesh.nodes[static_cast<std::size_t>(f[1])] - mesh.nodes[static_cast<std::size_t>(f[0])])
                                  .cross(mesh.nodes[static_cast<std::size_t>(f[2])] - mesh.nodes[static_cast<std::size_t>(f[0])]);
    for (int c = 0; c < 3; ++c) {
      normal[static_cast<std::size_t>(f[static_cast<std::size_t>(c)])] += n;
      boundary_edge[edge_key(f[static_cast<std::size_t>(c)], f[static_cast<std::size_t>((c + 1) % 3)])] = true;
    }
  }
  for (auto& n : normal)
    if (n.squaredNorm() > 0) n.normalize();

  std::unordered_map<std::uint64_t, int> mid;
  mid.reserve(mesh.tets.size() * 2);
  std::vector<Eigen::Vector3d> straight;  // straight position per mid node (index - corner_nodes)
  mesh.tet_mid_nodes.assign(mesh.tets.size(), {});
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    for (std::size_t e = 0; e < 6; ++e) {
      const int a = mesh.tets[t][static_cast<std::size_t>(kEdges[e][0])];
      const int b = mesh.tets[t][static_cast<std::size_t>(kEdges[e][1])];
      auto [it, inserted] = mid.emplace(edge_key(a, b), static_cast<int>(mesh.nodes.size()));
      if (inserted) {
        const Eigen::Vector3d& pa = mesh.nodes[static_cast<std::size_t>(a)];
        const Eigen::Vector3d& pb = mesh.nodes[static_cast<std::size_t>(b)];
        Eigen::Vector3d m = 0.5 * (pa + pb);
        straight.push_back(m);
        if (boundary_edge.count(edge_key(a, b))) {
          ++report.boundary_edges;
          if (params.curve_boundary) {
            // Cubic Hermite midpoint with tangents projected into the tangent planes at a and b.
            const Eigen::Vector3d d = pb - pa;
            const Eigen::Vector3d& na = normal[static_cast<std::size_t>(a)];
            const Eigen::Vector3d& nb = normal[static_cast<std::size_t>(b)];
            m += (d.dot(nb) * nb - d.dot(na) * na) / 8.0;
            if ((m - straight.back()).squaredNorm() > 0) ++report.curved;
          }
        }
        mesh.nodes.push_back(m);
      }
      mesh.tet_mid_nodes[t][e] = it->second;
    }
  }
  report.edges = mesh.nodes.size() - corner_nodes;

  // Straighten curved nodes of any element whose Jacobian is no longer positive; repeat
  // until no element fails. Straightening a node can invert a neighbour that shares the edge
  // and keeps its other nodes curved, so a fix may cascade; every round that changes anything
  // straightens at least one of the finitely many curved nodes, so the loop ends, with every
  // element's Jacobian positive at the samples (an all-straight element has ratio 1).
  if (params.curve_boundary) {
    for (;;) {
      std::size_t fixed = 0;
      for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
        if (quadratic_jacobian_ratio(mesh, t) > 0.0) continue;
        for (int node : mesh.tet_mid_nodes[t]) {
          Eigen::Vector3d& p = mesh.nodes[static_cast<std::size_t>(node)];
          const Eigen::Vector3d& s = straight[static_cast<std::size_t>(node) - corner_nodes];
          if ((p - s).squaredNorm() > 0) {
            p = s;
            ++fixed;
          }
        }
      }
      report.kept_straight += fixed;
      if (!fixed) break;
    }
    report.curved -= std::min(report.curved, report.kept_straight);
  }
  report.min_jacobian_ratio = std::numeric_limits<double>::infinity();
  for (std::size_t t = 0; t < mesh.tets.size(); ++t)
    report.min_jacobian_ratio = std::min(report.min_jacobian_ratio, quadratic_jacobian_ratio(mesh, t));
  for (std::size_t i = corner_nodes; i < mesh.nodes.size(); ++i)
    report.max_offset_mm = std::max(report.max_offset_mm, (mesh.nodes[i] - straight[i - corner_nodes]).norm());
  return report;
}

nlohmann::json to_json(const SecondOrderReport& r) {
  return {{"edges", r.edges}, {"boundary_edges", r.boundary_edges}, {"curved", r.curved},
          {"kept_straight", r.kept_straight}, {"max_offset_mm", r.max_offset_mm},
          {"min_jacobian_ratio", r.min_jacobian_ratio}};
}

}  // namespace ctmesh::tetmesh
