// The repair's local checks against the whole checks they stand for: LocalCheck (local_check.h)
// against check_mesh() without intersections, through random sequences of the edits the fixers
// make (vertex moves, faces changed in place, removed, appended, repeated indices), and
// check::intersecting_pairs_near_local() against intersecting_pairs_near() after random moves
// on a mesh with folds and near contacts.
#include "check/check_mesh.h"
#include "check/self_intersections.h"
#include "defects.h"
#include "repair/local_check.h"
#include "support/shapes.h"

#include <gtest/gtest.h>

#include <random>
#include <string>

using namespace ctmesh;

namespace {

// Every field that LocalCheck fills, compared with check_mesh()'s (counts, examples in order).
void expect_same_finding(const check::Finding& a, const check::Finding& b, const std::string& what) {
  ASSERT_EQ(a.count, b.count) << what;
  ASSERT_EQ(a.examples.size(), b.examples.size()) << what;
  for (std::size_t i = 0; i < a.examples.size(); ++i) {
    EXPECT_EQ(a.examples[i].faces, b.examples[i].faces) << what << " #" << i;
    EXPECT_EQ(a.examples[i].vertices, b.examples[i].vertices) << what << " #" << i;
    EXPECT_EQ(a.examples[i].position_mm, b.examples[i].position_mm) << what << " #" << i;
  }
}

void expect_same(const check::CheckReport& local, const check::CheckReport& full, const std::string& step) {
  const auto &a = local.topology, &b = full.topology;
  EXPECT_EQ(a.face_count, b.face_count) << step;
  EXPECT_EQ(a.vertex_count, b.vertex_count) << step;
  expect_same_finding(a.repeated_index_faces, b.repeated_index_faces, step + ": repeated_index_faces");
  expect_same_finding(a.boundary_edges, b.boundary_edges, step + ": boundary_edges");
  expect_same_finding(a.non_manifold_edges, b.non_manifold_edges, step + ": non_manifold_edges");
  expect_same_finding(a.inconsistent_edges, b.inconsistent_edges, step + ": inconsistent_edges");
  expect_same_finding(a.non_manifold_vertices, b.non_manifold_vertices, step + ": non_manifold_vertices");
  expect_same_finding(a.t_junctions, b.t_junctions, step + ": t_junctions");
  expect_same_finding(local.degenerate_faces, full.degenerate_faces, step + ": degenerate_faces");
  ASSERT_EQ(a.holes.size(), b.holes.size()) << step;
  for (std::size_t h = 0; h < a.holes.size(); ++h) {
    EXPECT_EQ(a.holes[h].vertices, b.holes[h].vertices) << step << " hole " << h;
    EXPECT_EQ(a.holes[h].perimeter_mm, b.holes[h].perimeter_mm) << step << " hole " << h;
    EXPECT_EQ(a.holes[h].first_vertex, b.holes[h].first_vertex) << step << " hole " << h;
  }
  EXPECT_EQ(b.out_of_range_faces.count + b.duplicate_faces.count + full.non_finite_vertices.count, 0u) << step;
}

check::CheckParams quick_params() {
  check::CheckParams p;
  p.self_intersections = false;
  p.max_examples = std::numeric_limits<std::size_t>::max();
  p.degenerate_radius_ratio = 0.1;  // the pipeline's repair: many faces come and go
  p.degenerate_min_angle_deg = 5.0;
  return p;
}

// One random edit of the kinds the fixers make; removals go through lc.faces_removed().
template <class Tracker>
void random_edit(TriangleMesh& m, Tracker& lc, std::mt19937& rng) {
  std::uniform_int_distribution<int> kind(0, 6);
  auto face = [&] { return std::uniform_int_distribution<int>(0, static_cast<int>(m.triangles.size()) - 1)(rng); };
  auto vertex = [&] { return std::uniform_int_distribution<int>(0, static_cast<int>(m.vertices.size()) - 1)(rng); };
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  switch (kind(rng)) {
    case 0:  // move a few vertices (some far enough to make bad shapes)
      for (int k = 0; k < 3; ++k) m.vertices[vertex()] += Eigen::Vector3d(u(rng), u(rng), u(rng));
      break;
    case 1: {  // remove a few faces
      std::vector<std::uint8_t> dead(m.triangles.size(), 0);
      const int f = face();
      for (int k = 0; k < 4; ++k) dead[(f + k) % m.triangles.size()] = 1;
      lc.faces_removed(dead);
      std::size_t out = 0;
      for (std::size_t g = 0; g < m.triangles.size(); ++g)
        if (!dead[g]) m.triangles[out++] = m.triangles[g];
      m.triangles.resize(out);
      break;
    }
    case 2:  // flip a face in place (inconsistent edges)
      std::swap(m.triangles[face()][1], m.triangles[face()][2]);
      break;
    case 3: {  // split a face at a new vertex: one changed in place, two appended
      const int f = face();
      const auto t = m.triangles[f];
      const int v = static_cast<int>(m.vertices.size());
      m.vertices.push_back((m.vertices[t[0]] + m.vertices[t[1]] + m.vertices[t[2]]) / 3.0);
      m.triangles[f] = {t[0], t[1], v};
      m.triangles.push_back({t[1], t[2], v});
      m.triangles.push_back({t[2], t[0], v});
      break;
    }
    case 4: {  // a repeated index (an undone split), removed a few edits later by case 1
      const int f = face();
      m.triangles[f][1] = m.triangles[f][0];
      break;
    }
    case 5: {  // a fin: a face on an existing edge to a far vertex
      const auto t = m.triangles[face()];
      m.triangles.push_back({t[1], t[0], vertex()});
      auto& last = m.triangles.back();
      if (last[2] == last[0] || last[2] == last[1]) m.triangles.pop_back();
      break;
    }
    default: {  // collapse an edge of a face (map one vertex onto another in every face)
      const auto t = m.triangles[face()];
      for (auto& s : m.triangles)
        for (int& x : s)
          if (x == t[1]) x = t[0];
      break;
    }
  }
}

}  // namespace

TEST(LocalCheck, MatchesTheWholeCheckThroughRandomEdits) {
  const check::CheckParams params = quick_params();
  int compared = 0, retested_less = 0;
  for (unsigned seed = 1; seed <= 6; ++seed) {
    TriangleMesh m = seed % 2 ? test::torus(20.0, 6.0, 24, 12) : test::icosphere(15.0, 6);
    repair::detail::LocalCheck lc(params);
    std::mt19937 rng(seed);
    for (int step = 0; step < 60; ++step) {
      const std::string where = "seed " + std::to_string(seed) + " step " + std::to_string(step);
      const std::optional<check::CheckReport> local = lc.update(m);
      const check::CheckReport full = check::check_mesh(m, params);
      if (full.topology.duplicate_faces.count > 0) {
        EXPECT_FALSE(local.has_value()) << where;  // not followed: the caller runs the whole check
      } else {
        ASSERT_TRUE(local.has_value()) << where;
        expect_same(*local, full, where);
        ++compared;
        retested_less += step > 0 && lc.last_faces_retested() < m.triangles.size() / 2;
      }
      if (::testing::Test::HasFailure()) return;
      random_edit(m, lc, rng);
    }
  }
  EXPECT_GT(compared, 300);
  EXPECT_GT(retested_less, 200);  // most updates were local
}

TEST(LocalCheck, MatchesTheWholeCheckOnTheDefectCorpus) {
  const check::CheckParams params = quick_params();
  for (const auto& c : test::defect_corpus()) {
    repair::detail::LocalCheck lc(params);
    const std::optional<check::CheckReport> local = lc.update(c.mesh);
    const check::CheckReport full = check::check_mesh(c.mesh, params);
    const bool followed = full.topology.out_of_range_faces.count + full.topology.duplicate_faces.count +
                              full.non_finite_vertices.count == 0;
    ASSERT_EQ(local.has_value(), followed) << c.name;
    if (followed) expect_same(*local, full, c.name);
  }
}

TEST(LocalIntersections, MatchesTheWholeTestThroughRandomEdits) {
  check::CheckParams params;
  params.max_examples = std::numeric_limits<std::size_t>::max();
  params.near_contact_rel = 1e-3;
  int compared = 0, with_pairs = 0;
  for (unsigned seed = 1; seed <= 4; ++seed) {
    // A torus through a sphere: intersecting pairs and near contacts along the crossing.
    TriangleMesh m = test::concat(test::torus(20.0, 6.0, 32, 16), test::icosphere(8.0, 5, Eigen::Vector3d(20.0, 0.0, 0.0)));
    repair::detail::LocalIntersections li(params);
    li.store(m, check::check_mesh(m, params).self_intersections);
    std::mt19937 rng(seed);
    for (int step = 0; step < 40; ++step) {
      random_edit(m, li, rng);
      const std::string where = "seed " + std::to_string(seed) + " step " + std::to_string(step);
      const check::CheckReport full = check::check_mesh(m, params);
      const std::optional<check::SelfIntersectionReport> local = li.update(m);
      if (!local) {
        li.store(m, full.self_intersections);
        continue;
      }
      const auto& s = full.self_intersections;
      expect_same_finding(local->intersecting_pairs, s.intersecting_pairs, where + ": intersecting_pairs");
      expect_same_finding(local->near_folds, s.near_folds, where + ": near_folds");
      expect_same_finding(local->near_contacts, s.near_contacts, where + ": near_contacts");
      EXPECT_EQ(local->faces_involved, s.faces_involved) << where;
      EXPECT_EQ(local->near_contact_distance_mm, s.near_contact_distance_mm) << where;
      if (::testing::Test::HasFailure()) return;
      ++compared;
      with_pairs += s.intersecting_pairs.count > 0 && s.near_contacts.count > 0;
    }
  }
  EXPECT_GT(compared, 100);
  EXPECT_GT(with_pairs, 100);
}

TEST(IntersectingPairsNearLocal, SamePairsAsTheWholeQuery) {
  // Two interleaved tori (contacts where they are pushed together) and a sphere with folds.
  check::SelfIntersectionParams sp;
  sp.near_fold_deg = 0.1;
  sp.near_contact_rel = 1e-3;
  int nonempty = 0;
  for (unsigned seed = 1; seed <= 8; ++seed) {
    TriangleMesh m = test::concat(test::torus(20.0, 6.0, 32, 16), test::icosphere(8.0, 5, Eigen::Vector3d(20.0, 0.0, 0.0)));
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-3.0, 3.0);
    std::uniform_int_distribution<int> vertex(0, static_cast<int>(m.vertices.size()) - 1);
    std::vector<std::uint8_t> changed(m.triangles.size(), 0);
    for (int k = 0; k < 12; ++k) {
      const int v = vertex(rng);
      m.vertices[v] += Eigen::Vector3d(u(rng), u(rng), u(rng));
      for (std::size_t f = 0; f < m.triangles.size(); ++f)
        for (int x : m.triangles[f]) changed[f] = changed[f] || x == v;
    }
    if (seed % 3 == 0) m.triangles.push_back(m.triangles[7]);  // a duplicate face, changed
    if (seed % 3 == 0) changed.push_back(1);
    const auto whole = check::intersecting_pairs_near(m, changed, sp);
    const auto local = check::intersecting_pairs_near_local(m, changed, sp);
    EXPECT_EQ(local, whole) << "seed " << seed;
    nonempty += !whole.empty();
  }
  EXPECT_GT(nonempty, 4);  // the moves did make intersections to find
}
