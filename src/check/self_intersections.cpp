// Broad phase: the tree joined with itself (each overlapping pair of boxes once, in parallel). Narrow phase: exact predicates, with shared vertices decided on
// canonical ids so that coincident vertices with different indices also count as shared.
#include "check/self_intersections.h"

#include "check/aabb_tree.h"
#include "check/measures.h"
#include "check/predicates.h"
#include "core/errors.h"
#include "core/timer.h"

#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

namespace ctmesh::check {

void SelfIntersectionParams::validate() const {
  if (!(near_fold_deg >= 0.0 && near_fold_deg <= 90.0))
    throw InvalidParameter("SelfIntersectionParams::near_fold_deg must be in [0, 90], got " +
                           std::to_string(near_fold_deg));
  if (!(near_contact_mm >= 0.0 && std::isfinite(near_contact_mm)))
    throw InvalidParameter("SelfIntersectionParams::near_contact_mm must be >= 0, got " + std::to_string(near_contact_mm));
  if (!(near_contact_rel >= 0.0 && near_contact_rel <= 0.01))
    throw InvalidParameter("SelfIntersectionParams::near_contact_rel must be in [0, 0.01], got " +
                           std::to_string(near_contact_rel));
}

namespace detail {

std::vector<int> canonical_vertices(const TriangleMesh& mesh) {
  const int nv = static_cast<int>(mesh.vertices.size());
  std::vector<int> order(nv), canon(nv);
  std::iota(order.begin(), order.end(), 0);
  std::iota(canon.begin(), canon.end(), 0);
  const auto& p = mesh.vertices;
  auto less = [&p](int a, int b) {
    if (p[a].x() != p[b].x()) return p[a].x() < p[b].x();
    if (p[a].y() != p[b].y()) return p[a].y() < p[b].y();
    if (p[a].z() != p[b].z()) return p[a].z() < p[b].z();
    return a < b;
  };
  // Non-finite vertices stay themselves (NaN breaks the ordering, so keep them out).
  order.erase(std::remove_if(order.begin(), order.end(), [&p](int v) { return !p[v].allFinite(); }), order.end());
  tbb::parallel_sort(order.begin(), order.end(), less);
  for (std::size_t k = 1; k < order.size(); ++k)
    if (p[order[k]] == p[order[k - 1]]) canon[order[k]] = canon[order[k - 1]];
  return canon;
}

namespace {

enum class PairResult { kNone, kIntersect, kNearFold, kNearContact };

struct Tri {
  Eigen::Vector3d p[3];
  int id[3];
};

// True when the opening angle between the half-planes of (p, q, c) and (p, q, d) about the
// edge pq is below the angle whose tangent is tan_max (no trigonometry per pair).
bool folded_below(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& c,
                  const Eigen::Vector3d& d, double tan_max) {
  const Eigen::Vector3d e = q - p;
  const double ee = e.squaredNorm();
  const Eigen::Vector3d u = (c - p) - e * (e.dot(c - p) / ee), w = (d - p) - e * (e.dot(d - p) / ee);
  const double cosine = u.dot(w);
  return cosine > 0 && u.cross(w).norm() < tan_max * cosine;
}

// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection §5.1.5).
Eigen::Vector3d closest_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                    const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

// Squared distance between segments p1q1 and p2q2, with the closest points (Ericson §5.1.9).
double segment_distance2(const Eigen::Vector3d& p1, const Eigen::Vector3d& q1, const Eigen::Vector3d& p2,
                         const Eigen::Vector3d& q2, Eigen::Vector3d& c1, Eigen::Vector3d& c2) {
  const Eigen::Vector3d d1 = q1 - p1, d2 = q2 - p2, r = p1 - p2;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s = 0, t = 0;
  if (a <= 0 && e <= 0) {
  } else if (a <= 0) {
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= 0) {
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2), denom = a * e - b * b;
      s = denom > 0 ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1) {
        t = 1;
        s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  c1 = p1 + d1 * s;
  c2 = p2 + d2 * t;
  return (c1 - c2).squaredNorm();
}

// Distance² between two disjoint triangles (the closest pair is a vertex–face or an edge–edge
// pair), with the midpoint of the closest points.
double triangle_distance2(const Tri& A, const Tri& B, Eigen::Vector3d& mid) {
  double best = std::numeric_limits<double>::infinity();
  for (int pass = 0; pass < 2; ++pass) {
    const Tri& S = pass == 0 ? A : B;
    const Tri& T = pass == 0 ? B : A;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d c = closest_on_triangle(S.p[k], T.p[0], T.p[1], T.p[2]);
      const double d = (c - S.p[k]).squaredNorm();
      if (d < best) {
        best = d;
        mid = 0.5 * (c + S.p[k]);
      }
    }
  }
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      Eigen::Vector3d c1, c2;
      const double d = segment_distance2(A.p[i], A.p[(i + 1) % 3], B.p[j], B.p[(j + 1) % 3], c1, c2);
      if (d < best) {
        best = d;
        mid = 0.5 * (c1 + c2);
      }
    }
  return best;
}

// True when every vertex of T is farther than tol from the plane of S on the same side.
bool beyond_plane(const Tri& S, const Tri& T, double tol) {
  Eigen::Vector3d n = (S.p[1] - S.p[0]).cross(S.p[2] - S.p[0]);
  const double len = n.norm();
  if (!(len > 0)) return false;
  n /= len;
  const double d0 = n.dot(T.p[0] - S.p[0]), d1 = n.dot(T.p[1] - S.p[0]), d2 = n.dot(T.p[2] - S.p[0]);
  return (d0 > tol && d1 > tol && d2 > tol) || (d0 < -tol && d1 < -tol && d2 < -tol);
}

// Two triangles sharing vertex A.p[i] == B.p[j]: nearly coplanar (planes within the angle whose
// tangent is tan_max) and overlapping, i.e. their wedges at the shared vertex intersect once
// projected on A's plane (each triangle lies in its wedge and contains its tip).
bool folded_at_vertex(const Tri& A, int i, const Tri& B, int j, double tan_max) {
  const Eigen::Vector3d na = (A.p[1] - A.p[0]).cross(A.p[2] - A.p[0]), nb = (B.p[1] - B.p[0]).cross(B.p[2] - B.p[0]);
  const double c = std::fabs(na.dot(nb));
  if (!(c > 0) || na.cross(nb).norm() >= tan_max * c) return false;
  Eigen::Vector3d e1 = A.p[(i + 1) % 3] - A.p[i];
  e1.normalize();
  const Eigen::Vector3d e2 = na.normalized().cross(e1);
  auto proj = [&](const Eigen::Vector3d& x) {
    const Eigen::Vector3d d = x - A.p[i];
    return Eigen::Vector2d(d.dot(e1), d.dot(e2));
  };
  auto cross2 = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); };
  Eigen::Vector2d u1 = proj(A.p[(i + 1) % 3]), u2 = proj(A.p[(i + 2) % 3]);
  Eigen::Vector2d w1 = proj(B.p[(j + 1) % 3]), w2 = proj(B.p[(j + 2) % 3]);
  if (cross2(u1, u2) < 0) std::swap(u1, u2);
  if (cross2(w1, w2) < 0) std::swap(w1, w2);
  // Strictly inside an open wedge, with a relative angular margin so that wedges that only
  // share a side (a flat fan) do not count.
  auto inside = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& d) {
    const double eps = 1e-9;
    return cross2(a, d) > eps * a.norm() * d.norm() && cross2(d, b) > eps * b.norm() * d.norm();
  };
  auto same_dir = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.dot(b) > 0 && std::fabs(cross2(a, b)) <= 1e-9 * a.norm() * b.norm();
  };
  return inside(u1, u2, w1) || inside(u1, u2, w2) || inside(w1, w2, u1) || inside(w1, w2, u2) ||
         (same_dir(u1, w1) && same_dir(u2, w2));
}

PairResult test_pair(const Tri& A, const Tri& B, double tan_fold, double contact) {
  int sa[3], sb[3], shared = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (A.id[i] == B.id[j]) {
        sa[shared] = i;
        sb[shared] = j;
        ++shared;
      }
  if (shared == 0) {
    if (triangles_intersect(A.p[0], A.p[1], A.p[2], B.p[0], B.p[1], B.p[2])) return PairResult::kIntersect;
    if (contact > 0 && !beyond_plane(A, B, contact) && !beyond_plane(B, A, contact)) {
      Eigen::Vector3d mid;
      if (triangle_distance2(A, B, mid) < contact * contact) return PairResult::kNearContact;
    }
    return PairResult::kNone;
  }
  if (shared == 1) {
    const int i = sa[0], j = sb[0];
    const Eigen::Vector3d &a1 = A.p[(i + 1) % 3], &a2 = A.p[(i + 2) % 3];
    const Eigen::Vector3d &b1 = B.p[(j + 1) % 3], &b2 = B.p[(j + 2) % 3];
    // Quick exact reject (most candidates are neighbours in a fan): when b1 and b2 lie strictly
    // on one side of A's plane, B meets that plane only in the shared vertex.
    const int o1 = orient3d(A.p[0], A.p[1], A.p[2], b1);
    const bool separated = o1 != 0 && o1 == orient3d(A.p[0], A.p[1], A.p[2], b2);
    if (!separated && (segment_triangle_intersect(a1, a2, B.p[0], B.p[1], B.p[2]) ||
                       segment_triangle_intersect(b1, b2, A.p[0], A.p[1], A.p[2])))
      return PairResult::kIntersect;
    if (tan_fold > 0 && folded_at_vertex(A, i, B, j, tan_fold)) return PairResult::kNearContact;
    return PairResult::kNone;
  }
  if (shared == 2) {
    const Eigen::Vector3d& p = A.p[sa[0]];
    const Eigen::Vector3d& q = A.p[sa[1]];
    const Eigen::Vector3d& c = A.p[3 - sa[0] - sa[1]];
    const Eigen::Vector3d& d = B.p[3 - sb[0] - sb[1]];
    if (orient3d(p, q, c, d) == 0) {
      // Coplanar: folded onto each other iff c and d are on the same side of pq. Project on a
      // plane where (p, q, c) is not degenerate.
      for (int drop = 0; drop < 3; ++drop) {
        const int x = (drop + 1) % 3, y = (drop + 2) % 3;
        const int oc = orient2d(p[x], p[y], q[x], q[y], c[x], c[y]);
        if (oc == 0) continue;
        const int od = orient2d(p[x], p[y], q[x], q[y], d[x], d[y]);
        return oc == od ? PairResult::kIntersect : PairResult::kNone;
      }
      return PairResult::kNone;
    }
    if (tan_fold > 0 && folded_below(p, q, c, d, tan_fold)) return PairResult::kNearFold;
    return PairResult::kNone;
  }
  return PairResult::kIntersect;  // three shared positions: coincident triangles
}

// A point of the intersection of two intersecting triangles, for the report (floating point).
Eigen::Vector3d intersection_point(const Tri& A, const Tri& B) {
  for (int pass = 0; pass < 2; ++pass) {
    const Tri& S = pass == 0 ? A : B;
    const Tri& T = pass == 0 ? B : A;
    const Eigen::Vector3d n = (T.p[1] - T.p[0]).cross(T.p[2] - T.p[0]);
    for (int e = 0; e < 3; ++e) {
      const Eigen::Vector3d &p = S.p[e], &q = S.p[(e + 1) % 3];
      bool endpoint_shared = false;
      for (int k = 0; k < 3; ++k)
        endpoint_shared = endpoint_shared || S.id[e] == T.id[k] || S.id[(e + 1) % 3] == T.id[k];
      if (endpoint_shared) continue;
      if (!segment_triangle_intersect(p, q, T.p[0], T.p[1], T.p[2])) continue;
      const double dp = n.dot(p - T.p[0]), dq = n.dot(q - T.p[0]);
      if (dp != dq) return p + (q - p) * (dp / (dp - dq));
      // Coplanar: an endpoint inside the other triangle if there is one (a degenerate segment
      // is a point-in-triangle test), else the segment's midpoint.
      if (segment_triangle_intersect(p, p, T.p[0], T.p[1], T.p[2])) return p;
      if (segment_triangle_intersect(q, q, T.p[0], T.p[1], T.p[2])) return q;
      return 0.5 * (p + q);
    }
  }
  return (A.p[0] + A.p[1] + A.p[2] + B.p[0] + B.p[1] + B.p[2]) / 6.0;
}

struct Hit {
  int f, g;
  PairResult kind;
};

}  // namespace

double contact_distance_mm(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face,
                           const SelfIntersectionParams& params) {
  // Relative to the diagonal of the tested faces' bounding box.
  double diagonal = 0.0;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (std::size_t f = 0; f < use_face.size(); ++f)
    if (use_face[f])
      for (int v : mesh.triangles[f]) {
        lo = lo.cwiseMin(mesh.vertices[v]);
        hi = hi.cwiseMax(mesh.vertices[v]);
      }
  if (lo.x() <= hi.x()) diagonal = (hi - lo).norm();
  return std::max(params.near_contact_mm, params.near_contact_rel * diagonal);
}

SelfIntersectionReport find_self_intersections(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face,
                                               const std::vector<int>& canonical,
                                               const SelfIntersectionParams& params) {
  params.validate();
  Stopwatch watch;
  SelfIntersectionReport rep;
  const double contact = contact_distance_mm(mesh, use_face, params);
  rep.near_contact_distance_mm = contact;
  const AabbTree tree(mesh, use_face, 0.5 * contact);
  rep.faces_tested = tree.items().size();
  auto tri = [&](int f) {
    Tri t;
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.triangles[f][k];
      t.p[k] = mesh.vertices[v];
      t.id[k] = canonical[v];
    }
    return t;
  };
  struct Local {
    std::vector<Hit> hits;
    std::size_t candidates = 0;
  };
  tbb::enumerable_thread_specific<Local> locals;
  const double tan_fold = std::tan(params.near_fold_deg * M_PI / 180.0);
  tree.self_pairs([&](int f, int g) {
    Local& local = locals.local();
    ++local.candidates;
    if (f > g) std::swap(f, g);
    const PairResult res = test_pair(tri(f), tri(g), tan_fold, contact);
    if (res != PairResult::kNone) local.hits.push_back({f, g, res});
  });
  std::vector<Hit> hits;
  for (auto& l : locals) {
    rep.candidate_pairs += l.candidates;
    hits.insert(hits.end(), l.hits.begin(), l.hits.end());
  }
  std::sort(hits.begin(), hits.end(), [](const Hit& x, const Hit& y) { return x.f != y.f ? x.f < y.f : x.g < y.g; });
  std::vector<int> involved;
  for (const Hit& h : hits) {
    const Tri A = tri(h.f), B = tri(h.g);
    if (h.kind == PairResult::kIntersect) {
      const bool keep = rep.intersecting_pairs.examples.size() < params.max_examples;
      rep.intersecting_pairs.add(Location{{h.f, h.g}, {-1, -1}, keep ? intersection_point(A, B) : Eigen::Vector3d::Zero()},
                                 params.max_examples);
      involved.push_back(h.f);
      involved.push_back(h.g);
    } else if (h.kind == PairResult::kNearContact) {
      int shared = -1;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          if (A.id[i] == B.id[j]) shared = mesh.triangles[h.f][i];
      Eigen::Vector3d where = shared >= 0 ? mesh.vertices[shared] : Eigen::Vector3d::Zero();
      if (shared < 0) triangle_distance2(A, B, where);
      rep.near_contacts.add(Location{{h.f, h.g}, {shared, -1}, where}, params.max_examples);
    } else {
      int shared[2] = {-1, -1}, n = 0;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          if (A.id[i] == B.id[j] && n < 2) shared[n++] = mesh.triangles[h.f][i];
      rep.near_folds.add(Location{{h.f, h.g}, {shared[0], shared[1]},
                                  0.5 * (mesh.vertices[shared[0]] + mesh.vertices[shared[1]])},
                         params.max_examples);
    }
  }
  std::sort(involved.begin(), involved.end());
  rep.faces_involved = static_cast<std::size_t>(std::unique(involved.begin(), involved.end()) - involved.begin());
  rep.seconds = watch.seconds();
  return rep;
}

}  // namespace detail

namespace {
/// Faces the test runs on: valid indices, finite coordinates, non-collinear vertices, and not a
/// duplicate (by sorted index triple) of an earlier face.
std::vector<std::uint8_t> testable_faces(const TriangleMesh& mesh) {
  const int nf = static_cast<int>(mesh.triangles.size());
  std::vector<std::uint8_t> use(nf, 0);
  std::vector<std::pair<std::array<int, 3>, int>> keys;
  keys.reserve(nf);
  for (int f = 0; f < nf; ++f) {
    const auto& t = mesh.triangles[f];
    bool ok = true;
    for (int v : t) ok = ok && v >= 0 && v < static_cast<int>(mesh.vertices.size()) && mesh.vertices[v].allFinite();
    if (!ok || t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;
    if (collinear(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]])) continue;
    auto s = t;
    std::sort(s.begin(), s.end());
    keys.push_back({s, f});
  }
  tbb::parallel_sort(keys.begin(), keys.end());
  for (std::size_t k = 0; k < keys.size(); ++k)
    if (k == 0 || keys[k].first != keys[k - 1].first) use[keys[k].second] = 1;
  return use;
}
}  // namespace

SelfIntersectionReport find_self_intersections(const TriangleMesh& mesh, const SelfIntersectionParams& params) {
  params.validate();
  return detail::find_self_intersections(mesh, testable_faces(mesh), detail::canonical_vertices(mesh), params);
}

std::vector<std::array<int, 2>> intersecting_pairs_near(const TriangleMesh& mesh, const std::vector<std::uint8_t>& changed) {
  SelfIntersectionParams only_intersections;
  only_intersections.near_fold_deg = 0;
  only_intersections.near_contact_mm = only_intersections.near_contact_rel = 0;
  return intersecting_pairs_near(mesh, changed, only_intersections);
}

std::vector<std::array<int, 2>> intersecting_pairs_near(const TriangleMesh& mesh, const std::vector<std::uint8_t>& changed,
                                                        const SelfIntersectionParams& params) {
  params.validate();
  if (changed.size() != mesh.triangles.size())
    throw InvalidInput("intersecting_pairs_near: " + std::to_string(changed.size()) + " change flags for " +
                       std::to_string(mesh.triangles.size()) + " faces");
  std::vector<std::uint8_t> use = testable_faces(mesh);
  std::vector<std::uint8_t> moved(use.size(), 0);
  bool any = false;
  for (std::size_t f = 0; f < use.size(); ++f) any |= (moved[f] = static_cast<std::uint8_t>(use[f] && changed[f])) != 0;
  if (!any) return {};
  // The contact distance of a whole test (relative to all tested faces), then only faces near
  // the changed ones: every face that can meet (or come within that distance of) a changed one
  // has a box overlapping that face's box, both grown by half the distance.
  SelfIntersectionParams sip = params;
  sip.max_examples = std::numeric_limits<std::size_t>::max() / 2;
  sip.near_contact_mm = detail::contact_distance_mm(mesh, use, params);
  sip.near_contact_rel = 0;
  const double margin = 0.5 * sip.near_contact_mm;
  const detail::AabbTree around(mesh, moved, margin);
  const int nf = static_cast<int>(mesh.triangles.size());
  tbb::parallel_for(tbb::blocked_range<int>(0, nf, 4096), [&](const tbb::blocked_range<int>& r) {
    for (int f = r.begin(); f < r.end(); ++f) {
      if (!use[static_cast<std::size_t>(f)] || moved[static_cast<std::size_t>(f)]) continue;
      bool near = false;
      around.query(detail::face_box(mesh, f, margin), [&](int) { near = true; });
      use[static_cast<std::size_t>(f)] = near;
    }
  });
  const SelfIntersectionReport rep = detail::find_self_intersections(mesh, use, detail::canonical_vertices(mesh), sip);
  std::vector<std::array<int, 2>> out;
  for (const Finding* finding : {&rep.intersecting_pairs, &rep.near_folds, &rep.near_contacts})
    for (const auto& loc : finding->examples)
      if (changed[static_cast<std::size_t>(loc.faces[0])] || changed[static_cast<std::size_t>(loc.faces[1])])
        out.push_back({loc.faces[0], loc.faces[1]});
  std::sort(out.begin(), out.end());
  return out;
}

namespace detail {

SelfIntersectionReport self_intersections_of_changed(const TriangleMesh& mesh, const std::vector<std::uint8_t>& changed,
                                                     const SelfIntersectionParams& params, FaceRule rule) {
  params.validate();
  const int nf = static_cast<int>(mesh.triangles.size());
  const int nv = static_cast<int>(mesh.vertices.size());
  if (changed.size() != mesh.triangles.size())
    throw InvalidInput("self-intersections of changed faces: " + std::to_string(changed.size()) + " change flags for " +
                       std::to_string(mesh.triangles.size()) + " faces");
  const auto& P = mesh.vertices;
  // Valid indices, finite coordinates, distinct indices: what both rules ask first.
  std::vector<std::uint8_t> finite(static_cast<std::size_t>(nv)), is_plain(static_cast<std::size_t>(nf));
  tbb::parallel_for(tbb::blocked_range<int>(0, nv, 16384), [&](const tbb::blocked_range<int>& r) {
    for (int v = r.begin(); v < r.end(); ++v) finite[static_cast<std::size_t>(v)] = P[v].allFinite();
  });
  tbb::parallel_for(tbb::blocked_range<int>(0, nf, 16384), [&](const tbb::blocked_range<int>& r) {
    for (int f = r.begin(); f < r.end(); ++f) {
      const auto& t = mesh.triangles[static_cast<std::size_t>(f)];
      bool ok = t[0] != t[1] && t[1] != t[2] && t[0] != t[2];
      for (int v : t) ok = ok && v >= 0 && v < nv && finite[static_cast<std::size_t>(v)];
      is_plain[static_cast<std::size_t>(f)] = ok;
    }
  });
  const auto plain = [&](int f) { return is_plain[static_cast<std::size_t>(f)] != 0; };
  // The rest of the rule (duplicates aside, decided below among the faces tested).
  const auto tested = [&](int f) {
    if (!plain(f)) return false;
    const auto& t = mesh.triangles[static_cast<std::size_t>(f)];
    const auto &a = P[t[0]], &b = P[t[1]], &c = P[t[2]];
    if (rule == FaceRule::kTestable) return !collinear(a, b, c);
    return !(a == b || b == c || a == c) && !(radius_ratio(a, b, c) == 0.0 && collinear(a, b, c));
  };
  SelfIntersectionReport out;
  std::vector<int> moved;
  for (int f = 0; f < nf; ++f)
    if (changed[static_cast<std::size_t>(f)] && tested(f)) moved.push_back(f);
  // The contact distance of a whole test: relative to the box of the faces tested. Duplicates
  // have the vertices of their original, so only faces failing the rest of the rule can make it
  // smaller than the box of the plain faces; the faces at that box's sides decide whether they do.
  double contact = params.near_contact_mm;
  if (params.near_contact_rel > 0) {
    std::vector<std::uint8_t> on_plain(static_cast<std::size_t>(nv), 0);
    for (int f = 0; f < nf; ++f)
      if (is_plain[static_cast<std::size_t>(f)])
        for (int v : mesh.triangles[static_cast<std::size_t>(f)]) on_plain[static_cast<std::size_t>(v)] = 1;
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    for (int v = 0; v < nv; ++v)
      if (on_plain[static_cast<std::size_t>(v)]) {
        lo = lo.cwiseMin(P[v]);
        hi = hi.cwiseMax(P[v]);
      }
    std::vector<std::uint8_t> at_side(static_cast<std::size_t>(nv), 0);
    for (int v = 0; v < nv; ++v)
      for (int i = 0; i < 3; ++i)
        at_side[static_cast<std::size_t>(v)] |= on_plain[static_cast<std::size_t>(v)] && (P[v][i] == lo[i] || P[v][i] == hi[i]);
    bool exact = true;
    for (int f = 0; f < nf && exact; ++f) {
      if (!is_plain[static_cast<std::size_t>(f)]) continue;
      const auto& t = mesh.triangles[static_cast<std::size_t>(f)];
      if ((at_side[static_cast<std::size_t>(t[0])] | at_side[static_cast<std::size_t>(t[1])] | at_side[static_cast<std::size_t>(t[2])]) &&
          !tested(f))
        exact = false;
    }
    if (exact) {
      const double diagonal = lo.x() <= hi.x() ? (hi - lo).norm() : 0.0;
      contact = std::max(params.near_contact_mm, params.near_contact_rel * diagonal);
    } else {
      std::vector<std::uint8_t> use(static_cast<std::size_t>(nf), 0);
      for (int f = 0; f < nf; ++f) use[static_cast<std::size_t>(f)] = is_plain[static_cast<std::size_t>(f)] && tested(f);
      contact = contact_distance_mm(mesh, use, params);
    }
  }
  out.near_contact_distance_mm = contact;
  if (moved.empty()) return out;
  const double margin = 0.5 * contact;
  std::vector<std::uint8_t> moved_flag(static_cast<std::size_t>(nf), 0);
  for (int f : moved) moved_flag[static_cast<std::size_t>(f)] = 1;
  const AabbTree around(mesh, moved_flag, margin);
  // Candidates: the moved faces and the faces whose box, grown by a relative 1e-6 beyond the
  // test's (which rounds outward to float by one unit, at most 1.2e-7 relative), overlaps a moved face's.
  // A face whose vertices all lie beyond one side of the moved faces' box, by twice the margin
  // and more than any rounding, cannot be one (one byte per vertex, instead of its coordinates).
  Eigen::Vector3d ulo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), uhi = -ulo;
  for (int f : moved)
    for (int v : mesh.triangles[static_cast<std::size_t>(f)]) {
      ulo = ulo.cwiseMin(P[v]);
      uhi = uhi.cwiseMax(P[v]);
    }
  double max_abs = 0.0;
  for (int v = 0; v < nv; ++v)
    if (finite[static_cast<std::size_t>(v)]) max_abs = std::max(max_abs, P[v].cwiseAbs().maxCoeff());
  const double reach = 2.0 * margin + 4e-6 * (max_abs + margin) + 1e-29;
  std::vector<std::uint8_t> side(static_cast<std::size_t>(nv), 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, nv, 16384), [&](const tbb::blocked_range<int>& r) {
    for (int v = r.begin(); v < r.end(); ++v) {
      std::uint8_t code = 0;
      for (int i = 0; i < 3; ++i) {
        if (P[v][i] > uhi[i] + reach) code |= static_cast<std::uint8_t>(1u << (2 * i));
        if (P[v][i] < ulo[i] - reach) code |= static_cast<std::uint8_t>(2u << (2 * i));
      }
      side[static_cast<std::size_t>(v)] = code;
    }
  });
  // Where the moved faces are spread over the mesh (the optimiser's untangling) their box is the
  // mesh's and the side codes skip nothing; a coarse grid over that box then skips the faces in
  // cells that no moved face comes near before their tree query. A cell is marked when a moved
  // face's box grown by 2 × reach meets it: a face whose box comes within reach of a moved face's
  // meets a marked cell (cell() is monotone; 2 × reach covers the rounding of the growth).
  constexpr int kCells = 64;
  const Eigen::Vector3d glo = ulo.array() - 2.0 * reach;
  Eigen::Vector3d cell_mm;
  for (int i = 0; i < 3; ++i) {
    double largest = 0.0;  // the largest grown moved face, so that each marks at most 3 cells an axis
    for (int f : moved) {
      const auto& t = mesh.triangles[static_cast<std::size_t>(f)];
      largest = std::max(largest, std::max({P[t[0]][i], P[t[1]][i], P[t[2]][i]}) -
                                      std::min({P[t[0]][i], P[t[1]][i], P[t[2]][i]}) + 4.0 * reach);
    }
    cell_mm[i] = std::max((uhi[i] + 2.0 * reach - glo[i]) / kCells, 0.5 * largest);
    if (!(cell_mm[i] > 0.0)) cell_mm[i] = 1.0;
  }
  const auto cell = [&](double x, int i) {
    return static_cast<int>(std::clamp(std::floor((x - glo[i]) / cell_mm[i]), 0.0, static_cast<double>(kCells - 1)));
  };
  std::vector<std::uint8_t> marked(static_cast<std::size_t>(kCells) * kCells * kCells, 0);
  for (int f : moved) {
    const auto& t = mesh.triangles[static_cast<std::size_t>(f)];
    int c0[3], c1[3];
    for (int i = 0; i < 3; ++i) {
      c0[i] = cell(std::min({P[t[0]][i], P[t[1]][i], P[t[2]][i]}) - 2.0 * reach, i);
      c1[i] = cell(std::max({P[t[0]][i], P[t[1]][i], P[t[2]][i]}) + 2.0 * reach, i);
    }
    for (int x = c0[0]; x <= c1[0]; ++x)
      for (int y = c0[1]; y <= c1[1]; ++y)
        for (int z = c0[2]; z <= c1[2]; ++z) marked[(static_cast<std::size_t>(x) * kCells + y) * kCells + z] = 1;
  }
  // Does the box [lo, hi] meet a marked cell? (A box over many cells is not looked at: true.)
  const auto near_moved = [&](const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
    int c0[3], c1[3];
    for (int i = 0; i < 3; ++i) {
      c0[i] = cell(lo[i], i);
      c1[i] = cell(hi[i], i);
    }
    if ((c1[0] - c0[0] + 1) * (c1[1] - c0[1] + 1) * (c1[2] - c0[2] + 1) > 64) return true;
    for (int x = c0[0]; x <= c1[0]; ++x)
      for (int y = c0[1]; y <= c1[1]; ++y)
        for (int z = c0[2]; z <= c1[2]; ++z)
          if (marked[(static_cast<std::size_t>(x) * kCells + y) * kCells + z]) return true;
    return false;
  };
  std::vector<std::uint8_t> use(static_cast<std::size_t>(nf), 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, nf, 8192), [&](const tbb::blocked_range<int>& r) {
    for (int f = r.begin(); f < r.end(); ++f) {
      if (moved_flag[static_cast<std::size_t>(f)]) {
        use[static_cast<std::size_t>(f)] = 1;
        continue;
      }
      if (!plain(f)) continue;
      const auto& t = mesh.triangles[static_cast<std::size_t>(f)];
      if (side[static_cast<std::size_t>(t[0])] & side[static_cast<std::size_t>(t[1])] & side[static_cast<std::size_t>(t[2])])
        continue;
      const Eigen::Vector3d lo = P[t[0]].cwiseMin(P[t[1]]).cwiseMin(P[t[2]]);
      const Eigen::Vector3d hi = P[t[0]].cwiseMax(P[t[1]]).cwiseMax(P[t[2]]);
      if (!near_moved(lo, hi)) continue;
      Box b;
      for (int i = 0; i < 3; ++i) {
        const double slack = 1e-6 * (std::max(std::fabs(lo[i]), std::fabs(hi[i])) + margin) + 1e-30;
        b.lo[i] = static_cast<float>(lo[i] - margin - slack);
        b.hi[i] = static_cast<float>(hi[i] + margin + slack);
      }
      bool near = false;
      around.query(b, [&](int) { near = true; });
      use[static_cast<std::size_t>(f)] = near && tested(f);
    }
  });
  // Duplicates (same vertex set as an earlier face; for the check's rule any earlier valid face,
  // which has the same vertices and so is tested too) among the candidates.
  std::vector<std::pair<std::array<int, 3>, int>> keys;
  for (int f = 0; f < nf; ++f)
    if (use[static_cast<std::size_t>(f)]) {
      auto s = mesh.triangles[static_cast<std::size_t>(f)];
      std::sort(s.begin(), s.end());
      keys.push_back({s, f});
    }
  std::sort(keys.begin(), keys.end());
  for (std::size_t k = 1; k < keys.size(); ++k)
    if (keys[k].first == keys[k - 1].first) use[static_cast<std::size_t>(keys[k].second)] = 0;
  // Shared vertices by position among the candidates' vertices (canonical_vertices() on them).
  std::vector<int> canonical(static_cast<std::size_t>(nv));
  std::iota(canonical.begin(), canonical.end(), 0);
  std::vector<int> order;
  for (const auto& k : keys)
    for (int v : k.first) order.push_back(v);
  std::sort(order.begin(), order.end());
  order.erase(std::unique(order.begin(), order.end()), order.end());
  std::sort(order.begin(), order.end(), [&P](int a, int b) {
    if (P[a].x() != P[b].x()) return P[a].x() < P[b].x();
    if (P[a].y() != P[b].y()) return P[a].y() < P[b].y();
    if (P[a].z() != P[b].z()) return P[a].z() < P[b].z();
    return a < b;
  });
  for (std::size_t k = 1; k < order.size(); ++k)
    if (P[order[k]] == P[order[k - 1]]) canonical[static_cast<std::size_t>(order[k])] = canonical[static_cast<std::size_t>(order[k - 1])];
  SelfIntersectionParams sip = params;
  sip.near_contact_mm = contact;
  sip.near_contact_rel = 0;
  const SelfIntersectionReport all = find_self_intersections(mesh, use, canonical, sip);
  const auto keep = [&](const Finding& from, Finding& to) {
    for (const auto& loc : from.examples)
      if (changed[static_cast<std::size_t>(loc.faces[0])] || changed[static_cast<std::size_t>(loc.faces[1])])
        to.add(loc, params.max_examples);
  };
  keep(all.intersecting_pairs, out.intersecting_pairs);
  keep(all.near_folds, out.near_folds);
  keep(all.near_contacts, out.near_contacts);
  std::vector<int> involved;
  for (const auto& loc : out.intersecting_pairs.examples) involved.insert(involved.end(), loc.faces.begin(), loc.faces.end());
  std::sort(involved.begin(), involved.end());
  out.faces_involved = static_cast<std::size_t>(std::unique(involved.begin(), involved.end()) - involved.begin());
  out.candidate_pairs = all.candidate_pairs;
  out.faces_tested = all.faces_tested;
  return out;
}

}  // namespace detail

std::vector<std::array<int, 2>> intersecting_pairs_near_local(const TriangleMesh& mesh,
                                                              const std::vector<std::uint8_t>& changed,
                                                              const SelfIntersectionParams& params) {
  SelfIntersectionParams all = params;
  all.max_examples = std::numeric_limits<std::size_t>::max() / 2;
  const SelfIntersectionReport rep = detail::self_intersections_of_changed(mesh, changed, all, detail::FaceRule::kTestable);
  std::vector<std::array<int, 2>> out;
  for (const Finding* finding : {&rep.intersecting_pairs, &rep.near_folds, &rep.near_contacts})
    for (const auto& loc : finding->examples) out.push_back({loc.faces[0], loc.faces[1]});
  std::sort(out.begin(), out.end());
  return out;
}

nlohmann::json to_json(const SelfIntersectionReport& r) {
  return {{"intersecting_pairs", to_json(r.intersecting_pairs)},
          {"near_folds", to_json(r.near_folds)},
          {"near_contacts", to_json(r.near_contacts)},
          {"near_contact_distance_mm", r.near_contact_distance_mm},
          {"faces_involved", r.faces_involved},
          {"candidate_pairs", r.candidate_pairs},
          {"faces_tested", r.faces_tested},
          {"seconds", r.seconds}};
}

}  // namespace ctmesh::check
