#pragma once
/// \file findings.h
/// How every check of ctmesh::check reports what it found: a count plus up to N located
/// examples (face and vertex indices and a position in mm).

#include <nlohmann/json_fwd.hpp>

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <vector>

namespace ctmesh::check {

/// Where one instance of a defect is. Unused index slots are -1.
struct Location {
  std::array<int, 2> faces{{-1, -1}};     ///< the face(s) involved (e.g. the two faces of a pair)
  std::array<int, 2> vertices{{-1, -1}};  ///< the vertex / vertices involved (e.g. the edge ends)
  Eigen::Vector3d position_mm = Eigen::Vector3d::Zero();  ///< a representative point, mm
};

/// Result of one check: how many instances, and the first few of them.
struct Finding {
  std::size_t count = 0;            ///< number of instances found
  std::vector<Location> examples;   ///< the first ≤ max_examples instances, in index order

  /// Counts one instance and keeps it as an example while fewer than `max_examples` are kept.
  void add(const Location& where, std::size_t max_examples) {
    ++count;
    if (examples.size() < max_examples) examples.push_back(where);
  }
  /// Appends `other` (counts add, examples fill up to `max_examples`).
  void merge(const Finding& other, std::size_t max_examples) {
    count += other.count;
    for (const auto& e : other.examples)
      if (examples.size() < max_examples) examples.push_back(e);
  }
  bool any() const { return count > 0; }
};

nlohmann::json to_json(const Location& location);
nlohmann::json to_json(const Finding& finding);

}  // namespace ctmesh::check
