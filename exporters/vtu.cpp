#include "exporters/vtu.h"

#include "exporters/detail_write.h"
#include "exporters/fe_common.h"

namespace ctmesh::exporters {

void write_vtu(const TetMesh& mesh, const std::filesystem::path& path, const FeExportParams& params) {
  detail::check_tet_mesh(mesh, "write_vtu " + path.string());
  const bool quadratic = !mesh.tet_mid_nodes.empty();
  const int per_cell = quadratic ? 10 : 4;
  std::string out;
  out.reserve(mesh.nodes.size() * 60 + mesh.tets.size() * (quadratic ? 70 : 35));
  out += "<?xml version=\"1.0\"?>\n<!-- ctmesh tetrahedral mesh";
  if (!params.source_description.empty()) out += " of " + detail::one_line(params.source_description);
  out += "; units mm; frame: " + detail::one_line(params.frame_description) + " -->\n";
  out += "<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n<UnstructuredGrid>\n";
  out += "<Piece NumberOfPoints=\"" + std::to_string(mesh.nodes.size()) + "\" NumberOfCells=\"" +
         std::to_string(mesh.tets.size()) + "\">\n";
  out += "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const auto& p : mesh.nodes) {
    for (int c = 0; c < 3; ++c) {
      detail::append_number(out, p[c]);
      out += c < 2 ? " " : "\n";
    }
  }
  out += "</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n";
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    for (int v : mesh.tets[t]) {
      detail::append_number(out, static_cast<long long>(v));
      out += " ";
    }
    // VTK_QUADRATIC_TETRA edge order (01, 12, 02, 03, 13, 23) equals ours (ab, bc, ca, ad, bd, cd).
    if (quadratic)
      for (int v : mesh.tet_mid_nodes[t]) {
        detail::append_number(out, static_cast<long long>(v));
        out += " ";
      }
    out.back() = '\n';
  }
  out += "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    detail::append_number(out, static_cast<long long>((t + 1) * static_cast<std::size_t>(per_cell)));
    out += "\n";
  }
  out += "</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n";
  const std::string type = quadratic ? "24\n" : "10\n";  // VTK_QUADRATIC_TETRA, VTK_TETRA
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) out += type;
  out += "</DataArray>\n</Cells>\n<CellData Scalars=\"region\">\n<DataArray type=\"Int32\" Name=\"region\" format=\"ascii\">\n";
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    detail::append_number(out, static_cast<long long>(detail::region_of(mesh, t)));
    out += "\n";
  }
  out += "</DataArray>\n</CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
  detail::write_bytes_atomically(path, out);
}

}  // namespace ctmesh::exporters
