#pragma once
/// \file ellipsoid_distance.h
/// Internal to src/phantom: exact point-to-ellipsoid distance.

#include <Eigen/Dense>

namespace ctmesh::phantom::detail {

/// Closest point on the ellipsoid (x/a)^2 + (y/b)^2 + (z/c)^2 = 1 (axis-aligned, centred)
/// to q, by D. Eberly's bisection on the foot-point equation ("Distance from a point to an
/// ellipse, an ellipsoid, or a hyperellipsoid", Geometric Tools, 2013), which converges to
/// rounding for every query including points on the axes and the medial surface.
Eigen::Vector3d closest_point_on_ellipsoid(const Eigen::Vector3d& semi_axes, const Eigen::Vector3d& q);

}  // namespace ctmesh::phantom::detail
