// Sampling, exact distances and the per-mesh measures of compare.h. Sums over samples are
// taken sequentially after the parallel distance pass, so results do not depend on threads.
#include "compare/compare.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <utility>

#include "check/aabb_tree.h"
#include "core/errors.h"

namespace ctmesh::compare {

namespace {

using Vec = Eigen::Vector3d;
constexpr double kRadToDeg = 57.295779513082320876798;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// SplitMix64 (Steele, Lea, Flood 2014): tiny, good enough for sample positions, and seedable
// per face so that the samples do not depend on the thread schedule.
struct SplitMix {
  std::uint64_t s;
  std::uint64_t next() {
    std::uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * (1.0 / 9007199254740992.0); }  // [0, 1)
};

SplitMix face_stream(std::uint64_t seed, int face) {
  SplitMix m{seed * 0x2545f4914f6cdd1dULL + static_cast<std::uint64_t>(face) * 0x9e3779b97f4a7c15ULL + 1};
  m.next();
  return m;
}

bool usable(const TriangleMesh& m, const std::array<int, 3>& t) {
  const int nv = static_cast<int>(m.vertices.size());
  for (int c = 0; c < 3; ++c)
    if (t[c] < 0 || t[c] >= nv || !m.vertices[t[c]].allFinite()) return false;
  return true;
}

Vec closest_on_segment(const Vec& p, const Vec& a, const Vec& b) {
  const Vec ab = b - a;
  const double l2 = ab.squaredNorm();
  if (!(l2 > 0.0)) return a;
  const double t = std::clamp((p - a).dot(ab) / l2, 0.0, 1.0);
  return a + t * ab;
}

// Closest point on triangle abc to p by Voronoi regions (Ericson, Real-Time Collision
// Detection, 2005, §5.1.5). Degenerate (collinear) triangles fall back to the three sides.
Vec closest_on_triangle(const Vec& p, const Vec& a, const Vec& b, const Vec& c) {
  const Vec ab = b - a, ac = c - a, ap = p - a;
  // The region tests divide by |ab|², |ac|² and |bc|² (d1 − d3 = ab·ab, ...) and by the area:
  // a triangle with a zero-length side or zero area is handled as its three sides.
  if (!(ab.cross(ac).squaredNorm() > 0.0)) {
    Vec best = closest_on_segment(p, a, b);
    for (const Vec& q : {closest_on_segment(p, b, c), closest_on_segment(p, c, a)})
      if ((q - p).squaredNorm() < (best - p).squaredNorm()) best = q;
    return best;
  }
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) return a;
  const Vec bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return a + (d1 / (d1 - d3)) * ab;
  const Vec cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return a + (d2 / (d2 - d6)) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  const double sum = va + vb + vc;
  if (!(sum > 0.0) || !std::isfinite(sum)) {
    Vec best = closest_on_segment(p, a, b);
    for (const Vec& q : {closest_on_segment(p, b, c), closest_on_segment(p, c, a)})
      if ((q - p).squaredNorm() < (best - p).squaredNorm()) best = q;
    return best;
  }
  return a + ab * (vb / sum) + ac * (vc / sum);
}

}  // namespace

// ---------------------------------------------------------------------------------------------

void CompareParams::validate() const {
  if (!(samples_per_mm2 > 0.0 && std::isfinite(samples_per_mm2)))
    throw InvalidParameter("CompareParams::samples_per_mm2 = " + std::to_string(samples_per_mm2) + ": must be > 0");
  if (radius_ratio_bins < 1 || radius_ratio_bins > 1000)
    throw InvalidParameter("CompareParams::radius_ratio_bins = " + std::to_string(radius_ratio_bins) +
                           ": must be in [1, 1000]");
  if (max_samples == 0) throw InvalidParameter("CompareParams::max_samples = 0: must be > 0");
}

SurfaceSamples sample_surface(const TriangleMesh& mesh, const CompareParams& params) {
  params.validate();
  const int nf = static_cast<int>(mesh.triangles.size());
  std::vector<std::size_t> count(nf + 1, 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, nf, 4096), [&](const tbb::blocked_range<int>& r) {
    for (int f = r.begin(); f < r.end(); ++f) {
      const auto& t = mesh.triangles[f];
      if (!usable(mesh, t)) continue;
      const double n = check::triangle_area(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]) *
                       params.samples_per_mm2;
      const double whole = std::floor(n);
      SplitMix rng = face_stream(params.seed, f);
      count[f + 1] = static_cast<std::size_t>(whole) + (rng.uniform() < n - whole ? 1 : 0);
    }
  });
  for (int f = 0; f < nf; ++f) count[f + 1] += count[f];
  const std::size_t total = count[nf];
  if (total > params.max_samples)
    throw InvalidParameter("compare: " + std::to_string(total) + " area samples exceed CompareParams::max_samples = " +
                           std::to_string(params.max_samples) + " (lower --samples-per-mm2)");
  SurfaceSamples s;
  s.area_samples = total;
  s.points.resize(total);
  s.faces.resize(total);
  tbb::parallel_for(tbb::blocked_range<int>(0, nf, 4096), [&](const tbb::blocked_range<int>& r) {
    for (int f = r.begin(); f < r.end(); ++f) {
      if (count[f + 1] == count[f]) continue;
      const auto& t = mesh.triangles[f];
      const Vec &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
      SplitMix rng = face_stream(params.seed, f);
      rng.uniform();  // the draw that decided the count
      for (std::size_t k = count[f]; k < count[f + 1]; ++k) {
        const double s1 = std::sqrt(rng.uniform()), r2 = rng.uniform();
        s.points[k] = (1.0 - s1) * a + s1 * (1.0 - r2) * b + s1 * r2 * c;
        s.faces[k] = f;
      }
    }
  });
  if (params.include_vertices) {
    std::vector<std::uint8_t> used(mesh.vertices.size(), 0);
    for (const auto& t : mesh.triangles)
      if (usable(mesh, t))
        for (int c = 0; c < 3; ++c) used[t[c]] = 1;
    for (std::size_t v = 0; v < used.size(); ++v)
      if (used[v]) s.points.push_back(mesh.vertices[v]);
    s.vertex_samples = s.points.size() - total;
  }
  return s;
}

// ---------------------------------------------------------------------------------------------

struct SurfaceDistance::Impl {
  TriangleMesh mesh;
  std::vector<std::uint8_t> use;
  std::unique_ptr<check::detail::AabbTree> tree;
  int any_face = -1;

  double face_sq(int f, const Vec& p, Vec* q) const {
    const auto& t = mesh.triangles[f];
    const Vec c = closest_on_triangle(p, mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]);
    if (q) *q = c;
    return (c - p).squaredNorm();
  }
  // Nearest face with a warm start from `hint` (any usable face).
  int nearest(const Vec& p, int hint, double& best_sq) const {
    best_sq = face_sq(hint, p, nullptr);
    return tree->nearest(p, [&](int f) { return face_sq(f, p, nullptr); }, best_sq, hint);
  }
};

SurfaceDistance::SurfaceDistance(const TriangleMesh& mesh) : impl_(std::make_unique<Impl>()) {
  impl_->mesh = mesh;
  impl_->use.assign(mesh.triangles.size(), 0);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    if (usable(mesh, mesh.triangles[f])) {
      impl_->use[f] = 1;
      if (impl_->any_face < 0) impl_->any_face = static_cast<int>(f);
    }
  if (impl_->any_face < 0) throw InvalidInput("compare: the mesh has no usable triangle (all indices out of range or coordinates non-finite)");
  impl_->tree = std::make_unique<check::detail::AabbTree>(impl_->mesh, impl_->use);
}

SurfaceDistance::~SurfaceDistance() = default;
SurfaceDistance::SurfaceDistance(SurfaceDistance&&) noexcept = default;
SurfaceDistance& SurfaceDistance::operator=(SurfaceDistance&&) noexcept = default;

double SurfaceDistance::distance_mm(const Eigen::Vector3d& p, Eigen::Vector3d* closest, int* face) const {
  double d2 = 0.0;
  const int f = impl_->nearest(p, impl_->any_face, d2);
  if (closest) impl_->face_sq(f, p, closest);
  if (face) *face = f;
  return std::sqrt(d2);
}

std::vector<double> SurfaceDistance::distances_mm(const std::vector<Eigen::Vector3d>& points) const {
  std::vector<double> d(points.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 2048), [&](const tbb::blocked_range<std::size_t>& r) {
    int hint = impl_->any_face;
    for (std::size_t k = r.begin(); k < r.end(); ++k) {
      double d2 = 0.0;
      hint = impl_->nearest(points[k], hint, d2);
      d[k] = std::sqrt(d2);
    }
  });
  return d;
}

namespace {

// max over all samples, mean / RMS over the area samples (over all when there is none).
void accumulate(const std::vector<double>& d, std::size_t area, double& max_v, double& mean, double& rms) {
  max_v = 0.0;
  for (double x : d) max_v = std::max(max_v, std::abs(x));
  const std::size_t n = area > 0 ? area : d.size();
  double s = 0.0, s2 = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    s += std::abs(d[k]);
    s2 += d[k] * d[k];
  }
  mean = n > 0 ? s / static_cast<double>(n) : 0.0;
  rms = n > 0 ? std::sqrt(s2 / static_cast<double>(n)) : 0.0;
}

DistanceStats stats_of(const SurfaceSamples& s, const SurfaceDistance& to, std::chrono::steady_clock::time_point t0) {
  DistanceStats st;
  st.area_samples = s.area_samples;
  st.vertex_samples = s.vertex_samples;
  const std::vector<double> d = to.distances_mm(s.points);
  accumulate(d, s.area_samples, st.max_mm, st.mean_mm, st.rms_mm);
  st.seconds = seconds_since(t0);
  return st;
}

}  // namespace

DistanceStats one_sided_distance(const TriangleMesh& mesh, const SurfaceDistance& reference, const CompareParams& params) {
  const auto t0 = std::chrono::steady_clock::now();
  return stats_of(sample_surface(mesh, params), reference, t0);
}

TruthStats distance_to_truth(const TriangleMesh& mesh, const phantom::Shape& truth, const CompareParams& params) {
  const auto t0 = std::chrono::steady_clock::now();
  const SurfaceSamples s = sample_surface(mesh, params);
  std::vector<double> d(s.points.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, d.size(), 1024), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t k = r.begin(); k < r.end(); ++k) d[k] = truth.signed_distance_mm(s.points[k]);
  });
  TruthStats st;
  st.area_samples = s.area_samples;
  st.vertex_samples = s.vertex_samples;
  accumulate(d, s.area_samples, st.max_mm, st.mean_mm, st.rms_mm);
  const std::size_t n = s.area_samples > 0 ? s.area_samples : d.size();
  double sum = 0.0;
  for (std::size_t k = 0; k < n; ++k) sum += d[k];
  st.mean_signed_mm = n > 0 ? sum / static_cast<double>(n) : 0.0;

  const int nf = static_cast<int>(mesh.triangles.size());
  std::vector<double> angle(nf, -1.0), area(nf, 0.0);
  tbb::parallel_for(tbb::blocked_range<int>(0, nf, 1024), [&](const tbb::blocked_range<int>& r) {
    for (int f = r.begin(); f < r.end(); ++f) {
      const auto& t = mesh.triangles[f];
      if (!usable(mesh, t)) continue;
      const Vec &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
      const Vec cr = (b - a).cross(c - a);
      const double l = cr.norm();
      if (!(l > 0.0)) continue;
      const Vec n_true = truth.normal(truth.closest_point((a + b + c) / 3.0));
      angle[f] = std::atan2(cr.cross(n_true).norm(), cr.dot(n_true)) * kRadToDeg;
      area[f] = 0.5 * l;
    }
  });
  double wsum = 0.0, a2 = 0.0;
  for (int f = 0; f < nf; ++f) {
    if (angle[f] < 0.0) continue;
    wsum += area[f];
    a2 += area[f] * angle[f] * angle[f];
    st.normal_max_deg = std::max(st.normal_max_deg, angle[f]);
  }
  st.normal_rms_deg = wsum > 0.0 ? std::sqrt(a2 / wsum) : 0.0;
  st.seconds = seconds_since(t0);
  return st;
}

MeshSummary summarize_mesh(const TriangleMesh& mesh, const CompareParams& params) {
  params.validate();
  check::CheckParams cp;
  cp.self_intersections = false;
  cp.radius_ratio_bins = params.radius_ratio_bins;
  cp.max_examples = 0;
  const check::CheckReport r = check::check_mesh(mesh, cp);
  MeshSummary s;
  s.vertices = r.topology.vertex_count;
  s.faces = r.topology.face_count;
  s.edges = r.topology.edge_count;
  s.euler_characteristic = r.topology.euler_characteristic;
  s.components = static_cast<int>(r.topology.component_info.size());
  s.closed = r.closed();
  s.manifold = r.manifold();
  s.oriented = r.oriented();
  int g = 0;
  bool all = !r.topology.component_info.empty();
  for (const auto& c : r.topology.component_info) {
    if (!c.genus) all = false;
    g += c.genus.value_or(0);
  }
  if (all) s.genus = g;
  s.bbox = r.bbox;
  s.area_mm2 = r.area_mm2;
  s.volume_mm3 = r.volume_mm3;
  s.quality = r.quality;
  return s;
}

CompareReport compare_meshes(const std::vector<NamedMesh>& meshes, const NamedMesh* reference,
                             const phantom::Shape* truth, const CompareParams& params) {
  params.validate();
  if (!reference && !truth) throw InvalidParameter("compare_meshes: give a reference mesh, a truth, or both");
  for (const auto& m : meshes)
    if (!m.mesh) throw InvalidParameter("compare_meshes: mesh '" + m.name + "' is null");
  if (reference && !reference->mesh) throw InvalidParameter("compare_meshes: the reference mesh is null");
  const auto t0 = std::chrono::steady_clock::now();
  CompareReport rep;
  rep.params = params;
  if (truth) {
    rep.truth_name = truth->name() + " (analytic)";
    rep.truth_volume_mm3 = truth->exact_volume_mm3();
    rep.truth_area_mm2 = truth->exact_area_mm2();
  }

  std::unique_ptr<SurfaceDistance> ref_tree;
  SurfaceSamples ref_samples;
  if (reference) {
    rep.reference_name = reference->name;
    const auto tr = std::chrono::steady_clock::now();
    ref_tree = std::make_unique<SurfaceDistance>(*reference->mesh);
    if (params.symmetric) ref_samples = sample_surface(*reference->mesh, params);
    MeshComparison row;
    row.name = reference->name;
    row.is_reference = true;
    row.summary = summarize_mesh(*reference->mesh, params);
    if (truth) row.truth = distance_to_truth(*reference->mesh, *truth, params);
    row.seconds = seconds_since(tr);
    rep.rows.push_back(std::move(row));
  }
  for (const auto& m : meshes) {
    const auto tm = std::chrono::steady_clock::now();
    MeshComparison row;
    row.name = m.name;
    row.summary = summarize_mesh(*m.mesh, params);
    if (ref_tree) {
      row.to_reference = one_sided_distance(*m.mesh, *ref_tree, params);
      if (params.symmetric) {
        const auto ts = std::chrono::steady_clock::now();
        const SurfaceDistance own(*m.mesh);
        row.from_reference = stats_of(ref_samples, own, ts);
        row.symmetric_mm = std::max(row.to_reference->max_mm, row.from_reference->max_mm);
      }
    }
    if (truth) row.truth = distance_to_truth(*m.mesh, *truth, params);
    row.seconds = seconds_since(tm);
    rep.rows.push_back(std::move(row));
  }
  rep.seconds = seconds_since(t0);
  return rep;
}

}  // namespace ctmesh::compare
