#include "exporters/inp.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <set>

#include "core/errors.h"
#include "exporters/detail_write.h"
#include "exporters/fe_common.h"

namespace ctmesh::exporters {
namespace {

// Abaqus face number (1..4) of the boundary face of tet t that lacks corner `missing`
// (0-based corner position): S1 = (1,2,3) lacks 4, S2 = (1,4,2) lacks 3, S3 = (2,4,3) lacks 1, S4 = (3,4,1) lacks 2.
int abaqus_face(int missing) {
  static constexpr std::array<int, 4> face_without = {3, 4, 2, 1};
  return face_without[static_cast<std::size_t>(missing)];
}

// Writes up to 16 integers per data line (Abaqus allows at most 16 entries per line).
void append_id_lines(std::string& out, const std::vector<long long>& ids) {
  for (std::size_t i = 0; i < ids.size(); ++i) {
    detail::append_number(out, ids[i]);
    out += (i + 1 == ids.size() || (i + 1) % 16 == 0) ? "\n" : ", ";
  }
}

// CalculiX reads a number field of at most 20 characters (longer ones stop it with
// "*ERROR reading *NODE"). The shortest round-trip text fits for ordinary coordinates; a
// longer one (17 digits with an exponent, e.g. 5.8776763783040253e-05) is shortened to the
// most significant digits that fit: under 1e-13 relative with a two-digit exponent
// (1e-11 with three).
constexpr std::size_t kMaxField = 20;

void append_field(std::string& out, double value) {
  char buf[40];
  auto res = std::to_chars(buf, buf + sizeof buf, value);
  for (int digits = 16; static_cast<std::size_t>(res.ptr - buf) > kMaxField && digits > 0; --digits)
    res = std::to_chars(buf, buf + sizeof buf, value, std::chars_format::scientific, digits);
  out.append(buf, res.ptr);
}

void append_material(std::string& out, const Material& m) {
  out += "*MATERIAL, NAME=" + m.name + "\n*ELASTIC\n";
  append_field(out, m.youngs_modulus_mpa);
  out += ", ";
  append_field(out, m.poisson_ratio);
  out += "\n";
}

}  // namespace

void write_inp(const TetMesh& mesh, const std::filesystem::path& path, const FeExportParams& params) {
  const std::string what = "write_inp " + path.string();
  detail::check_tet_mesh(mesh, what);
  const bool quadratic = !mesh.tet_mid_nodes.empty();
  std::string out;
  out.reserve(mesh.nodes.size() * 60 + mesh.tets.size() * (quadratic ? 80 : 40));
  out += "*HEADING\nctmesh tetrahedral mesh";
  if (!params.source_description.empty()) out += " of " + detail::one_line(params.source_description);
  out += "\n** units: mm, N, MPa; frame: " + detail::one_line(params.frame_description) + "\n";
  out += "** nodes " + std::to_string(mesh.nodes.size()) + ", elements " + std::to_string(mesh.tets.size()) +
         (quadratic ? " C3D10" : " C3D4") + "\n";

  out += "*NODE\n";
  for (std::size_t i = 0; i < mesh.nodes.size(); ++i) {
    detail::append_number(out, static_cast<long long>(i + 1));
    for (int c = 0; c < 3; ++c) {
      out += ", ";
      append_field(out, mesh.nodes[i][c]);
    }
    out += "\n";
  }

  out += std::string("*ELEMENT, TYPE=") + (quadratic ? "C3D10" : "C3D4") + ", ELSET=PART\n";
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    detail::append_number(out, static_cast<long long>(t + 1));
    for (int v : mesh.tets[t]) {
      out += ", ";
      detail::append_number(out, static_cast<long long>(v + 1));
    }
    if (quadratic)
      for (int v : mesh.tet_mid_nodes[t]) {
        out += ", ";
        detail::append_number(out, static_cast<long long>(v + 1));
      }
    out += "\n";
  }

  const int regions = detail::region_count(mesh);
  for (int r = 1; r <= regions; ++r) {
    std::vector<long long> ids;
    for (std::size_t t = 0; t < mesh.tets.size(); ++t)
      if (detail::region_of(mesh, t) == r) ids.push_back(static_cast<long long>(t + 1));
    if (ids.empty()) continue;
    out += "*ELSET, ELSET=REGION_" + std::to_string(r) + "\n";
    append_id_lines(out, ids);
  }

  // Surface nodes: corners of boundary faces, plus their mid-edge nodes for C3D10.
  std::set<int> surface_nodes;
  std::array<std::vector<long long>, 4> face_sets;  // elements per Abaqus face number S1..S4
  for (std::size_t f = 0; f < mesh.boundary_faces.size(); ++f) {
    const auto& face = mesh.boundary_faces[f];
    const auto t = static_cast<std::size_t>(mesh.boundary_face_tet[f]);
    const auto& tet = mesh.tets[t];
    int missing = -1;
    for (int c = 0; c < 4; ++c)
      if (std::find(face.begin(), face.end(), tet[static_cast<std::size_t>(c)]) == face.end()) missing = c;
    if (missing < 0) throw InvalidInput(what + ": boundary face " + std::to_string(f) + " is not a face of its tet");
    face_sets[static_cast<std::size_t>(abaqus_face(missing) - 1)].push_back(static_cast<long long>(t + 1));
    for (int c = 0; c < 4; ++c)
      if (c != missing) surface_nodes.insert(tet[static_cast<std::size_t>(c)]);
    if (quadratic) {
      // Edge order (ab, bc, ca, ad, bd, cd): an edge is on the face when it avoids the missing corner.
      static constexpr std::array<std::array<int, 2>, 6> edges = {{{0, 1}, {1, 2}, {2, 0}, {0, 3}, {1, 3}, {2, 3}}};
      for (std::size_t e = 0; e < 6; ++e)
        if (edges[e][0] != missing && edges[e][1] != missing) surface_nodes.insert(mesh.tet_mid_nodes[t][e]);
    }
  }
  if (!surface_nodes.empty()) {
    out += "*NSET, NSET=SURFACE_NODES\n";
    std::vector<long long> ids;
    for (int v : surface_nodes) ids.push_back(v + 1);
    append_id_lines(out, ids);
    for (std::size_t s = 0; s < 4; ++s) {
      if (face_sets[s].empty()) continue;
      std::sort(face_sets[s].begin(), face_sets[s].end());
      out += "*ELSET, ELSET=OUTER_S" + std::to_string(s + 1) + "\n";
      append_id_lines(out, face_sets[s]);
    }
    out += "*SURFACE, NAME=OUTER, TYPE=ELEMENT\n";
    for (std::size_t s = 0; s < 4; ++s)
      if (!face_sets[s].empty()) out += "OUTER_S" + std::to_string(s + 1) + ", S" + std::to_string(s + 1) + "\n";
  }

  if (params.write_material) {
    if (params.bins.empty()) {
      append_material(out, params.material);
      out += "*SOLID SECTION, ELSET=PART, MATERIAL=" + params.material.name + "\n";
    } else {
      std::vector<int> seen(mesh.tets.size(), 0);
      for (std::size_t b = 0; b < params.bins.size(); ++b) {
        const auto& bin = params.bins[b];
        if (bin.tets.empty()) continue;
        std::vector<long long> ids;
        for (int t : bin.tets) {
          if (t < 0 || static_cast<std::size_t>(t) >= mesh.tets.size())
            throw InvalidInput(what + ": material bin " + std::to_string(b) + " names a tet out of range");
          ++seen[static_cast<std::size_t>(t)];
          ids.push_back(t + 1);
        }
        std::sort(ids.begin(), ids.end());
        const std::string set = "MAT_" + std::to_string(b + 1);
        out += "*ELSET, ELSET=" + set + "\n";
        append_id_lines(out, ids);
        append_material(out, bin.material);
        out += "*SOLID SECTION, ELSET=" + set + ", MATERIAL=" + bin.material.name + "\n";
      }
      for (std::size_t t = 0; t < seen.size(); ++t)
        if (seen[t] != 1)
          throw InvalidInput(what + ": tet " + std::to_string(t) + " is in " + std::to_string(seen[t]) +
                             " material bins (must be exactly one)");
    }
  }
  detail::write_bytes_atomically(path, out);
}

}  // namespace ctmesh::exporters
