#pragma once
// Internal helpers of the mesh writers (not installed, not part of the public API).

#include <charconv>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <system_error>
#include <array>
#include <vector>

#include "core/mesh.h"

namespace ctmesh::exporters::detail {

/// Throws InvalidInput naming `what` when an index is out of range or a coordinate is not finite,
/// so that no writer ever emits a file its own reader would refuse.
void check_mesh(const TriangleMesh& mesh, const std::string& what);

/// Writes `bytes` to `path` atomically (temp file + rename); throws IoError naming `path`.
void write_bytes_atomically(const std::filesystem::path& path, const std::string& bytes);

/// `text` with control characters (line breaks) replaced by spaces.
std::string one_line(const std::string& text);

/// Shortest decimal text that reads back to exactly `value` (locale independent).
inline void append_number(std::string& out, double value) {
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, value);
  out.append(buf, res.ptr);
}
inline void append_number(std::string& out, float value) {
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, value);
  out.append(buf, res.ptr);
}
inline void append_number(std::string& out, long long value) {
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, value);
  out.append(buf, res.ptr);
}

/// Appends one "x y z" line per vertex (followed by " r g b" when `rgb` is not empty), then one
/// "3 a b c" line per triangle (0-based): the shared body of ASCII PLY and OFF.
void append_ascii_vertices_and_faces(std::string& out, const TriangleMesh& mesh,
                                     const std::vector<std::array<std::uint8_t, 3>>& rgb = {});

/// Linear-light colour component in [0, 1] to its sRGB encoding in [0, 1] (IEC 61966-2-1): PLY
/// and OBJ vertex colours are displayed as stored, i.e. as sRGB, while ExportParams holds linear RGB.
double linear_to_srgb(double linear);

/// ExportParams::vertex_colors as 8-bit sRGB (PLY red/green/blue).
std::vector<std::array<std::uint8_t, 3>> srgb8_colors(const std::vector<std::array<float, 3>>& linear);

/// Appends the little-endian bytes of a trivially copyable value (the build hosts are little endian;
/// export.cpp static_asserts it).
template <class T>
inline void append_le(std::string& out, T value) {
  char b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  out.append(b, sizeof(T));
}

}  // namespace ctmesh::exporters::detail
