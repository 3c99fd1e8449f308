#include "exporters/detail_write.h"

#include <algorithm>
#include <cmath>
#include <fstream>

#include "core/atomic_file.h"
#include "core/errors.h"

namespace ctmesh::exporters::detail {

void check_mesh(const TriangleMesh& mesh, const std::string& what) {
  const long long nv = static_cast<long long>(mesh.vertices.size());
  if (nv > 0x7fffffffLL) throw InvalidInput(what + ": too many vertices (" + std::to_string(nv) + ")");
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v)
    if (!mesh.vertices[v].allFinite())
      throw InvalidInput(what + ": vertex " + std::to_string(v) + " has a non-finite coordinate");
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (int c = 0; c < 3; ++c)
      if (mesh.triangles[f][c] < 0 || mesh.triangles[f][c] >= nv)
        throw InvalidInput(what + ": triangle " + std::to_string(f) + " has vertex index " +
                           std::to_string(mesh.triangles[f][c]) + " out of range [0, " + std::to_string(nv) + ")");
}

void write_bytes_atomically(const std::filesystem::path& path, const std::string& bytes) {
  write_file_atomically(path, [&](const std::filesystem::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw IoError(path.string() + ": cannot open for writing");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) throw IoError(path.string() + ": write failed (disk full?)");
    out.close();
    if (!out) throw IoError(path.string() + ": write failed on close");
  });
}

double linear_to_srgb(double l) {
  l = std::min(1.0, std::max(0.0, l));
  return l <= 0.0031308 ? 12.92 * l : 1.055 * std::pow(l, 1.0 / 2.4) - 0.055;
}

std::vector<std::array<std::uint8_t, 3>> srgb8_colors(const std::vector<std::array<float, 3>>& linear) {
  std::vector<std::array<std::uint8_t, 3>> out(linear.size());
  for (std::size_t i = 0; i < linear.size(); ++i)
    for (int c = 0; c < 3; ++c)
      out[i][c] = static_cast<std::uint8_t>(std::lround(255.0 * linear_to_srgb(linear[i][c])));
  return out;
}

std::string one_line(const std::string& text) {
  std::string s = text;
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = ' ';
  return s;
}

void append_ascii_vertices_and_faces(std::string& out, const TriangleMesh& mesh,
                                     const std::vector<std::array<std::uint8_t, 3>>& rgb) {
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    const auto& p = mesh.vertices[v];
    for (int d = 0; d < 3; ++d) {
      if (d) out += ' ';
      append_number(out, p[d]);
    }
    if (!rgb.empty())
      for (int c = 0; c < 3; ++c) {
        out += ' ';
        append_number(out, static_cast<long long>(rgb[v][c]));
      }
    out += '\n';
  }
  for (const auto& t : mesh.triangles) {
    out += '3';
    for (int c = 0; c < 3; ++c) {
      out += ' ';
      append_number(out, static_cast<long long>(t[c]));
    }
    out += '\n';
  }
}

}  // namespace ctmesh::exporters::detail
