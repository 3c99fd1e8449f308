#pragma once
/// \file read_mesh.h
/// Mesh readers: STL (binary and ASCII), PLY (ASCII, binary little and big endian),
/// Wavefront OBJ and OFF, chosen by the file's extension and checked against its content.

#include <filesystem>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace ctmesh::meshio {

/// Reads a triangle mesh (coordinates as stored, assumed mm).
///
/// * `.stl`: binary or ASCII, told apart by content: a file is binary when its size is
///   84 + 50 × (the uint32 count at byte 80) and it does not read as ASCII STL (many binary
///   files also begin with "solid"). Vertices are welded by exact equality of their
///   float32 coordinates (−0 and +0 are the same); facet normals are ignored.
/// * `.ply`: `format ascii | binary_little_endian | binary_big_endian 1.0`, any
///   property order and scalar types (char..double, int8..float64), extra elements and
///   properties skipped; faces from `vertex_indices` (or `vertex_index`), polygons
///   fan-triangulated.
/// * `.obj`: `v` (extra w/colour values ignored), `f` with `v`, `v/vt`, `v//vn`, `v/vt/vn`
///   references, negative (relative) indices, polygons fan-triangulated; vt/vn references are
///   range-checked; other statements (g, o, s, usemtl, l, ...) are ignored.
/// * `.off`: `OFF` (also COFF/NOFF/CNOFF, extra colour values ignored), `#` comments, counts
///   on the header line or the next one, polygons fan-triangulated. Binary OFF is refused.
///
/// Triangles keep the file's winding. Degenerate triangles and unreferenced vertices are
/// kept (check/repair deals with them).
/// \throws InvalidInput naming the file and the reason for every problem: missing or
///   unreadable file, empty file, unknown extension, truncated data, counts that do not
///   match, index out of range, non-finite coordinate, face with fewer than 3 vertices, no
///   triangles at all, or sizes beyond the memory budget (core/memory.h).
TriangleMesh read_mesh(const std::filesystem::path& path);

/// The extensions read_mesh() accepts, lower case with the dot.
std::vector<std::string> readable_mesh_extensions();

}  // namespace ctmesh::meshio
