#pragma once
/// \file predicates.h
/// Robust geometric predicates on double coordinates, adaptive as in Shewchuk 1997
/// ("Adaptive precision floating-point arithmetic and fast robust geometric predicates"): a
/// floating-point filter with the a-priori error bound, then the exact determinant of the
/// rounded coordinate differences (exact when they are, the common case on meshes), a
/// corrected estimate, and only then the full expansion evaluation; so nearly coplanar
/// configurations are decided correctly, and exact zeros cheaply. The results are exact signs
/// for finite inputs whose products neither overflow nor underflow (docs/predicates.md).

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace ctmesh::check {

/// Sign of det[a − d, b − d, c − d]: +1 when d lies below the plane of (a, b, c) seen with
/// a, b, c counter-clockwise (i.e. on the side opposite to (b − a) × (c − a)), −1 above, 0 coplanar.
/// Note the sign convention: orient3d(a,b,c,d) = −sign(((b−a)×(c−a))·(d−a)).
int orient3d(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c, const Eigen::Vector3d& d);

/// Sign of det[a − c, b − c] in the plane: +1 when a, b, c are counter-clockwise, 0 collinear.
int orient2d(double ax, double ay, double bx, double by, double cx, double cy);

/// True when the closed triangles (a0, a1, a2) and (b0, b1, b2) have a common point. Both
/// triangles must be non-degenerate (not collinear). Exact.
bool triangles_intersect(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1, const Eigen::Vector3d& a2,
                         const Eigen::Vector3d& b0, const Eigen::Vector3d& b1, const Eigen::Vector3d& b2);

/// True when the closed segment (p, q) and the closed, non-degenerate triangle (a, b, c) have a
/// common point. Exact.
bool segment_triangle_intersect(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& a,
                                const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// True when the three points are exactly collinear (or coincident).
bool collinear(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

}  // namespace ctmesh::check
