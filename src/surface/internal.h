#pragma once
/// \file internal.h
/// INTERNAL to src/surface: stage bodies that share one CoverSolver (one kd-tree
/// and one set of point weights) so that reconstruct_surface() builds them once.

#include "surface/dual_mesh.h"
#include "surface/local_fit.h"
#include "surface/optimize.h"

namespace ctmesh::surface::detail {

CoverResult run_cover(const CoverSolver& solver);
DualResult run_dual(const CoverSolver& solver, const std::vector<Sphere>& spheres, const TriangleMesh& carrier,
                    const ConnectivityParams& params);
OptimizeResult run_optimize(const CoverSolver& solver, const TriangleMesh& mesh, std::size_t carrier_triangles,
                            const OptimizeParams& params);

}  // namespace ctmesh::surface::detail
