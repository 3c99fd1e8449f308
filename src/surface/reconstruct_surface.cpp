#include "surface/reconstruct_surface.h"

#include "core/errors.h"
#include "core/timer.h"
#include "surface/internal.h"

#include <nlohmann/json.hpp>

namespace ctmesh::surface {

void SurfaceParams::validate() const {
  cover.validate();
  connectivity.validate();
  optimize.validate();
}

SurfaceResult reconstruct_surface(const PointCloud& cloud, const TriangleMesh& carrier, const SurfaceParams& params) {
  params.validate();
  if (cloud.size() == 0) throw InvalidInput("reconstruct_surface: the point cloud is empty");
  if (!cloud.has_normals()) throw InvalidInput("reconstruct_surface: the point cloud has no normals");
  if (carrier.empty()) throw InvalidInput("reconstruct_surface: the carrier mesh is empty");
  Stopwatch sw;
  const detail::CoverSolver solver(cloud, params.cover);
  SurfaceResult res;
  CoverResult cov = detail::run_cover(solver);
  res.report.cover = cov.report;
  DualResult dual = detail::run_dual(solver, cov.spheres, carrier, params.connectivity);
  res.report.connectivity = dual.report;
  if (params.use_optimize && dual.report.closed_oriented_manifold) {
    OptimizeResult opt = detail::run_optimize(solver, dual.mesh, carrier.triangles.size(), params.optimize);
    res.report.optimize = opt.report;
    res.report.optimized = true;
    res.mesh = std::move(opt.mesh);
  } else {
    res.mesh = std::move(dual.mesh);
  }
  res.report.vertices = res.mesh.vertices.size();
  res.report.triangles = res.mesh.triangles.size();
  res.report.seconds = sw.seconds();
  return res;
}

nlohmann::json to_json(const SurfaceReport& r) {
  return nlohmann::json{{"cover", to_json(r.cover)},
                        {"connectivity", to_json(r.connectivity)},
                        {"optimize", to_json(r.optimize)},
                        {"optimized", r.optimized},
                        {"vertices", r.vertices},
                        {"triangles", r.triangles},
                        {"seconds", r.seconds}};
}

}  // namespace ctmesh::surface
