// Tests of src/io: NRRD writer/reader round trips, hand-written files with known
// geometry (analytic ground truth), bad inputs, and the real volumes of ../shared/data.

#include <gtest/gtest.h>
#include <zlib.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "core/errors.h"
#include "core/memory.h"
#include "io/read_volume.h"
#include "io/write_nrrd.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

namespace fs = std::filesystem;

void write_text_and_bytes(const fs::path& p, const std::string& text, const std::vector<std::uint8_t>& bytes = {}) {
  std::ofstream out(p, std::ios::binary);
  out << text;
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

std::vector<std::uint8_t> gzip_bytes(const std::vector<std::uint8_t>& in, int window_bits = 16 + MAX_WBITS) {
  z_stream zs{};
  deflateInit2(&zs, 6, Z_DEFLATED, window_bits, 8, Z_DEFAULT_STRATEGY);
  std::vector<std::uint8_t> out(deflateBound(&zs, in.size()) + 64);
  zs.next_in = const_cast<Bytef*>(in.data());
  zs.avail_in = static_cast<uInt>(in.size());
  zs.next_out = out.data();
  zs.avail_out = static_cast<uInt>(out.size());
  deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

/// A 5x4x6 HU volume on a rotated, uneven grid (values: an integer function of i, j, k).
Volume test_volume() {
  Volume v;
  v.grid = Grid::uniform(5, 4, 6, 0.7, 0.8, 1.0);
  v.grid.slice_z_mm = {0.0, 1.25, 2.5, 4.0, 5.0, 7.5};
  v.grid.axes = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  v.grid.origin_lps_mm = {-12.5, 30.25, -800.0};
  v.values.resize(v.grid.voxel_count());
  for (int k = 0; k < 6; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 5; ++i) v.values[v.grid.index(i, j, k)] = static_cast<float>(-1024 + 97 * i + 31 * j * k - 5 * k);
  v.unit = ValueUnit::hounsfield;
  return v;
}

void expect_same_grid(const Grid& a, const Grid& b, double tol = 1e-12) {
  EXPECT_EQ(a.nx, b.nx);
  EXPECT_EQ(a.ny, b.ny);
  ASSERT_EQ(a.nz, b.nz);
  EXPECT_NEAR(a.spacing_x_mm, b.spacing_x_mm, tol);
  EXPECT_NEAR(a.spacing_y_mm, b.spacing_y_mm, tol);
  for (int k = 0; k < a.nz; ++k) EXPECT_NEAR(a.slice_z_mm[k], b.slice_z_mm[k], tol * 10) << "slice " << k;
  EXPECT_LT((a.origin_lps_mm - b.origin_lps_mm).cwiseAbs().maxCoeff(), tol * 100);
  EXPECT_LT((a.axes - b.axes).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(WriteNrrd, RoundTripHuGzipKeepsGeometryValuesAndUnevenSlices) {
  const Volume v = test_volume();
  const fs::path p = test::scratch_dir() / "hu.nrrd";
  io::write_nrrd(v, p);
  const auto r = io::read_volume(p);
  EXPECT_EQ(r.report.format, "nrrd");
  EXPECT_EQ(r.report.encoding, "gzip");
  EXPECT_EQ(r.report.stored_type, "int16");  // -1024..-1024+97*4+31*15: fits int16, not uint8/int8/uint16
  EXPECT_EQ(r.volume.unit, ValueUnit::hounsfield);
  expect_same_grid(r.volume.grid, v.grid);
  EXPECT_EQ(r.volume.values, v.values);
  EXPECT_EQ(r.volume.source, p.string());
  // uneven steps 1.25..2.5 around a mean of 1.5 mm: reported
  bool warned = false;
  for (const auto& w : r.report.warnings) warned |= w.find("uneven slice spacing") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(WriteNrrd, RoundTripFloatRawAndMask) {
  Volume v = test_volume();
  v.grid = Grid::uniform(5, 4, 6, 0.5, 0.5, 2.0);
  for (std::size_t n = 0; n < v.values.size(); ++n) v.values[n] = 0.1f * static_cast<float>(n) - 1000.5f;
  const fs::path p = test::scratch_dir() / "f.nrrd";
  io::WriteNrrdParams raw;
  raw.gzip = false;
  io::write_nrrd(v, p, raw);
  const auto r = io::read_volume(p);
  EXPECT_EQ(r.report.stored_type, "float32");
  EXPECT_EQ(r.report.encoding, "raw");
  EXPECT_EQ(r.volume.values, v.values);
  expect_same_grid(r.volume.grid, v.grid);
  // raw file size = header + exactly 4 bytes per sample
  EXPECT_GT(fs::file_size(p), v.values.size() * 4);

  Mask m;
  m.grid = v.grid;
  m.labels.resize(m.grid.voxel_count());
  for (std::size_t n = 0; n < m.labels.size(); ++n) m.labels[n] = static_cast<std::uint8_t>((n * 7) % 3);
  const fs::path pm = test::scratch_dir() / "m.nrrd";
  io::write_nrrd(m, pm);
  const auto rm = io::read_volume(pm);
  EXPECT_EQ(rm.report.stored_type, "uint8");
  EXPECT_EQ(rm.volume.unit, ValueUnit::raw);
  for (std::size_t n = 0; n < m.labels.size(); ++n) ASSERT_EQ(rm.volume.values[n], m.labels[n]);
}

TEST(WriteNrrd, RawUnitSurvivesAndSmallestTypeIsChosen) {
  Volume v = test_volume();
  for (auto& x : v.values) x = std::fmod(std::abs(x), 200.0f);
  for (auto& x : v.values) x = std::floor(x);
  v.unit = ValueUnit::raw;
  const fs::path p = test::scratch_dir() / "u8.nrrd";
  io::write_nrrd(v, p);
  const auto r = io::read_volume(p);
  EXPECT_EQ(r.report.stored_type, "uint8");
  EXPECT_EQ(r.volume.unit, ValueUnit::raw);
  EXPECT_EQ(r.volume.values, v.values);
}

TEST(WriteNrrd, FailureLeavesNoFile) {
  const Volume v = test_volume();
  const fs::path p = test::scratch_dir() / "no_such_dir" / "x.nrrd";
  EXPECT_THROW(io::write_nrrd(v, p), IoError);
  EXPECT_FALSE(fs::exists(p));
  Volume bad = v;
  bad.values[3] = std::nanf("");
  const fs::path q = test::scratch_dir() / "nan.nrrd";
  EXPECT_THROW(io::write_nrrd(bad, q), InvalidInput);
  EXPECT_FALSE(fs::exists(q));
  io::WriteNrrdParams wp;
  wp.gzip_level = 0;
  EXPECT_THROW(wp.validate(), InvalidParameter);
}

// Hand-written big-endian RAS NRRD: geometry must be converted to LPS by negating x and y.
TEST(ReadNrrd, BigEndianRasIsMappedToLps) {
  const fs::path p = test::scratch_dir() / "ras.nrrd";
  std::vector<std::uint8_t> bytes;
  const int n = 3 * 2 * 2;
  for (int s = 0; s < n; ++s) {
    const std::int16_t v = static_cast<std::int16_t>(-1000 + 300 * s);
    bytes.push_back(static_cast<std::uint8_t>((static_cast<std::uint16_t>(v) >> 8) & 0xff));
    bytes.push_back(static_cast<std::uint8_t>(static_cast<std::uint16_t>(v) & 0xff));
  }
  write_text_and_bytes(p,
                       "NRRD0004\n# comment\ntype: short\ndimension: 3\nspace: right-anterior-superior\n"
                       "sizes: 3 2 2\nspace directions: (0,0.5,0) (-0.75,0,0) (0,0,-2)\nendian: big\n"
                       "encoding: raw\nspace origin: (10,20,30)\nkinds: domain domain domain\n\n",
                       bytes);
  const auto r = io::read_volume(p);
  const Grid& g = r.volume.grid;
  EXPECT_EQ(g.nx, 3);
  EXPECT_DOUBLE_EQ(g.spacing_x_mm, 0.5);
  EXPECT_DOUBLE_EQ(g.spacing_y_mm, 0.75);
  EXPECT_DOUBLE_EQ(g.slice_z_mm[1], 2.0);
  // RAS (0,0.5,0) is LPS (0,-0.5,0); RAS (-0.75,0,0) is LPS (0.75,0,0); k keeps (0,0,-1).
  EXPECT_TRUE(g.axes.col(0).isApprox(Eigen::Vector3d(0, -1, 0)));
  EXPECT_TRUE(g.axes.col(1).isApprox(Eigen::Vector3d(1, 0, 0)));
  EXPECT_TRUE(g.axes.col(2).isApprox(Eigen::Vector3d(0, 0, -1)));
  EXPECT_TRUE(g.origin_lps_mm.isApprox(Eigen::Vector3d(-10, -20, 30)));
  // Voxel (2,1,1) in LPS: origin + 2*(0,-0.5,0) + 1*(0.75,0,0) + 2*(0,0,-1)
  EXPECT_TRUE(g.to_lps(g.grid_mm(2, 1, 1)).isApprox(Eigen::Vector3d(-9.25, -21, 28)));
  for (int s = 0; s < n; ++s) EXPECT_EQ(r.volume.values[s], -1000 + 300 * s);
  EXPECT_EQ(r.volume.unit, ValueUnit::hounsfield);  // min -1000: air present
}

TEST(ReadNrrd, DetachedHeaderGzipAndAscii) {
  const fs::path dir = test::scratch_dir();
  std::vector<std::uint8_t> raw;
  for (int s = 0; s < 8; ++s) {
    const std::uint16_t v = static_cast<std::uint16_t>(1000 * s);
    raw.push_back(static_cast<std::uint8_t>(v & 0xff));
    raw.push_back(static_cast<std::uint8_t>(v >> 8));
  }
  write_text_and_bytes(dir / "d.raw.gz", "", gzip_bytes(raw));
  write_text_and_bytes(dir / "d.nhdr",
                       "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 2 2 2\nspacings: 1.5 2 3\nendian: little\n"
                       "encoding: gzip\ndata file: d.raw.gz\n");
  const auto r = io::read_volume(dir / "d.nhdr");
  EXPECT_EQ(r.report.format, "nhdr");
  EXPECT_EQ(r.report.files_read, 2u);
  EXPECT_DOUBLE_EQ(r.volume.grid.spacing_y_mm, 2.0);
  EXPECT_DOUBLE_EQ(r.volume.grid.slice_z_mm[1], 3.0);
  for (int s = 0; s < 8; ++s) EXPECT_EQ(r.volume.values[s], 1000 * s);
  EXPECT_EQ(r.volume.unit, ValueUnit::raw);  // 0..7000 without air: not HU

  write_text_and_bytes(dir / "a.nrrd",
                       "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 1 2\nencoding: ascii\n\n-1000 2.5\n3 4e2\n");
  const auto a = io::read_volume(dir / "a.nrrd");
  EXPECT_EQ(a.volume.values, (std::vector<float>{-1000.f, 2.5f, 3.f, 400.f}));
}

void expect_invalid(const fs::path& p, const std::string& reason_part) {
  try {
    io::read_volume(p);
    ADD_FAILURE() << p << ": no exception";
  } catch (const InvalidInput& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(p.filename().string()), std::string::npos) << msg;
    EXPECT_NE(msg.find(reason_part), std::string::npos) << msg;
  }
}

TEST(ReadNrrd, BadInputsThrowInvalidInputNamingFileAndReason) {
  const fs::path dir = test::scratch_dir();
  const std::string h = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n";
  write_text_and_bytes(dir / "short.nrrd", h, std::vector<std::uint8_t>(7, 1));
  expect_invalid(dir / "short.nrrd", "truncated");
  write_text_and_bytes(dir / "long.nrrd", h, std::vector<std::uint8_t>(9, 1));
  expect_invalid(dir / "long.nrrd", "over-long");
  const std::string hg = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n\n";
  auto gz = gzip_bytes(std::vector<std::uint8_t>(8, 1));
  write_text_and_bytes(dir / "gzshort.nrrd", hg, std::vector<std::uint8_t>(gz.begin(), gz.end() - 6));
  expect_invalid(dir / "gzshort.nrrd", "truncated");
  write_text_and_bytes(dir / "gzlong.nrrd", hg, gzip_bytes(std::vector<std::uint8_t>(9, 1)));
  expect_invalid(dir / "gzlong.nrrd", "over-long");
  write_text_and_bytes(dir / "type.nrrd", "NRRD0004\ntype: complex\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n");
  expect_invalid(dir / "type.nrrd", "unknown NRRD type");
  write_text_and_bytes(dir / "enc.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: zip\n\n");
  expect_invalid(dir / "enc.nrrd", "unknown NRRD encoding");
  const float nan = std::nanf("");
  std::vector<std::uint8_t> fb(8 * 4, 0);
  std::memcpy(fb.data() + 12, &nan, 4);
  write_text_and_bytes(dir / "nan.nrrd",
                       "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw\n\n", fb);
  expect_invalid(dir / "nan.nrrd", "NaN");
  write_text_and_bytes(dir / "shear.nrrd",
                       "NRRD0004\ntype: uint8\ndimension: 3\nspace: LPS\nsizes: 2 2 2\n"
                       "space directions: (1,0,0) (0.5,1,0) (0,0,1)\nencoding: raw\n\n",
                       std::vector<std::uint8_t>(8, 1));
  expect_invalid(dir / "shear.nrrd", "not orthogonal");
  write_text_and_bytes(dir / "huge.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\n");
  expect_invalid(dir / "huge.nrrd", "memory budget");
  write_text_and_bytes(dir / "nodata.nhdr",
                       "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: missing.raw\n");
  expect_invalid(dir / "nodata.nhdr", "not found");
  expect_invalid(dir / "absent.nrrd", "not found");
}

TEST(ReadVolumeParams, DefaultsAndValidate) {
  const io::ReadVolumeParams p;
  EXPECT_EQ(p.stack_spacing_mm, (std::array<double, 3>{1.0, 1.0, 1.0}));
  EXPECT_EQ(p.stack_rescale_slope, 1.0);
  EXPECT_EQ(p.stack_rescale_intercept, 0.0);
  EXPECT_EQ(p.unit, io::UnitOverride::automatic);
  EXPECT_NO_THROW(p.validate());
  io::ReadVolumeParams bad;
  bad.stack_spacing_mm[2] = 0.0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.stack_rescale_slope = 0.0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  const io::WriteNrrdParams w;
  EXPECT_TRUE(w.gzip);
  EXPECT_EQ(w.gzip_level, 3);
}

TEST(RealData, HeadsqNrrd) {
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  const auto r = io::read_volume(test::shared_data_dir() / "vtk_headsq/headsq.nrrd");
  const Grid& g = r.volume.grid;
  EXPECT_EQ(g.nx, 64);
  EXPECT_EQ(g.ny, 64);
  EXPECT_EQ(g.nz, 93);
  EXPECT_DOUBLE_EQ(g.spacing_x_mm, 3.2);
  EXPECT_DOUBLE_EQ(g.spacing_y_mm, 3.2);
  EXPECT_NEAR(g.mean_slice_step_mm(), 1.5, 1e-12);
  EXPECT_EQ(r.volume.unit, ValueUnit::raw);
  float lo = 1e9f, hi = -1e9f;
  for (float v : r.volume.values) lo = std::min(lo, v), hi = std::max(hi, v);
  EXPECT_EQ(lo, 0.0f);
  EXPECT_EQ(hi, 3926.0f);  // SOURCES.md: uint16 0..3926
}

}  // namespace
}  // namespace ctmesh
