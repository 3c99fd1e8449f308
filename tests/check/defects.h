#pragma once
/// \file defects.h
/// The defect corpus of tests/check: each mesh carries exactly one kind of defect on an
/// otherwise clean closed shape (geometry in defects.cpp comments).

#include "core/mesh.h"

#include <set>
#include <string>
#include <vector>

namespace ctmesh::test {

struct DefectCase {
  std::string name;
  TriangleMesh mesh;
  /// The checks (names as in checks_fired()) that must fire, and no others.
  std::set<std::string> expected;
};

/// hole, flipped_patch, duplicate_face, bow_tie, fin, overlapping_shells, fold, t_junction,
/// tiny_shell, inward_shell, nan_vertex, empty, near_contact; plus clean shapes with
/// an empty expectation.
std::vector<DefectCase> defect_corpus();

/// The mesh of the corpus case `name` (a test failure and an empty mesh if there is none).
TriangleMesh defect_mesh(const std::string& name);

/// True when the case's expected checks fail the print gate (near contacts only fail fem).
bool fails_print_gate(const DefectCase& c);

/// True for the cases an STL file cannot carry (NaN coordinates, no faces at all).
bool not_representable_in_stl(const DefectCase& c);

/// Removes vertices no face references (renumbering the faces).
TriangleMesh compact(const TriangleMesh& mesh);

/// Writes an ASCII STL with 9 significant digits (test-side writer, independent of exporters/).
void write_ascii_stl(const std::string& path, const TriangleMesh& mesh);

}  // namespace ctmesh::test
