#pragma once
/// \file measures.h
/// Basic per-triangle and per-mesh measures: the one implementation of each for
/// the whole project (marching cubes, reconstruction, exporters and evaluation
/// call these). All lengths are millimetres (ALGORITHMS §12.2, §12.3).

#include "core/mesh.h"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <vector>

namespace ctmesh::check {

/// Area of triangle (a, b, c) in mm², ½‖(b − a) × (c − a)‖.
double triangle_area(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// Radius ratio ρ = 2 r_in / r_circ = 8K²/(s·a·b·c) of a triangle (ALGORITHMS §12.3).
/// K is taken from the cross product (stable for needles), s is the semi-perimeter.
/// Returns 0 when a·b·c = 0 or K < 1e-14 (a² + b² + c²) (degenerate triangle, also for
/// non-finite input); the result is clamped to [0, 1]. Equilateral → 1, right isosceles → 0.828.
double radius_ratio(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// Smallest interior angle of triangle (a, b, c) in degrees, in [0, 60]; 0 for degenerate
/// triangles (a zero-length side). Computed with atan2(|cross|, dot), accurate for needles.
double min_angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// Axis-aligned bounding box of the finite vertex positions (mm).
struct BoundingBox {
  Eigen::Vector3d min_mm = Eigen::Vector3d::Zero();  ///< per-axis minimum
  Eigen::Vector3d max_mm = Eigen::Vector3d::Zero();  ///< per-axis maximum
  bool empty = true;                                 ///< true when there is no finite vertex
  /// Δx × Δy × Δz in mm (zero when empty).
  Eigen::Vector3d extent_mm() const { return empty ? Eigen::Vector3d::Zero() : Eigen::Vector3d(max_mm - min_mm); }
  /// Centre of the box (origin when empty).
  Eigen::Vector3d centre_mm() const { return empty ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0.5 * (min_mm + max_mm)); }
};

/// Bounding box over all finite vertices (referenced or not).
BoundingBox bounding_box(const TriangleMesh& mesh);

/// Total area Σ ½‖(b − a) × (c − a)‖ in mm². Triangles with an out-of-range index are skipped.
double surface_area_mm2(const TriangleMesh& mesh);

/// Volume by the divergence theorem, (1/6) Σ (a − o)·((b − o) × (c − o)) with o the
/// bounding-box centre (reduces cancellation), in mm³. Positive for a closed, outward
/// oriented mesh (core/mesh.h convention). Only meaningful for closed, consistently oriented
/// meshes: run topology() first. Triangles with an out-of-range index are skipped.
double signed_volume_mm3(const TriangleMesh& mesh);

/// Signed volume of one triangle's cone about `origin`, (1/6) (a − o)·((b − o) × (c − o)).
double signed_volume_term_mm3(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                              const Eigen::Vector3d& origin);

/// Connected components of the faces, two faces being connected when they share an edge
/// (an unordered vertex pair; non-manifold edges connect all their faces, a shared vertex alone
/// does not).
struct Components {
  std::vector<int> face_component;  ///< per face, in [0, count); components are numbered by their lowest face
  int count = 0;                    ///< number of components
};

/// Union–find over faces sharing an edge, linear time (vertex–face incidence lists).
/// Faces with an out-of-range or repeated vertex index form components of their own.
Components face_components(const TriangleMesh& mesh);

}  // namespace ctmesh::check
