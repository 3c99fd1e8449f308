// Tests of the 3MF writer: an independent read-back (libzip + a minimal XML scan written
// here, not the writer's code), the OPC structure, metadata, components, determinism,
// errors, and PrusaSlicer 2.5 as a real consumer (--info and --export-gcode).

#include "exporters/threemf.h"

#include <gtest/gtest.h>
#include <zip.h>

#include <nlohmann/json.hpp>

#include <cstdlib>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

#ifdef CTMESH_HAVE_LIB3MF
#include <Model/COM/NMR_DLLInterfaces.h>
#endif
#if defined(CTMESH_SANITIZED) && __has_include(<sanitizer/lsan_interface.h>)
#include <sanitizer/lsan_interface.h>
#define CTMESH_LSAN_SCOPED_DISABLER __lsan::ScopedDisabler lsan_off
#else
#define CTMESH_LSAN_SCOPED_DISABLER
#endif

#include "core/errors.h"
#include "exporters/export.h"
#include "io/read_volume.h"
#include "mc/marching_cubes.h"
#include "exporters/threemf_gltf_test_shapes.h"
#include "support/test_paths.h"

namespace ctmesh::exporters {
namespace {

namespace fs = std::filesystem;
using ctmesh::test::box;
using ctmesh::test::icosphere;
using ctmesh::test::inverted;
using ctmesh::test::merged;
using ctmesh::test::signed_volume;

// ---------------------------------------------------------------- independent reader

struct ZipEntry {
  std::string data;
  int comp_method = -1;
};

/// Every entry of a zip file, read with libzip's reading API.
std::map<std::string, ZipEntry> read_zip(const fs::path& file) {
  std::map<std::string, ZipEntry> out;
  int err = 0;
  zip_t* z = zip_open(file.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &err);
  if (!z) {
    ADD_FAILURE() << "zip_open failed on " << file << " code " << err;
    return out;
  }
  const zip_int64_t n = zip_get_num_entries(z, 0);
  for (zip_int64_t i = 0; i < n; ++i) {
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat_index(z, static_cast<zip_uint64_t>(i), 0, &st) != 0) continue;
    ZipEntry e;
    e.comp_method = st.comp_method;
    e.data.resize(st.size);
    zip_file_t* f = zip_fopen_index(z, static_cast<zip_uint64_t>(i), 0);
    if (!f) continue;
    const zip_int64_t got = zip_fread(f, e.data.data(), st.size);
    zip_fclose(f);
    EXPECT_EQ(got, static_cast<zip_int64_t>(st.size)) << st.name;
    out[st.name] = std::move(e);
  }
  zip_close(z);
  return out;
}

struct XmlElement {
  std::string name;
  std::map<std::string, std::string> attrs;
  std::string text;  ///< character data up to the next tag (entities decoded)
};

std::string xml_unescape(std::string s) {
  const std::pair<const char*, const char*> ents[] = {
      {"&lt;", "<"}, {"&gt;", ">"}, {"&quot;", "\""}, {"&apos;", "'"}, {"&amp;", "&"}};
  for (const auto& [from, to] : ents) {
    std::size_t p = 0;
    while ((p = s.find(from, p)) != std::string::npos) {
      s.replace(p, std::strlen(from), to);
      p += std::strlen(to);
    }
  }
  return s;
}

/// Start tags in document order (a flat scan: enough for the 3MF model part).
std::vector<XmlElement> scan_xml(const std::string& xml) {
  std::vector<XmlElement> out;
  std::size_t p = 0;
  while ((p = xml.find('<', p)) != std::string::npos) {
    const std::size_t end = xml.find('>', p);
    if (end == std::string::npos) break;
    if (xml[p + 1] == '?' || xml[p + 1] == '/' || xml[p + 1] == '!') {
      p = end + 1;
      continue;
    }
    std::string tag = xml.substr(p + 1, end - p - 1);
    if (!tag.empty() && tag.back() == '/') tag.pop_back();
    XmlElement e;
    std::size_t q = tag.find_first_of(" \t\r\n");
    e.name = tag.substr(0, q);
    static const std::regex attr_re(R"re(([A-Za-z_:][-A-Za-z0-9_:.]*)\s*=\s*"([^"]*)")re");
    if (q != std::string::npos) {
      const std::string rest = tag.substr(q);
      for (auto it = std::sregex_iterator(rest.begin(), rest.end(), attr_re); it != std::sregex_iterator(); ++it)
        e.attrs[(*it)[1]] = xml_unescape((*it)[2]);
    }
    const std::size_t next = xml.find('<', end);
    e.text = xml_unescape(xml.substr(end + 1, (next == std::string::npos ? xml.size() : next) - end - 1));
    out.push_back(std::move(e));
    p = end + 1;
  }
  return out;
}

struct ReadObject {
  int id = 0;
  std::string name;
  TriangleMesh mesh;
  std::vector<int> component_ids;
};

struct ReadModel {
  std::string unit;
  std::string xmlns;
  std::map<std::string, std::string> metadata;
  std::vector<ReadObject> objects;
  std::vector<int> build_items;
};

ReadModel parse_model(const std::string& xml) {
  ReadModel m;
  for (const auto& e : scan_xml(xml)) {
    if (e.name == "model") {
      m.unit = e.attrs.count("unit") ? e.attrs.at("unit") : "";
      m.xmlns = e.attrs.count("xmlns") ? e.attrs.at("xmlns") : "";
    } else if (e.name == "metadata") {
      m.metadata[e.attrs.at("name")] = e.text;
    } else if (e.name == "object") {
      ReadObject o;
      o.id = std::stoi(e.attrs.at("id"));
      o.name = e.attrs.count("name") ? e.attrs.at("name") : "";
      m.objects.push_back(o);
    } else if (e.name == "vertex") {
      m.objects.back().mesh.vertices.emplace_back(std::strtod(e.attrs.at("x").c_str(), nullptr),
                                                  std::strtod(e.attrs.at("y").c_str(), nullptr),
                                                  std::strtod(e.attrs.at("z").c_str(), nullptr));
    } else if (e.name == "triangle") {
      m.objects.back().mesh.triangles.push_back(
          {std::stoi(e.attrs.at("v1")), std::stoi(e.attrs.at("v2")), std::stoi(e.attrs.at("v3"))});
    } else if (e.name == "component") {
      m.objects.back().component_ids.push_back(std::stoi(e.attrs.at("objectid")));
    } else if (e.name == "item") {
      m.build_items.push_back(std::stoi(e.attrs.at("objectid")));
    }
  }
  return m;
}

ReadModel read_3mf(const fs::path& file) {
  const auto entries = read_zip(file);
  EXPECT_EQ(entries.count("3D/3dmodel.model"), 1u);
  if (!entries.count("3D/3dmodel.model")) return {};
  return parse_model(entries.at("3D/3dmodel.model").data);
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

ThreeMfParams fixed_params() {
  ThreeMfParams p;
  p.title = "Sphere <test> & co";
  p.source_series = "1.2.840.113619.2.55.3";
  p.voxel_spacing = "0.352 x 0.352 x 0.5 mm";
  p.creation_date = "2026-12-14T01:02:03Z";
  return p;
}

// ---------------------------------------------------------------- parameters

TEST(ThreeMfParams, DefaultsMatchTheHeader) {
  const ThreeMfParams p;
  EXPECT_EQ(p.title, "");
  EXPECT_EQ(p.application, "ctmesh");
  EXPECT_EQ(p.source_series, "");
  EXPECT_EQ(p.voxel_spacing, "");
  EXPECT_EQ(p.creation_date, "");
  EXPECT_TRUE(p.triangle_regions.empty());
  EXPECT_TRUE(p.region_names.empty());
  EXPECT_EQ(p.deflate_level, 6);
  EXPECT_NO_THROW(p.validate());
}

TEST(ThreeMfParams, ValidateNamesTheBadField) {
  ThreeMfParams p;
  p.creation_date = "14.12.2026";
  try {
    p.validate();
    FAIL() << "expected InvalidParameter";
  } catch (const InvalidParameter& e) {
    EXPECT_NE(std::string(e.what()).find("creation_date"), std::string::npos) << e.what();
  }
  for (const char* ok : {"2026-12-14", "2026-12-14T23:59:59Z"}) {
    p.creation_date = ok;
    EXPECT_NO_THROW(p.validate()) << ok;
  }
  for (const char* bad : {"2026-13-01", "2026-12-14T24:00:00Z", "2026-12-14T10:00:00", "1970-01-01", "2026-1-1"}) {
    p.creation_date = bad;
    EXPECT_THROW(p.validate(), InvalidParameter) << bad;
  }
  p = ThreeMfParams{};
  p.deflate_level = 0;
  EXPECT_THROW(p.validate(), InvalidParameter);
  p.deflate_level = 10;
  EXPECT_THROW(p.validate(), InvalidParameter);
  p = ThreeMfParams{};
  p.triangle_regions = {0, -1};
  try {
    p.validate();
    FAIL() << "expected InvalidParameter";
  } catch (const InvalidParameter& e) {
    EXPECT_NE(std::string(e.what()).find("triangle_regions[1]"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------- structure and read-back

TEST(ThreeMf, PackageHasTheOpcPartsDeflated) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "sphere.3mf";
  write_3mf(icosphere(10.0, 2), file, fixed_params());
  const auto entries = read_zip(file);
  ASSERT_EQ(entries.size(), 3u);
  for (const char* name : {"[Content_Types].xml", "_rels/.rels", "3D/3dmodel.model"}) {
    ASSERT_EQ(entries.count(name), 1u) << name;
    EXPECT_EQ(entries.at(name).comp_method, ZIP_CM_DEFLATE) << name;
  }
  const auto ct = scan_xml(entries.at("[Content_Types].xml").data);
  std::map<std::string, std::string> defaults;
  for (const auto& e : ct)
    if (e.name == "Default") defaults[e.attrs.at("Extension")] = e.attrs.at("ContentType");
  EXPECT_EQ(defaults["rels"], "application/vnd.openxmlformats-package.relationships+xml");
  EXPECT_EQ(defaults["model"], "application/vnd.ms-package.3dmanufacturing-3dmodel+xml");
  const auto rels = scan_xml(entries.at("_rels/.rels").data);
  bool found = false;
  for (const auto& e : rels)
    if (e.name == "Relationship") {
      found = true;
      EXPECT_EQ(e.attrs.at("Target"), "/3D/3dmodel.model");
      EXPECT_EQ(e.attrs.at("Type"), "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel");
    }
  EXPECT_TRUE(found);
  // Deflate actually compresses the verbose XML.
  EXPECT_LT(fs::file_size(file), entries.at("3D/3dmodel.model").data.size() / 2);
}

TEST(ThreeMf, ReadBackMatchesTheMeshAndMetadata) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "sphere.3mf";
  const TriangleMesh mesh = icosphere(12.5, 3, Eigen::Vector3d(-101.25, 33.3, -250.7));
  const auto report = write_3mf(mesh, file, fixed_params());
  EXPECT_EQ(report.objects, 1u);
  EXPECT_EQ(report.vertices, mesh.vertices.size());
  EXPECT_EQ(report.triangles, mesh.triangles.size());
  EXPECT_EQ(report.degenerate_dropped, 0u);
  EXPECT_EQ(report.file_bytes, fs::file_size(file));
  EXPECT_EQ(report.creation_date, "2026-12-14T01:02:03Z");

  ReadModel m = read_3mf(file);
  EXPECT_EQ(m.unit, "millimeter");
  EXPECT_EQ(m.xmlns, "http://schemas.microsoft.com/3dmanufacturing/core/2015/02");
  EXPECT_EQ(m.metadata["Title"], "Sphere <test> & co");
  EXPECT_EQ(m.metadata["Application"], "ctmesh");
  EXPECT_EQ(m.metadata["CreationDate"], "2026-12-14T01:02:03Z");
  EXPECT_EQ(m.metadata["ctmesh:SourceSeries"], "1.2.840.113619.2.55.3");
  EXPECT_EQ(m.metadata["ctmesh:VoxelSpacing"], "0.352 x 0.352 x 0.5 mm");
  ASSERT_EQ(m.objects.size(), 1u);
  EXPECT_EQ(m.objects[0].name, "Sphere <test> & co");
  ASSERT_EQ(m.build_items.size(), 1u);
  EXPECT_EQ(m.build_items[0], m.objects[0].id);

  // Triangle by triangle, every corner at the input position to float32 precision
  // (one object: triangles keep the input order).
  const TriangleMesh& r = m.objects[0].mesh;
  ASSERT_EQ(r.vertices.size(), mesh.vertices.size());
  ASSERT_EQ(r.triangles.size(), mesh.triangles.size());
  double max_err = 0.0;
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (int c = 0; c < 3; ++c) {
      ASSERT_GE(r.triangles[f][c], 0);
      ASSERT_LT(r.triangles[f][c], static_cast<int>(r.vertices.size()));
      const Eigen::Vector3d d = r.vertices[r.triangles[f][c]] - mesh.vertices[mesh.triangles[f][c]];
      max_err = std::max(max_err, d.cwiseAbs().maxCoeff());
    }
  // The float32 of the input is within half an ulp of it, the decimal text within half an ulp
  // of that float32: at most one ulp of [256, 512) mm = 2^-14 mm in total.
  EXPECT_LE(max_err, std::ldexp(1.0, -14)) << "worse than float32 rounding at |x| < 512 mm";
  // Float32 exactly: every coordinate text reads back to the float32 of the input value.
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k)
        ASSERT_EQ(static_cast<float>(r.vertices[r.triangles[f][c]][k]),
                  static_cast<float>(mesh.vertices[mesh.triangles[f][c]][k]));
  EXPECT_NEAR(signed_volume(r), signed_volume(mesh), 1e-6 * std::abs(signed_volume(mesh)));
  EXPECT_NEAR(report.signed_volume_mm3, signed_volume(mesh), 1e-6 * std::abs(signed_volume(mesh)));
  EXPECT_GT(signed_volume(r), 0.0);
}

TEST(ThreeMf, OneObjectPerConnectedComponentGroupedInOneBuildItem) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "three.3mf";
  // Sphere, box, small sphere; the box touches nothing. Interleave the triangle order of the
  // first two parts to check that components come from connectivity, not from index ranges.
  TriangleMesh a = icosphere(5.0, 1, Eigen::Vector3d(0, 0, 0));
  TriangleMesh b = box(Eigen::Vector3d(20, 0, 0), Eigen::Vector3d(30, 8, 6));
  TriangleMesh c = icosphere(2.0, 0, Eigen::Vector3d(0, 30, 0));
  TriangleMesh all = merged(merged(a, b), c);
  std::swap(all.triangles[1], all.triangles[a.triangles.size() + 1]);
  ThreeMfParams p = fixed_params();
  p.title = "parts";
  const auto report = write_3mf(all, file, p);
  EXPECT_EQ(report.objects, 3u);
  ReadModel m = read_3mf(file);
  ASSERT_EQ(m.objects.size(), 4u);  // 3 meshes + the grouping object
  std::map<int, const ReadObject*> by_id;
  for (const auto& o : m.objects) by_id[o.id] = &o;
  ASSERT_EQ(m.build_items.size(), 1u);
  const ReadObject* group = by_id.at(m.build_items[0]);
  EXPECT_EQ(group->name, "parts");
  EXPECT_TRUE(group->mesh.triangles.empty());
  ASSERT_EQ(group->component_ids.size(), 3u);
  std::vector<std::size_t> counts;
  std::vector<std::string> names;
  double volume = 0.0;
  for (int id : group->component_ids) {
    const ReadObject* o = by_id.at(id);
    counts.push_back(o->mesh.triangles.size());
    names.push_back(o->name);
    volume += signed_volume(o->mesh);
    EXPECT_GT(signed_volume(o->mesh), 0.0) << o->name;
  }
  EXPECT_EQ(counts, (std::vector<std::size_t>{a.triangles.size(), b.triangles.size(), c.triangles.size()}));
  EXPECT_EQ(names, (std::vector<std::string>{"parts component 1", "parts component 2", "parts component 3"}));
  EXPECT_EQ(by_id.at(group->component_ids[1])->mesh.vertices.size(), 8u);  // only the box's own vertices
  EXPECT_NEAR(volume, signed_volume(all), 1e-6 * signed_volume(all));
  EXPECT_NEAR(signed_volume(by_id.at(group->component_ids[1])->mesh), 10.0 * 8.0 * 6.0, 1e-9);
}

TEST(ThreeMf, CavitiesStayInTheObjectThatEnclosesThem) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "cavity.3mf";
  // Shells in this order: an inward box with nothing around it (stays alone), the bone
  // [0,10]^3, a far box [20,22]^3, the bone's cavity [3,7]^3 (inward), and a second cavity,
  // an inward sphere of radius 1 near a corner of the bone, outside the first cavity.
  const TriangleMesh lonely = inverted(box(Eigen::Vector3d(-30, -30, -30), Eigen::Vector3d(-29, -29, -29)));
  const TriangleMesh bone = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(10, 10, 10));
  const TriangleMesh far_box = box(Eigen::Vector3d(20, 20, 20), Eigen::Vector3d(22, 22, 22));
  const TriangleMesh cavity = inverted(box(Eigen::Vector3d(3, 3, 3), Eigen::Vector3d(7, 7, 7)));
  const TriangleMesh bubble = inverted(icosphere(1.0, 1, Eigen::Vector3d(8.5, 8.5, 1.5)));
  const TriangleMesh all = merged(merged(merged(merged(lonely, bone), far_box), cavity), bubble);
  const auto report = write_3mf(all, file, fixed_params());
  EXPECT_EQ(report.shells, 5u);
  EXPECT_EQ(report.objects, 3u);
  EXPECT_NEAR(report.signed_volume_mm3, signed_volume(all), 1e-5);  // float32 vertices
  ReadModel m = read_3mf(file);
  std::vector<std::pair<std::size_t, double>> objects;  // triangles, volume
  for (const auto& o : m.objects)
    if (!o.mesh.triangles.empty()) objects.emplace_back(o.mesh.triangles.size(), signed_volume(o.mesh));
  ASSERT_EQ(objects.size(), 3u);
  EXPECT_EQ(objects[0].first, 12u);
  EXPECT_NEAR(objects[0].second, -1.0, 1e-9);
  EXPECT_EQ(objects[1].first, 12u + 12u + bubble.triangles.size());
  EXPECT_NEAR(objects[1].second, 1000.0 - 64.0 + signed_volume(bubble), 1e-4);
  EXPECT_EQ(objects[2].first, 12u);
  EXPECT_NEAR(objects[2].second, 8.0, 1e-9);
}

TEST(ThreeMf, RegionsSplitObjectsAndNameThem) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "regions.3mf";
  // One connected box; its -z and +z faces (triangles 8..11) are region 1 ("caps"), the sides
  // region 0 ("wall"). Each region is one connected piece.
  const TriangleMesh b = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 2, 3));
  ThreeMfParams p = fixed_params();
  p.triangle_regions = {0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1};
  p.region_names = {"wall", "caps"};
  auto report = write_3mf(b, file, p);
  EXPECT_EQ(report.objects, 3u);  // wall + the two caps, which share no edge
  ReadModel m = read_3mf(file);
  std::vector<std::string> names;
  for (const auto& o : m.objects)
    if (!o.mesh.triangles.empty()) names.push_back(o.name);
  EXPECT_EQ(names, (std::vector<std::string>{"wall", "caps 1", "caps 2"}));

  p.triangle_regions.pop_back();
  EXPECT_THROW(write_3mf(b, file, p), InvalidInput);
}

TEST(ThreeMf, DegenerateTrianglesAreDroppedAndCounted) {
  const auto dir = test::scratch_dir();
  TriangleMesh mesh = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  mesh.triangles.push_back({3, 3, 5});
  const auto report = write_3mf(mesh, dir / "d.3mf", fixed_params());
  EXPECT_EQ(report.degenerate_dropped, 1u);
  EXPECT_EQ(report.triangles, 12u);
  ReadModel m = read_3mf(dir / "d.3mf");
  ASSERT_EQ(m.objects.size(), 1u);
  for (const auto& t : m.objects[0].mesh.triangles) {
    EXPECT_NE(t[0], t[1]);
    EXPECT_NE(t[1], t[2]);
    EXPECT_NE(t[0], t[2]);
  }
}

TEST(ThreeMf, FixedDateGivesIdenticalBytes) {
  const auto dir = test::scratch_dir();
  const TriangleMesh mesh = icosphere(7.0, 2);
  write_3mf(mesh, dir / "a.3mf", fixed_params());
  write_3mf(mesh, dir / "b.3mf", fixed_params());
  EXPECT_EQ(slurp(dir / "a.3mf"), slurp(dir / "b.3mf"));
}

TEST(ThreeMf, DefaultsUseTheFileStemAndTodaysDate) {
  const auto dir = test::scratch_dir();
  const auto report = write_3mf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)), dir / "my_bone.3mf");
  ReadModel m = read_3mf(dir / "my_bone.3mf");
  EXPECT_EQ(m.metadata["Title"], "my_bone");
  EXPECT_EQ(m.metadata.count("ctmesh:SourceSeries"), 0u);
  ASSERT_EQ(m.metadata["CreationDate"].size(), 20u);
  std::time_t now = std::time(nullptr);
  std::tm t{};
  gmtime_r(&now, &t);
  char year[8];
  std::strftime(year, sizeof year, "%Y", &t);
  EXPECT_EQ(m.metadata["CreationDate"].substr(0, 4), year);
  EXPECT_EQ(m.metadata["CreationDate"], report.creation_date);
  const auto j = to_json(report);
  EXPECT_EQ(j.at("format"), "3mf");
  EXPECT_EQ(j.at("triangles"), 12);
}

TEST(ThreeMf, ExportParamsOverloadCarriesTheSource) {
  const auto dir = test::scratch_dir();
  ExportParams e;
  e.source_description = "ctmesh mc in.nrrd";
  write_3mf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)), dir / "e.3mf", e);
  ReadModel m = read_3mf(dir / "e.3mf");
  EXPECT_EQ(m.metadata["ctmesh:SourceSeries"], "ctmesh mc in.nrrd");
  EXPECT_EQ(m.metadata["Title"], "e");
  EXPECT_EQ(m.metadata.count("ctmesh:VoxelSpacing"), 0u);
  e.title = "skull";
  e.voxel_spacing = "3.2 x 3.2 x 1.5 mm";
  e.creation_date = "2026-01-02";
  write_3mf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)), dir / "e.3mf", e);
  m = read_3mf(dir / "e.3mf");
  EXPECT_EQ(m.metadata["Title"], "skull");
  EXPECT_EQ(m.metadata["ctmesh:VoxelSpacing"], "3.2 x 3.2 x 1.5 mm");
  EXPECT_EQ(m.metadata["CreationDate"], "2026-01-02");
  e.creation_date = "yesterday";
  EXPECT_THROW(write_3mf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)), dir / "e.3mf", e),
               InvalidParameter);
}

TEST(ThreeMf, WriteMeshDispatchesTheExtensionCaseInsensitively) {
  const auto dir = test::scratch_dir();
  EXPECT_TRUE(is_supported_mesh_path(dir / "a.3mf"));
  ExportParams e;
  e.source_description = "dispatch";
  write_mesh(icosphere(3.0, 1), dir / "a.3MF", e);
  ReadModel m = read_3mf(dir / "a.3MF");
  ASSERT_EQ(m.objects.size(), 1u);
  EXPECT_EQ(m.objects[0].mesh.triangles.size(), 80u);
  EXPECT_EQ(m.metadata["ctmesh:SourceSeries"], "dispatch");
}

// ---------------------------------------------------------------- errors

TEST(ThreeMf, BadInputThrowsInvalidInputAndWritesNothing) {
  const auto dir = test::scratch_dir();
  const auto file = dir / "bad.3mf";
  EXPECT_THROW(write_3mf(TriangleMesh{}, file), InvalidInput);
  TriangleMesh m = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  m.triangles[4][1] = 8;
  try {
    write_3mf(m, file);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("triangle 4"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad.3mf"), std::string::npos) << e.what();
  }
  m = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  m.vertices[2].y() = std::nan("");
  EXPECT_THROW(write_3mf(m, file), InvalidInput);
  m.vertices[2].y() = 1e39;  // finite double, infinite float32
  EXPECT_THROW(write_3mf(m, file), InvalidInput);
  EXPECT_FALSE(fs::exists(file));
  EXPECT_TRUE(fs::is_empty(dir)) << "no temporary file left behind";
}

TEST(ThreeMf, UnwritableDirectoryThrowsIoErrorAndKeepsTheOldFile) {
  const auto dir = test::scratch_dir();
  EXPECT_THROW(write_3mf(box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)), dir / "missing" / "x.3mf"),
               IoError);
  // An existing target is replaced only by a complete package.
  const auto file = dir / "keep.3mf";
  { std::ofstream(file) << "old"; }
  TriangleMesh bad = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  bad.triangles[0][0] = -1;
  EXPECT_THROW(write_3mf(bad, file), InvalidInput);
  EXPECT_EQ(slurp(file), "old");
}

// ---------------------------------------------------------------- lib3mf as reference reader

TEST(ThreeMfLib3mf, ReferenceReaderAcceptsThePackageWithoutWarnings) {
#ifndef CTMESH_HAVE_LIB3MF
  GTEST_SKIP() << "lib3mf-dev (the 3MF Consortium's reader, Debian package lib3mf-dev) was not found at "
                  "configure time";
#else
  const auto dir = test::scratch_dir();
  const auto file = dir / "parts.3mf";
  // Two bones, one of them hollow: 3 shells, 2 mesh objects + the grouping object.
  const TriangleMesh mesh = merged(merged(icosphere(9.0, 2), inverted(icosphere(4.0, 1))),
                                   box(Eigen::Vector3d(20, 0, 0), Eigen::Vector3d(30, 10, 10)));
  ThreeMfParams p = fixed_params();
  p.title = "two bones";
  ASSERT_EQ(write_3mf(mesh, file, p).objects, 2u);
  // Debian's lib3mf 1.8 leaks 160 bytes of libzip state per package entry it opens
  // (NMR::COpcPackageReader::openZIPEntryIndexed, seen under LeakSanitizer): the reference
  // reader's allocations are not counted. Our writer above runs before this and is checked.
  CTMESH_LSAN_SCOPED_DISABLER;
  using namespace NMR;
  PLib3MFModel* model = nullptr;
  ASSERT_EQ(lib3mf_createmodel(&model), 0);
  PLib3MFModelReader* reader = nullptr;
  ASSERT_EQ(lib3mf_model_queryreader(model, "3mf", &reader), 0);
  const auto hr = lib3mf_reader_readfromfileutf8(reader, file.c_str());
  EXPECT_EQ(hr, 0);
  DWORD warnings = 99;
  lib3mf_reader_getwarningcount(reader, &warnings);
  for (DWORD i = 0; i < warnings; ++i) {
    DWORD code = 0;
    char buf[512] = {0};
    ULONG need = 0;
    lib3mf_reader_getwarningutf8(reader, i, &code, buf, sizeof buf, &need);
    ADD_FAILURE() << "lib3mf warning " << code << ": " << buf;
  }
  EXPECT_EQ(warnings, 0u);
  DWORD unit = 99;
  lib3mf_model_getunit(model, &unit);
  EXPECT_EQ(unit, static_cast<DWORD>(MODELUNIT_MILLIMETER));
  std::map<std::string, std::string> meta;
  DWORD nmeta = 0;
  lib3mf_model_getmetadatacount(model, &nmeta);
  for (DWORD i = 0; i < nmeta; ++i) {
    char k[256] = {0}, v[256] = {0};
    ULONG n = 0;
    lib3mf_model_getmetadatakeyutf8(model, i, k, sizeof k, &n);
    lib3mf_model_getmetadatavalueutf8(model, i, v, sizeof v, &n);
    meta[k] = v;
  }
  EXPECT_EQ(meta["Title"], "two bones");
  EXPECT_EQ(meta["CreationDate"], "2026-12-14T01:02:03Z");
  PLib3MFModelResourceIterator* it = nullptr;
  ASSERT_EQ(lib3mf_model_getmeshobjects(model, &it), 0);
  BOOL more = 0;
  std::vector<DWORD> triangles;
  int manifold = 0;
  while (lib3mf_resourceiterator_movenext(it, &more) == 0 && more) {
    PLib3MFModelResource* r = nullptr;
    lib3mf_resourceiterator_getcurrent(it, &r);
    DWORD nt = 0;
    lib3mf_meshobject_gettrianglecount(r, &nt);
    triangles.push_back(nt);
    BOOL ok = 0;
    lib3mf_meshobject_ismanifoldandoriented(r, &ok);
    manifold += ok ? 1 : 0;
    lib3mf_release(r);
  }
  EXPECT_EQ(triangles, (std::vector<DWORD>{320 + 80, 12}));
  EXPECT_EQ(manifold, 2);
  lib3mf_release(it);
  lib3mf_release(reader);
  lib3mf_release(model);
#endif
}

// ---------------------------------------------------------------- PrusaSlicer as consumer

struct PrusaInfo {
  int exit_code = -1;
  std::string output;
  /// One map of "key = value" lines per "[file]" section: PrusaSlicer prints one section per
  /// object it loaded (the parts of a <components> object come out as separate sections).
  std::vector<std::map<std::string, std::string>> objects;
  /// Sum of the sections' volumes.
  double total_volume() const {
    double v = 0.0;
    for (const auto& o : objects) v += o.count("volume") ? std::stod(o.at("volume")) : 0.0;
    return v;
  }
};

PrusaInfo prusa_info(const fs::path& file) {
  PrusaInfo info;
  info.exit_code = test::run_command("prusa-slicer --info '" + file.string() + "'", &info.output);
  std::istringstream in(info.output);
  std::string line;
  static const std::regex kv(R"(^\s*([a-z_]+)\s*=\s*(.*?)\s*$)");
  std::smatch mm;
  while (std::getline(in, line)) {
    if (line.size() > 2 && line.front() == '[' && line.back() == ']' && line.find(file.filename().string()) != std::string::npos)
      info.objects.emplace_back();
    else if (!info.objects.empty() && std::regex_match(line, mm, kv))
      info.objects.back()[mm[1]] = mm[2];
  }
  return info;
}

TEST(ThreeMfPrusaSlicer, InfoReportsManifoldNoOpenEdgesAndTheVolume) {
  CTMESH_REQUIRE_PROGRAM("prusa-slicer");
  const auto dir = test::scratch_dir();
  const auto file = dir / "sphere.3mf";
  // Far from the origin in LPS millimetres, as a scan would be.
  const TriangleMesh mesh = icosphere(15.0, 3, Eigen::Vector3d(-80.5, 120.25, -300.0));
  write_3mf(mesh, file, fixed_params());
  PrusaInfo info = prusa_info(file);
  ASSERT_EQ(info.exit_code, 0) << info.output;
  ASSERT_EQ(info.objects.size(), 1u) << info.output;
  auto& o = info.objects[0];
  EXPECT_EQ(o["manifold"], "yes") << info.output;
  // PrusaSlicer 2.5 prints open_edges only for a non-manifold mesh; when it is there it must be 0.
  if (o.count("open_edges")) {
    EXPECT_EQ(o.at("open_edges"), "0") << info.output;
  }
  ASSERT_TRUE(o.count("number_of_facets")) << info.output;
  EXPECT_EQ(std::stoul(o.at("number_of_facets")), mesh.triangles.size());
  ASSERT_TRUE(o.count("volume")) << info.output;
  EXPECT_NEAR(std::stod(o.at("volume")), signed_volume(mesh), 1e-3 * signed_volume(mesh)) << info.output;
}

TEST(ThreeMfPrusaSlicer, InfoOnSeveralComponentsSumsTheirVolumes) {
  CTMESH_REQUIRE_PROGRAM("prusa-slicer");
  const auto dir = test::scratch_dir();
  const auto file = dir / "two.3mf";
  const TriangleMesh mesh =
      merged(icosphere(8.0, 2, Eigen::Vector3d(0, 0, 0)), box(Eigen::Vector3d(15, -5, -5), Eigen::Vector3d(25, 5, 5)));
  ASSERT_EQ(write_3mf(mesh, file, fixed_params()).objects, 2u);
  PrusaInfo info = prusa_info(file);
  ASSERT_EQ(info.exit_code, 0) << info.output;
  ASSERT_EQ(info.objects.size(), 2u) << info.output;
  for (auto& o : info.objects) EXPECT_EQ(o["manifold"], "yes") << info.output;
  EXPECT_NEAR(info.total_volume(), signed_volume(mesh), 1e-3 * signed_volume(mesh)) << info.output;
}

TEST(ThreeMfPrusaSlicer, HollowSphereKeepsItsCavity) {
  CTMESH_REQUIRE_PROGRAM("prusa-slicer");
  const auto dir = test::scratch_dir();
  const auto file = dir / "hollow.3mf";
  const Eigen::Vector3d c(10, -20, 30);
  const TriangleMesh mesh = merged(icosphere(12.0, 3, c), inverted(icosphere(7.0, 2, c)));
  const auto report = write_3mf(mesh, file, fixed_params());
  EXPECT_EQ(report.shells, 2u);
  ASSERT_EQ(report.objects, 1u);
  PrusaInfo info = prusa_info(file);
  ASSERT_EQ(info.exit_code, 0) << info.output;
  ASSERT_EQ(info.objects.size(), 1u) << info.output;
  EXPECT_EQ(info.objects[0]["manifold"], "yes") << info.output;
  // The volume of the shell between the spheres, not of the two solids.
  EXPECT_NEAR(info.total_volume(), signed_volume(mesh), 1e-3 * signed_volume(mesh)) << info.output;
}

TEST(ThreeMfPrusaSlicer, RealHeadCtSkullIsManifoldWithTheSameVolume) {
  CTMESH_REQUIRE_PROGRAM("prusa-slicer");
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  const auto dir = test::scratch_dir();
  const Volume vol = io::read_volume(test::shared_data_dir() / "vtk_headsq" / "headsq.nrrd").volume;
  mc::McParams mp;
  mp.threshold = 1150.0;  // bone (SOURCES.md)
  const TriangleMesh mesh = to_patient_frame(mc::marching_cubes(vol, mp).mesh, vol.grid);
  ThreeMfParams p = fixed_params();
  p.voxel_spacing = "3.2 x 3.2 x 1.5 mm";
  const auto report = write_3mf(mesh, dir / "skull.3mf", p);
  // About 80 shells at this threshold (SOURCES.md); cavities join their bones.
  EXPECT_GT(report.shells, 50u);
  EXPECT_LT(report.objects, report.shells);
  PrusaInfo info = prusa_info(dir / "skull.3mf");
  ASSERT_EQ(info.exit_code, 0) << info.output.substr(0, 2000);
  EXPECT_EQ(info.objects.size(), report.objects);
  std::size_t facets = 0;
  for (auto& o : info.objects) {
    EXPECT_EQ(o["manifold"], "yes");
    facets += std::stoul(o["number_of_facets"]);
  }
  EXPECT_EQ(facets, mesh.triangles.size());
  EXPECT_NEAR(info.total_volume(), signed_volume(mesh), 1e-3 * signed_volume(mesh));
}

TEST(ThreeMfPrusaSlicer, InfoSeesAnOpenBoxAsNotManifold) {
  // Negative control: the same parse must report a hole when there is one.
  CTMESH_REQUIRE_PROGRAM("prusa-slicer");
  const auto dir = test::scratch_dir();
  TriangleMesh open_box = box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(10, 10, 10));
  open_box.triangles.pop_back();
  write_3mf(open_box, dir / "open.3mf", fixed_params());
  PrusaInfo info = prusa_info(dir / "open.3mf");
  ASSERT_EQ(info.exit_code, 0) << info.output;
  ASSERT_EQ(info.objects.size(), 1u) << info.output;
  EXPECT_EQ(info.objects[0]["manifold"], "no") << info.output;
  EXPECT_EQ(info.objects[0]["open_edges"], "3") << info.output;
}

TEST(ThreeMfPrusaSlicer, ExportGcodeSlicesIt) {
  CTMESH_REQUIRE_PROGRAM("prusa-slicer");
  const auto dir = test::scratch_dir();
  const auto file = dir / "sphere.3mf";
  write_3mf(icosphere(10.0, 2, Eigen::Vector3d(-80.5, 120.25, -300.0)), file, fixed_params());
  const auto gcode = dir / "sphere.gcode";
  std::string out;
  const int rc = test::run_command("prusa-slicer --export-gcode --layer-height 0.3 --fill-density 10% --output '" +
                                       gcode.string() + "' '" + file.string() + "'",
                                   &out);
  ASSERT_EQ(rc, 0) << out;
  ASSERT_TRUE(fs::exists(gcode)) << out;
  const std::string g = slurp(gcode);
  std::size_t extrusions = 0, layers = 0;
  std::istringstream in(g);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(";LAYER_CHANGE", 0) == 0) ++layers;
    if (line.rfind("G1 ", 0) == 0 && line.find(" E") != std::string::npos) ++extrusions;
  }
  // A 20 mm sphere at 0.3 mm layers: about 66 layers (the first layer may be thicker).
  EXPECT_GE(layers, 55u) << "layers " << layers;
  EXPECT_LE(layers, 75u) << "layers " << layers;
  EXPECT_GT(extrusions, 1000u);
}

}  // namespace
}  // namespace ctmesh::exporters
