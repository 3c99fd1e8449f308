// FE writers (INP, VTU, MSH) read back by independent consumers: CalculiX ccx solves
// the INP deck, meshio (python3-meshio) and gmsh read VTU / MSH, and a small INP
// parser here checks nodes, elements, sets and surfaces.

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "core/errors.h"
#include "exporters/inp.h"
#include "exporters/msh.h"
#include "exporters/vtu.h"
#include "support/shapes.h"
#include "support/test_paths.h"
#include "tetmesh/second_order.h"
#include "tetmesh/tetrahedralize.h"

namespace ctmesh {
namespace {

using test::box;

// A 10 x 10 x 50 mm bar along z, meshed with tets of at most 8 mm^3.
TetMesh bar_mesh() {
  tetmesh::TetParams p;
  p.preserve_surface = false;
  p.max_volume_mm3 = 8.0;
  return tetmesh::tetrahedralize(box({0, 0, 0}, {10, 10, 50}), p).mesh;
}

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Minimal INP reader: keyword blocks -> data lines.
struct InpDeck {
  std::map<int, Eigen::Vector3d> nodes;
  std::map<int, std::vector<int>> elements;
  std::string element_type;
  std::map<std::string, std::vector<int>> elsets, nsets;
  std::vector<std::pair<std::string, std::string>> surface;  // (elset, face label)
};

InpDeck parse_inp(const std::string& text) {
  InpDeck deck;
  std::istringstream in(text);
  std::string line, keyword, set;
  while (std::getline(in, line)) {
    if (line.rfind("**", 0) == 0 || line.empty()) continue;
    if (line[0] == '*') {
      keyword = line;
      set.clear();
      std::smatch m;
      if (std::regex_search(line, m, std::regex("ELSET=([A-Z0-9_]+)"))) set = m[1];
      if (std::regex_search(line, m, std::regex("NSET=([A-Z0-9_]+)"))) set = m[1];
      if (std::regex_search(line, m, std::regex("TYPE=(C3D[0-9]+)"))) deck.element_type = m[1];
      continue;
    }
    std::vector<std::string> f;
    std::stringstream ls(line);
    std::string tok;
    while (std::getline(ls, tok, ',')) f.push_back(std::regex_replace(tok, std::regex("\\s+"), ""));
    if (keyword.rfind("*NODE", 0) == 0 && keyword.find("NSET") == std::string::npos && keyword.find("PRINT") == std::string::npos) {
      deck.nodes[std::stoi(f[0])] = {std::stod(f[1]), std::stod(f[2]), std::stod(f[3])};
    } else if (keyword.rfind("*ELEMENT", 0) == 0) {
      std::vector<int> ids;
      for (std::size_t i = 1; i < f.size(); ++i) ids.push_back(std::stoi(f[i]));
      deck.elements[std::stoi(f[0])] = ids;
    } else if (keyword.rfind("*ELSET", 0) == 0) {
      for (const auto& s : f) deck.elsets[set].push_back(std::stoi(s));
    } else if (keyword.rfind("*NSET", 0) == 0) {
      for (const auto& s : f) deck.nsets[set].push_back(std::stoi(s));
    } else if (keyword.rfind("*SURFACE", 0) == 0) {
      deck.surface.emplace_back(f[0], f[1]);
    }
  }
  return deck;
}

TEST(InpWriter, SetsAndSurfaceMatchTheMesh) {
  const TetMesh mesh = bar_mesh();
  const auto path = test::scratch_dir() / "bar.inp";
  exporters::write_inp(mesh, path, {});
  const InpDeck deck = parse_inp(read_text(path));
  EXPECT_EQ(deck.element_type, "C3D4");
  EXPECT_EQ(deck.nodes.size(), mesh.nodes.size());
  EXPECT_EQ(deck.elements.size(), mesh.tets.size());
  EXPECT_EQ(deck.elsets.at("REGION_1").size(), mesh.tets.size());
  std::size_t faces = 0;
  for (const auto& [elset, label] : deck.surface) faces += deck.elsets.at(elset).size();
  EXPECT_EQ(faces, mesh.boundary_faces.size());
  // Every surface node lies on the box boundary.
  for (int id : deck.nsets.at("SURFACE_NODES")) {
    const Eigen::Vector3d& p = deck.nodes.at(id);
    const double d = std::min({p.x(), 10 - p.x(), p.y(), 10 - p.y(), p.z(), 50 - p.z()});
    EXPECT_NEAR(d, 0.0, 1e-9) << "node " << id;
  }
  // Node coordinates survive the text round trip exactly.
  for (std::size_t i = 0; i < mesh.nodes.size(); ++i) EXPECT_EQ(deck.nodes.at(static_cast<int>(i) + 1), mesh.nodes[i]);
}

TEST(InpWriter, EmptyMeshIsRefusedWithoutOutput) {
  const auto dir = test::scratch_dir();
  EXPECT_THROW(exporters::write_inp(TetMesh{}, dir / "x.inp", {}), InvalidInput);
  EXPECT_FALSE(std::filesystem::exists(dir / "x.inp"));
}

// Uniaxial tension of the bar in CalculiX: bottom (z = 0) held in z (plus two nodes
// against rigid motion), pressure -F/A on the top faces. Linear and quadratic tets
// both contain the exact linear displacement field, so uz(top) = F L / (E A).
double solve_bar_with_ccx(const TetMesh& mesh, const std::filesystem::path& dir, const std::string& name) {
  const auto inp = dir / (name + ".inp");
  exporters::FeExportParams params;
  params.material.youngs_modulus_mpa = 17000.0;
  exporters::write_inp(mesh, inp, params);
  const std::string text = read_text(inp);
  const InpDeck deck = parse_inp(text);
  // Top faces from ctmesh's OUTER surface: faces whose nodes all have z = 50.
  static const std::map<std::string, std::array<int, 3>> face_nodes = {
      {"S1", {0, 1, 2}}, {"S2", {0, 3, 1}}, {"S3", {1, 3, 2}}, {"S4", {2, 3, 0}}};
  std::map<std::string, std::vector<int>> top;
  for (const auto& [elset, label] : deck.surface)
    for (int e : deck.elsets.at(elset)) {
      bool all_top = true;
      for (int c : face_nodes.at(label)) all_top = all_top && std::abs(deck.nodes.at(deck.elements.at(e)[static_cast<std::size_t>(c)]).z() - 50.0) < 1e-9;
      if (all_top) top[label].push_back(e);
    }
  std::vector<int> bottom, top_nodes;
  for (const auto& [id, p] : deck.nodes) {
    if (std::abs(p.z()) < 1e-9) bottom.push_back(id);
    if (std::abs(p.z() - 50.0) < 1e-9) top_nodes.push_back(id);
  }
  int origin = -1, on_x = -1;
  for (int id : bottom) {
    const auto& p = deck.nodes.at(id);
    if (p.norm() < 1e-9) origin = id;
    if (std::abs(p.x() - 10) < 1e-9 && std::abs(p.y()) < 1e-9) on_x = id;
  }
  EXPECT_GT(origin, 0);
  EXPECT_GT(on_x, 0);
  const double force_n = 1000.0, area = 100.0;
  std::ostringstream deckx;
  deckx << text << "*NSET, NSET=BOTTOM\n";
  for (int id : bottom) deckx << id << "\n";
  deckx << "*NSET, NSET=TOP\n";
  for (int id : top_nodes) deckx << id << "\n";
  for (const auto& [label, els] : top) {
    deckx << "*ELSET, ELSET=TOP_" << label << "\n";
    for (int e : els) deckx << e << "\n";
  }
  deckx << "*BOUNDARY\nBOTTOM, 3, 3\n" << origin << ", 1, 2\n" << on_x << ", 2, 2\n";
  deckx << "*STEP\n*STATIC\n*DLOAD\n";
  for (const auto& [label, els] : top) deckx << "TOP_" << label << ", P" << label.substr(1) << ", " << -force_n / area << "\n";
  deckx << "*NODE PRINT, NSET=TOP\nU\n*END STEP\n";
  std::ofstream(dir / (name + "_job.inp")) << deckx.str();
  std::string out;
  const int rc = test::run_command("cd " + dir.string() + " && ccx -i " + name + "_job", &out);
  EXPECT_EQ(rc, 0) << out;
  // Parse uz of the TOP nodes from the .dat table.
  std::ifstream dat(dir / (name + "_job.dat"));
  std::string line;
  double sum = 0;
  int count = 0;
  while (std::getline(dat, line)) {
    std::istringstream ls(line);
    int id;
    double ux, uy, uz;
    if (ls >> id >> ux >> uy >> uz) {
      sum += uz;
      ++count;
    }
  }
  EXPECT_EQ(count, static_cast<int>(top_nodes.size()));
  return count ? sum / count : 0.0;
}

TEST(InpWriter, CalculixSolvesUniaxialTensionExactly) {
  CTMESH_REQUIRE_PROGRAM("ccx");
  const auto dir = test::scratch_dir();
  const double expected = 1000.0 * 50.0 / (17000.0 * 100.0);  // F L / (E A) = 0.02941 mm
  TetMesh linear = bar_mesh();
  const double uz4 = solve_bar_with_ccx(linear, dir, "c3d4");
  EXPECT_NEAR(uz4, expected, 0.01 * expected) << "C3D4";
  TetMesh quadratic = linear;
  tetmesh::make_second_order(quadratic, {});
  const double uz10 = solve_bar_with_ccx(quadratic, dir, "c3d10");
  EXPECT_NEAR(uz10, expected, 0.01 * expected) << "C3D10";
}

TEST(VtuAndMshWriters, ReadBackByMeshio) {
  if (test::run_command("/usr/bin/python3 -c 'import meshio'") != 0) GTEST_SKIP() << "python3-meshio is not installed";
  const auto dir = test::scratch_dir();
  TetMesh mesh = bar_mesh();
  mesh.tet_region.assign(mesh.tets.size(), 1);
  for (std::size_t t = 0; t < mesh.tets.size(); t += 2) mesh.tet_region[t] = 2;
  exporters::write_vtu(mesh, dir / "bar.vtu", {});
  exporters::write_msh(mesh, dir / "bar.msh", {});
  exporters::FeExportParams v22;
  v22.msh_version = 2.2;
  exporters::write_msh(mesh, dir / "bar22.msh", v22);
  TetMesh quad = mesh;
  tetmesh::make_second_order(quad, {});
  exporters::write_vtu(quad, dir / "quad.vtu", {});
  exporters::write_msh(quad, dir / "quad.msh", {});
  const std::string script =
      "import meshio,sys\n"
      "for f in sys.argv[1:]:\n"
      "  m=meshio.read(f)\n"
      "  n=sum(len(c.data) for c in m.cells)\n"
      "  t=m.cells[0].type\n"
      "  import numpy\n"
      "  key='region' if 'region' in m.cell_data else 'gmsh:physical'\n"
      "  r=numpy.concatenate(m.cell_data[key])\n"
      "  print(f.split('/')[-1], len(m.points), n, t, int((r==2).sum()))\n";
  std::ofstream(dir / "read.py") << script;
  std::string out;
  const int rc = test::run_command("/usr/bin/python3 " + (dir / "read.py").string() + " " + (dir / "bar.vtu").string() + " " +
                                       (dir / "bar.msh").string() + " " + (dir / "bar22.msh").string() + " " +
                                       (dir / "quad.vtu").string() + " " + (dir / "quad.msh").string(),
                                   &out);
  ASSERT_EQ(rc, 0) << out;
  const std::string n = std::to_string(mesh.nodes.size()), t = std::to_string(mesh.tets.size());
  const std::string nq = std::to_string(quad.nodes.size());
  const std::string r2 = std::to_string((mesh.tets.size() + 1) / 2);
  EXPECT_NE(out.find("bar.vtu " + n + " " + t + " tetra " + r2), std::string::npos) << out;
  EXPECT_NE(out.find("bar.msh " + n + " " + t + " tetra " + r2), std::string::npos) << out;
  EXPECT_NE(out.find("bar22.msh " + n + " " + t + " tetra " + r2), std::string::npos) << out;
  EXPECT_NE(out.find("quad.vtu " + nq + " " + t + " tetra10 " + r2), std::string::npos) << out;
  EXPECT_NE(out.find("quad.msh " + nq + " " + t + " tetra10 " + r2), std::string::npos) << out;
}

TEST(MshWriter, GmshChecksIt) {
  CTMESH_REQUIRE_PROGRAM("gmsh");
  const auto dir = test::scratch_dir();
  const TetMesh mesh = bar_mesh();
  exporters::write_msh(mesh, dir / "bar.msh", {});
  std::string out;
  const int rc = test::run_command("gmsh -check " + (dir / "bar.msh").string(), &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find(std::to_string(mesh.tets.size())), std::string::npos) << out;
  EXPECT_EQ(out.find("Error"), std::string::npos) << out;
}

}  // namespace
}  // namespace ctmesh
