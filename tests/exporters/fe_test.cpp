// FE writers (INP, VTU, MSH) read back by independent consumers: CalculiX ccx solves
// the INP deck, meshio (python3-meshio) and gmsh read VTU / MSH, and a small INP
// parser here checks nodes, elements, sets and surfaces.

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "core/errors.h"
#include "core/timer.h"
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
    while (std::getline(ls, tok, ',')) {
      tok.erase(std::remove_if(tok.begin(), tok.end(), [](unsigned char ch) { return std::isspace(ch) != 0; }), tok.end());
      f.push_back(tok);
    }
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
  // Node coordinates survive the text round trip (exactly, or to 1e-13 where a field had to be shortened).
  for (std::size_t i = 0; i < mesh.nodes.size(); ++i)
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(deck.nodes.at(static_cast<int>(i) + 1)[c], mesh.nodes[i][c], 1e-13 * std::max(1.0, std::abs(mesh.nodes[i][c])));
}

TEST(InpWriter, NumberFieldsFitCalculixTwentyCharacters) {
  // CalculiX stops with "*ERROR reading *NODE" on a field longer than 20 characters, which the
  // shortest round-trip text of e.g. 5.8776763783040253e-05 is (22).
  TetMesh mesh;
  mesh.nodes = {{5.8776763783040253e-05, -1.2345678901234567e-100, 4.861586877461727},
                {1.0, 0.0, 0.0}, {0.0, 1.0, -2.0000000000000004}, {-0.33333333333333331, -3.0e300, 1.0}};
  mesh.tets = {{0, 1, 2, 3}};
  const auto path = test::scratch_dir() / "fields.inp";
  exporters::write_inp(mesh, path, {});
  const InpDeck deck = parse_inp(read_text(path));
  std::istringstream in(read_text(path));
  std::string line, keyword;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '*') {
      if (!line.empty() && line.rfind("**", 0) != 0) keyword = line;
      continue;
    }
    if (keyword == "*HEADING") continue;  // free text
    std::stringstream ls(line);
    std::string field;
    while (std::getline(ls, field, ',')) {
      const auto b = field.find_first_not_of(' ');
      EXPECT_LE(field.size() - (b == std::string::npos ? field.size() : b), 20u) << line;
    }
  }
  for (std::size_t i = 0; i < mesh.nodes.size(); ++i)
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(deck.nodes.at(static_cast<int>(i) + 1)[c], mesh.nodes[i][c],
                  (std::abs(mesh.nodes[i][c]) < 1e-99 || std::abs(mesh.nodes[i][c]) > 1e99 ? 1e-11 : 1e-13) *
                      std::abs(mesh.nodes[i][c]))
          << i << " " << c;
}

TEST(InpWriter, EmptyMeshIsRefusedWithoutOutput) {
  const auto dir = test::scratch_dir();
  EXPECT_THROW(exporters::write_inp(TetMesh{}, dir / "x.inp", {}), InvalidInput);
  EXPECT_FALSE(std::filesystem::exists(dir / "x.inp"));
}

// Abaqus face corners (0-based positions in the element's node list) and mid-side nodes.
const std::map<std::string, std::array<int, 3>> kFaceCorners = {
    {"S1", {0, 1, 2}}, {"S2", {0, 3, 1}}, {"S3", {1, 3, 2}}, {"S4", {2, 3, 0}}};
const std::map<std::string, std::array<int, 3>> kFaceMids = {
    {"S1", {4, 5, 6}}, {"S2", {7, 8, 4}}, {"S3", {8, 9, 5}}, {"S4", {9, 7, 6}}};
const std::map<std::string, int> kFaceMissingCorner = {{"S1", 3}, {"S2", 2}, {"S3", 0}, {"S4", 1}};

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
  std::map<std::string, std::vector<int>> top;
  for (const auto& [elset, label] : deck.surface)
    for (int e : deck.elsets.at(elset)) {
      bool all_top = true;
      for (int c : kFaceCorners.at(label)) all_top = all_top && std::abs(deck.nodes.at(deck.elements.at(e)[static_cast<std::size_t>(c)]).z() - 50.0) < 1e-9;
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

// ---------------------------------------------------------------------------------------
// CalculiX on a reconstructed cylinder phantom: phantom -> `ctmesh reconstruct` ->
// `ctmesh tetra -o x.inp [--order 2]` -> a load deck that only adds sets, boundary
// conditions and the load to ctmesh's deck -> `ccx`.

// Cross-section area of a linear tet mesh at the plane z = c (sum over tets of the
// triangle or quadrilateral where the plane cuts the tet). Built once per deck: the corners
// of every element, so that the 400 stations of the compliance integral do no lookups.
class Sections {
 public:
  explicit Sections(const InpDeck& deck) {
    tets_.reserve(deck.elements.size());
    for (const auto& [id, el] : deck.elements) {
      std::array<Eigen::Vector3d, 4> p;
      for (std::size_t i = 0; i < 4; ++i) p[i] = deck.nodes.at(el[i]);
      tets_.push_back(p);
    }
  }
  double area_mm2(double c) const {
    double area = 0;
    for (const auto& p : tets_) {
      int below[4], above[4], nb = 0, na = 0;
      for (int i = 0; i < 4; ++i) {
        if (p[static_cast<std::size_t>(i)].z() < c) below[nb++] = i;
        else above[na++] = i;
      }
      if (nb == 0 || na == 0) continue;
      auto cut = [&](int a, int b) {
        const Eigen::Vector3d& pa = p[static_cast<std::size_t>(a)];
        const Eigen::Vector3d& pb = p[static_cast<std::size_t>(b)];
        const double t = (c - pa.z()) / (pb.z() - pa.z());
        return Eigen::Vector2d(pa.x() + t * (pb.x() - pa.x()), pa.y() + t * (pb.y() - pa.y()));
      };
      Eigen::Vector2d poly[4];
      int np = 0;
      if (nb == 2) {  // quadrilateral: cycle (b0 a0) (b0 a1) (b1 a1) (b1 a0)
        poly[0] = cut(below[0], above[0]);
        poly[1] = cut(below[0], above[1]);
        poly[2] = cut(below[1], above[1]);
        poly[3] = cut(below[1], above[0]);
        np = 4;
      } else {
        const int* one = nb == 1 ? below : above;
        const int* three = nb == 1 ? above : below;
        for (int o = 0; o < 3; ++o) poly[np++] = cut(one[0], three[o]);
      }
      double twice = 0;
      for (int i = 0; i < np; ++i) {
        const auto& a = poly[i];
        const auto& b = poly[(i + 1) % np];
        twice += a.x() * b.y() - a.y() * b.x();
      }
      area += 0.5 * std::abs(twice);
    }
    return area;
  }

 private:
  std::vector<std::array<Eigen::Vector3d, 4>> tets_;
};

struct AxialSolve {
  int ccx_exit = -1;
  std::size_t top_faces = 0, bottom_faces = 0, top_nodes = 0, bottom_nodes = 0;
  double z_top_mm = 0, z_bottom_mm = 0;  ///< mean z of the loaded / supported face nodes
  double applied_force_n = 0;            ///< pressure x projected area of the loaded faces
  double reaction_n = 0;                 ///< total z reaction of the supported nodes (ccx)
  double mean_uz_top_mm = 0;             ///< mean axial displacement of the loaded face nodes (ccx)
  double compliance_per_mm = 0;          ///< integral of dz / A(z) from z_bottom to z_top (1/mm)
  double area_mid_mm2 = 0;               ///< A at mid-height
  double seconds = 0;
};

// Axial tension along z of the deck `inp_text` written by ctmesh. The loaded (top) and
// supported (bottom) faces are the faces of ctmesh's *SURFACE OUTER whose outward normal
// is within 25 deg of +z / -z (that excludes the rounded rims and the side). Bottom: the
// nodes of the bottom faces are held in z only (a roller: free lateral Poisson contraction),
// plus one node in x, y and one in y against rigid motion in the plane. Top: a uniform
// tensile pressure F / A_proj on the top faces (A_proj = their projected area), so the
// stress is uniaxial and a bar of section A(z) stretches by F / E * integral dz / A(z).
// With `clamp_bottom` the bottom nodes are held in x, y and z instead.
AxialSolve solve_axial_tension(const std::string& inp_text, const std::filesystem::path& dir, const std::string& name,
                               double force_n, bool clamp_bottom = false) {
  AxialSolve r;
  const InpDeck deck = parse_inp(inp_text);
  const bool quadratic = deck.element_type == "C3D10";
  double zmin = std::numeric_limits<double>::infinity(), zmax = -zmin;
  for (const auto& [id, p] : deck.nodes) {
    zmin = std::min(zmin, p.z());
    zmax = std::max(zmax, p.z());
  }
  const double zmid = 0.5 * (zmin + zmax), cos_tol = std::cos(25.0 * M_PI / 180.0);
  std::map<std::string, std::vector<int>> top;  // face label -> elements
  std::set<int> top_nodes, bottom_nodes;
  double projected = 0;
  for (const auto& [elset, label] : deck.surface)
    for (int e : deck.elsets.at(elset)) {
      const auto& el = deck.elements.at(e);
      const auto& f = kFaceCorners.at(label);
      const Eigen::Vector3d a = deck.nodes.at(el[static_cast<std::size_t>(f[0])]);
      const Eigen::Vector3d b = deck.nodes.at(el[static_cast<std::size_t>(f[1])]);
      const Eigen::Vector3d c = deck.nodes.at(el[static_cast<std::size_t>(f[2])]);
      const Eigen::Vector3d o = deck.nodes.at(el[static_cast<std::size_t>(kFaceMissingCorner.at(label))]);
      Eigen::Vector3d n = 0.5 * (b - a).cross(c - a);  // area vector
      if (n.dot(o - a) > 0) n = -n;                   // outward: away from the opposite corner
      const double cosz = n.z() / n.norm();
      const double zc = (a.z() + b.z() + c.z()) / 3.0;
      const bool is_top = cosz > cos_tol && zc > zmid, is_bottom = cosz < -cos_tol && zc < zmid;
      if (!is_top && !is_bottom) continue;
      std::vector<int> nodes;
      for (int i : f) nodes.push_back(el[static_cast<std::size_t>(i)]);
      if (quadratic)
        for (int i : kFaceMids.at(label)) nodes.push_back(el[static_cast<std::size_t>(i)]);
      if (is_top) {
        top[label].push_back(e);
        projected += n.z();
        ++r.top_faces;
        top_nodes.insert(nodes.begin(), nodes.end());
      } else {
        ++r.bottom_faces;
        bottom_nodes.insert(nodes.begin(), nodes.end());
      }
    }
  r.top_nodes = top_nodes.size();
  r.bottom_nodes = bottom_nodes.size();
  if (top_nodes.empty() || bottom_nodes.empty()) return r;
  for (int id : top_nodes) r.z_top_mm += deck.nodes.at(id).z() / static_cast<double>(top_nodes.size());
  for (int id : bottom_nodes) r.z_bottom_mm += deck.nodes.at(id).z() / static_cast<double>(bottom_nodes.size());
  // Rigid-body supports in the bottom plane: the node nearest the bottom centre (x, y),
  // and the bottom node farthest from it along x (y).
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (int id : bottom_nodes) centre += deck.nodes.at(id).head<2>() / static_cast<double>(bottom_nodes.size());
  int pin = -1, roller = -1;
  double best = std::numeric_limits<double>::infinity(), far = -1;
  for (int id : bottom_nodes) {
    const double d = (deck.nodes.at(id).head<2>() - centre).norm();
    if (d < best) best = d, pin = id;
  }
  for (int id : bottom_nodes) {
    const double dx = std::abs(deck.nodes.at(id).x() - deck.nodes.at(pin).x());
    if (dx > far) far = dx, roller = id;
  }
  const double pressure = force_n / projected;
  r.applied_force_n = force_n;
  std::ostringstream job;
  job << inp_text << "*NSET, NSET=LOAD_TOP\n";
  for (int id : top_nodes) job << id << "\n";
  job << "*NSET, NSET=LOAD_BOTTOM\n";
  for (int id : bottom_nodes) job << id << "\n";
  for (const auto& [label, els] : top) {
    job << "*ELSET, ELSET=LOAD_TOP_" << label << "\n";
    for (int e : els) job << e << "\n";
  }
  job << "*BOUNDARY\n";
  if (clamp_bottom) job << "LOAD_BOTTOM, 1, 3\n";
  else job << "LOAD_BOTTOM, 3, 3\n" << pin << ", 1, 2\n" << roller << ", 2, 2\n";
  job << "*STEP\n*STATIC\n*DLOAD\n";
  job.precision(17);
  for (const auto& [label, els] : top) job << "LOAD_TOP_" << label << ", P" << label.substr(1) << ", " << -pressure << "\n";
  job << "*NODE PRINT, NSET=LOAD_TOP\nU\n*NODE PRINT, NSET=LOAD_BOTTOM, TOTALS=ONLY\nRF\n*END STEP\n";
  std::ofstream(dir / (name + ".inp")) << job.str();
  std::string out;
  Stopwatch clock;
  r.ccx_exit = test::run_command("cd " + dir.string() + " && OMP_NUM_THREADS=2 ccx -i " + name, &out);
  r.seconds = clock.seconds();
  EXPECT_EQ(r.ccx_exit, 0) << out.substr(out.size() > 4000 ? out.size() - 4000 : 0);
  // .dat: "displacements (vx,vy,vz) for set LOAD_TOP ..." rows "id ux uy uz";
  //       "total force (fx,fy,fz) for set LOAD_BOTTOM ..." one row "fx fy fz".
  std::ifstream dat(dir / (name + ".dat"));
  std::string line, section;
  double sum = 0;
  std::size_t count = 0;
  while (std::getline(dat, line)) {
    if (line.find("displacements") != std::string::npos) { section = "u"; continue; }
    if (line.find("total force") != std::string::npos) { section = "rf"; continue; }
    std::istringstream ls(line);
    if (section == "u") {
      long id;
      double ux, uy, uz;
      if (ls >> id >> ux >> uy >> uz) sum += uz, ++count;
    } else if (section == "rf") {
      double fx, fy, fz;
      if (ls >> fx >> fy >> fz) r.reaction_n = fz, section.clear();
    }
  }
  EXPECT_EQ(count, top_nodes.size());
  r.mean_uz_top_mm = count ? sum / static_cast<double>(count) : 0.0;
  // Compliance of the bar as meshed: midpoint rule over 400 sections.
  const int stations = 400;
  const double dz = (r.z_top_mm - r.z_bottom_mm) / stations;
  const Sections sections(deck);
  for (int i = 0; i < stations; ++i) r.compliance_per_mm += dz / sections.area_mm2(r.z_bottom_mm + (i + 0.5) * dz);
  r.area_mid_mm2 = sections.area_mm2(0.5 * (r.z_bottom_mm + r.z_top_mm));
  return r;
}

// The load case itself, on an exact 96-gon prism (r 5 mm, 40 mm) tet-meshed by TetGen: with
// the roller support the stress is uniaxial and C3D4 reproduces F L / (E A) (A = the
// polygon's area) to rounding; clamping the bottom (x, y, z held) restrains the Poisson
// contraction there and makes the bar stiffer (measured -0.73 %).
TEST(InpWriter, AxialTensionDeckIsExactOnAPrism) {
  CTMESH_REQUIRE_PROGRAM("ccx");
  const auto dir = test::scratch_dir();
  TriangleMesh c;
  const int n = 96;
  for (int k = 0; k < 2; ++k)
    for (int i = 0; i < n; ++i)
      c.vertices.push_back({5 * std::cos(2 * M_PI * i / n), 5 * std::sin(2 * M_PI * i / n), k ? 20.0 : -20.0});
  c.vertices.push_back({0, 0, -20});
  c.vertices.push_back({0, 0, 20});
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    c.triangles.push_back({i, j, n + j});
    c.triangles.push_back({i, n + j, n + i});
    c.triangles.push_back({2 * n, j, i});
    c.triangles.push_back({2 * n + 1, n + i, n + j});
  }
  tetmesh::TetParams p;
  p.preserve_surface = false;
  p.max_volume_mm3 = 0.5;
  const auto r = tetmesh::tetrahedralize(c, p);
  exporters::write_inp(r.mesh, dir / "prism.inp", {});
  const std::string text = read_text(dir / "prism.inp");
  const double polygon_area = 0.5 * n * 25.0 * std::sin(2 * M_PI / n);
  const double expected = 1000.0 * 40.0 / (17000.0 * polygon_area);
  const auto roller = solve_axial_tension(text, dir, "roller", 1000.0);
  const auto clamped = solve_axial_tension(text, dir, "clamped", 1000.0, true);
  std::printf("prism, %zu C3D4: roller %.6f mm, clamped %.6f mm, F L/(E A) %.6f mm (%+.3f %% / %+.3f %%)\n",
              r.mesh.tets.size(), roller.mean_uz_top_mm, clamped.mean_uz_top_mm, expected,
              100 * (roller.mean_uz_top_mm / expected - 1), 100 * (clamped.mean_uz_top_mm / expected - 1));
  EXPECT_NEAR(roller.compliance_per_mm * polygon_area, 40.0, 1e-6);  // every section is the polygon
  EXPECT_NEAR(roller.mean_uz_top_mm, expected, 1e-3 * expected);
  EXPECT_LT(clamped.mean_uz_top_mm, roller.mean_uz_top_mm);
  EXPECT_GT(clamped.mean_uz_top_mm, 0.97 * expected);
}

// One element order per test (each is its own ctest entry, within the 900 s limit on a loaded machine).
void stretch_reconstructed_cylinder(int order) {
  const auto dir = test::scratch_dir();
  const std::string exe = test::ctmesh_exe().string();
  // Cylinder r = 5 mm, length 40 mm, axis along z (the slice direction), 0.352 x 0.352 x 0.5 mm
  // voxels with 20 HU noise; bone 1200 / tissue 40 HU, threshold at the midpoint 620 HU.
  const double radius = 5.0, length = 40.0, e_mpa = 17000.0, force_n = 1000.0;
  std::string out;
  ASSERT_EQ(test::run_command(exe + " phantom --shape cylinder --radius-mm 5 --half-length-mm 20 --spacing 0.352,0.352,0.5"
                                    " --noise-hu 20 --rotate-deg 0 --quiet -o " + (dir / "cyl.nrrd").string(), &out), 0) << out;
  ASSERT_EQ(test::run_command(exe + " reconstruct " + (dir / "cyl.nrrd").string() + " --threshold 620 --selection largest"
                                    " --quiet -o " + (dir / "cyl.stl").string(), &out), 0) << out;
  {
    const std::string name = order == 1 ? "cyl_c3d4" : "cyl_c3d10";
    const auto inp = dir / (name + ".inp");
    ASSERT_EQ(test::run_command(exe + " tetra " + (dir / "cyl.stl").string() + " --order " + std::to_string(order) +
                                    " --youngs-mpa 17000 --poisson 0.3 --quiet -o " + inp.string(), &out), 0) << out;
    const std::string text = read_text(inp);
    const AxialSolve s = solve_axial_tension(text, dir, name + "_job", force_n);
    ASSERT_EQ(s.ccx_exit, 0);
    ASSERT_GT(s.top_faces, 0u);
    ASSERT_GT(s.bottom_faces, 0u);
    const double l = s.z_top_mm - s.z_bottom_mm;
    const double expected = force_n / e_mpa * s.compliance_per_mm;           // F / E * int dz / A(z)
    const double nominal = force_n * length / (e_mpa * M_PI * radius * radius);  // F L / (E A) of the phantom
    const double mid = force_n * l / (e_mpa * s.area_mid_mm2);              // F L / (E A) as meshed, A at mid-height
    std::printf("%s: %zu elements; top %zu faces / %zu nodes, bottom %zu / %zu; L %.4f mm, A(mid) %.4f mm2 "
                "(pi r^2 %.4f); applied %.3f N, reaction %.3f N; mean uz %.6f mm vs F/E int dz/A %.6f (%+.3f %%), "
                "F L/(E A_mid) %.6f (%+.3f %%), nominal %.6f (%+.3f %%); ccx %.1f s\n",
                name.c_str(), parse_inp(text).elements.size(), s.top_faces, s.top_nodes, s.bottom_faces, s.bottom_nodes, l,
                s.area_mid_mm2, M_PI * radius * radius, s.applied_force_n, -s.reaction_n, s.mean_uz_top_mm, expected,
                100 * (s.mean_uz_top_mm / expected - 1), mid, 100 * (s.mean_uz_top_mm / mid - 1), nominal,
                100 * (s.mean_uz_top_mm / nominal - 1), s.seconds);
    EXPECT_NEAR(-s.reaction_n, force_n, 1e-2 * force_n) << name;  // the load is what we think it is
    EXPECT_NEAR(l, length, 0.5) << name;                             // end faces where the phantom has them
    EXPECT_NEAR(s.mean_uz_top_mm, expected, 0.05 * expected) << name;
    EXPECT_NEAR(s.mean_uz_top_mm, nominal, 0.05 * nominal) << name;
  }
}

// Measured (load ~14 on 2 cores): C3D4 -1.18 %, C3D10 -1.25 % against F/E int dz/A(z); the
// prism test above shows the deck itself is exact, so the ~1 % is the reconstructed shape's
// (rounded rims that bulge ~1 % about 1 mm from the ends, surface noise), not the elements'.
TEST(InpWriter, CalculixStretchesAReconstructedCylinderPhantomC3D4) {
  CTMESH_REQUIRE_PROGRAM("ccx");
  stretch_reconstructed_cylinder(1);
}

TEST(InpWriter, CalculixStretchesAReconstructedCylinderPhantomC3D10) {
  CTMESH_REQUIRE_PROGRAM("ccx");
  stretch_reconstructed_cylinder(2);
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
