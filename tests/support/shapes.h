#pragma once
/// \file shapes.h
/// Analytic test meshes shared by the test runners (check, tetmesh, FE exporters) and the
/// check benchmark: outward-oriented icospheres, boxes and tori.

#include "core/mesh.h"

#include <Eigen/Core>

namespace ctmesh::test {

/// Geodesic sphere: the icosahedron with each face split into frequency² triangles, vertices
/// projected on the sphere. 20·frequency² faces, 10·frequency² + 2 vertices, CCW seen from outside.
TriangleMesh icosphere(double radius_mm, int frequency, const Eigen::Vector3d& centre = Eigen::Vector3d::Zero());

/// Axis-aligned cube [min, min + size]³, 8 vertices, 12 triangles, outward.
TriangleMesh cube(double size_mm, const Eigen::Vector3d& min_corner = Eigen::Vector3d::Zero());

/// Axis-aligned box [lo, hi], 8 vertices, 12 triangles, outward (the same triangulation as cube()).
TriangleMesh box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);

/// Torus around the z axis (major radius R, minor r), nu × nv quads split in two, outward, genus 1.
TriangleMesh torus(double major_mm, double minor_mm, int nu, int nv);

/// Concatenates b after a (indices of b shifted).
/// Every face split into three at its centroid: vertex V + f is the centroid of face f, and
/// face f becomes faces 3f, 3f+1, 3f+2 (sides 01, 12, 20 with the centroid).
TriangleMesh split_at_centroids(const TriangleMesh& m);

TriangleMesh concat(const TriangleMesh& a, const TriangleMesh& b);

/// Reverses the winding of every face.
TriangleMesh flipped(TriangleMesh m);

}  // namespace ctmesh::test
