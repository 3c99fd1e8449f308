// Tests of src/io: NRRD writer/reader round trips, hand-written files with known
// geometry (analytic ground truth), bad inputs, and the real volumes of ../shared/data.

#include <gtest/gtest.h>
#include <zlib.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <functional>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gdcmReader.h>
#include <gdcmWriter.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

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

/// Encodes `values` as type T in the given byte order.
template <typename T>
std::vector<std::uint8_t> encode(const std::vector<double>& values, bool big_endian) {
  std::vector<std::uint8_t> out;
  for (double v : values) {
    const T t = static_cast<T>(v);
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, &t, sizeof(T));
    if (big_endian) std::reverse(b, b + sizeof(T));  // the test host is little endian
    out.insert(out.end(), b, b + sizeof(T));
  }
  return out;
}

TEST(ReadNrrd, EveryScalarTypeInBothByteOrders) {
  const fs::path dir = test::scratch_dir();
  const std::vector<double> u = {0, 1, 7, 100, 3, 127, 42, 5};
  const std::vector<double> sgn = {-128, -1, 0, 1, 7, 100, -50, 127};
  const std::vector<double> fl = {-1000.5, 0.25, 3, 1e4, -2, 7.75, 0, 1};
  struct Case {
    const char* type;
    std::function<std::vector<std::uint8_t>(bool)> bytes;
    const std::vector<double>* expect;
  };
  const std::vector<Case> cases = {
      {"uchar", [&](bool be) { return encode<std::uint8_t>(u, be); }, &u},
      {"signed char", [&](bool be) { return encode<std::int8_t>(sgn, be); }, &sgn},
      {"short", [&](bool be) { return encode<std::int16_t>(sgn, be); }, &sgn},
      {"unsigned short", [&](bool be) { return encode<std::uint16_t>(u, be); }, &u},
      {"int", [&](bool be) { return encode<std::int32_t>(sgn, be); }, &sgn},
      {"uint", [&](bool be) { return encode<std::uint32_t>(u, be); }, &u},
      {"longlong", [&](bool be) { return encode<std::int64_t>(sgn, be); }, &sgn},
      {"ulonglong", [&](bool be) { return encode<std::uint64_t>(u, be); }, &u},
      {"float", [&](bool be) { return encode<float>(fl, be); }, &fl},
      {"double", [&](bool be) { return encode<double>(fl, be); }, &fl},
  };
  for (const auto& c : cases)
    for (bool be : {false, true}) {
      const fs::path p = dir / (std::string(be ? "be_" : "le_") + c.type + ".nrrd");
      write_text_and_bytes(p,
                           std::string("NRRD0004\ntype: ") + c.type + "\ndimension: 3\nsizes: 2 2 2\nendian: " +
                               (be ? "big" : "little") + "\nencoding: raw\n\n",
                           c.bytes(be));
      const auto r = io::read_volume(p);
      for (int n = 0; n < 8; ++n) ASSERT_EQ(r.volume.values[n], static_cast<float>((*c.expect)[n])) << p << " " << n;
    }
}

TEST(ReadImageStack, SixteenBitTiff) {
  const fs::path dir = test::scratch_dir();
  for (int k = 0; k < 3; ++k) {
    cv::Mat m(2, 5, CV_16U, cv::Scalar(static_cast<double>(30000 + k)));
    m.at<std::uint16_t>(1, 4) = 65535;
    ASSERT_TRUE(cv::imwrite((dir / ("t" + std::to_string(k) + ".tif")).string(), m));
  }
  const auto r = io::read_volume(dir);
  EXPECT_EQ(r.report.format, "image-stack");
  EXPECT_EQ(r.volume.grid.nx, 5);
  EXPECT_EQ(r.volume.grid.ny, 2);
  EXPECT_EQ(r.volume.at(0, 0, 2), 30002.0f);
  EXPECT_EQ(r.volume.at(4, 1, 0), 65535.0f);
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

TEST(ReadVolumeParams, StackOptionsOnAFileWithGeometryAreReportedIgnored) {
  const fs::path p = test::scratch_dir() / "v.nrrd";
  io::write_nrrd(test_volume(), p);
  io::ReadVolumeParams params;
  params.stack_spacing_mm = {2, 2, 2};
  params.stack_spacing_given = true;
  const auto r = io::read_volume(p, params);
  EXPECT_DOUBLE_EQ(r.volume.grid.spacing_x_mm, 0.7);  // the file's geometry wins
  bool warned = false;
  for (const auto& w : r.report.warnings) warned |= w.find("ignored") != std::string::npos;
  EXPECT_TRUE(warned);
  params = {};
  params.unit = io::UnitOverride::raw;
  EXPECT_EQ(io::read_volume(p, params).volume.unit, ValueUnit::raw);
  EXPECT_EQ(io::read_volume(p, params).report.unit_reason, "override");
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

// ---------------------------------------------------------------- MetaImage

TEST(ReadMetaImage, LocalRawAndDetachedAndCompressedAgree) {
  const fs::path dir = test::scratch_dir();
  // 3x2x2 int16 big endian; TransformMatrix lists axis directions one after the other:
  // axis 0 -> (0,1,0), axis 1 -> (-1,0,0), axis 2 -> (0,0,1) (a 90 deg rotation about z).
  std::vector<std::uint8_t> be, le;
  for (int s = 0; s < 12; ++s) {
    const auto v = static_cast<std::uint16_t>(static_cast<std::int16_t>(-1024 + 100 * s));
    be.push_back(static_cast<std::uint8_t>(v >> 8));
    be.push_back(static_cast<std::uint8_t>(v & 0xff));
    le.push_back(static_cast<std::uint8_t>(v & 0xff));
    le.push_back(static_cast<std::uint8_t>(v >> 8));
  }
  const std::string common =
      "ObjectType = Image\nNDims = 3\nDimSize = 3 2 2\nElementType = MET_SHORT\nElementSpacing = 0.5 0.6 2\n"
      "TransformMatrix = 0 1 0 -1 0 0 0 0 1\nOffset = 1 2 3\n";
  write_text_and_bytes(dir / "a.mha", common + "BinaryDataByteOrderMSB = True\nElementDataFile = LOCAL\n", be);
  write_text_and_bytes(dir / "b.raw", "", le);
  write_text_and_bytes(dir / "b.mhd", common + "BinaryDataByteOrderMSB = False\nElementDataFile = b.raw\n");
  const auto z = gzip_bytes(le, MAX_WBITS);  // MetaImage uses a zlib stream
  write_text_and_bytes(dir / "c.mha",
                       common + "CompressedData = True\nCompressedDataSize = " + std::to_string(z.size()) +
                           "\nElementDataFile = LOCAL\n",
                       z);
  const auto a = io::read_volume(dir / "a.mha");
  const auto b = io::read_volume(dir / "b.mhd");
  const auto c = io::read_volume(dir / "c.mha");
  EXPECT_EQ(a.report.format, "metaimage");
  EXPECT_EQ(b.report.files_read, 2u);
  EXPECT_EQ(c.report.encoding, "zlib");
  for (int s = 0; s < 12; ++s) EXPECT_EQ(a.volume.values[s], -1024 + 100 * s);
  EXPECT_EQ(a.volume.values, b.volume.values);
  EXPECT_EQ(a.volume.values, c.volume.values);
  const Grid& g = a.volume.grid;
  EXPECT_TRUE(g.axes.col(0).isApprox(Eigen::Vector3d(0, 1, 0)));
  EXPECT_TRUE(g.axes.col(1).isApprox(Eigen::Vector3d(-1, 0, 0)));
  EXPECT_DOUBLE_EQ(g.spacing_y_mm, 0.6);
  // voxel (1,1,1): (1,2,3) + 0.5*(0,1,0) + 0.6*(-1,0,0) + 2*(0,0,1)
  EXPECT_TRUE(g.to_lps(g.grid_mm(1, 1, 1)).isApprox(Eigen::Vector3d(0.4, 2.5, 5)));
  expect_same_grid(a.volume.grid, c.volume.grid);

  write_text_and_bytes(dir / "t.mha", common + "ElementDataFile = LOCAL\n", std::vector<std::uint8_t>(le.begin(), le.end() - 1));
  EXPECT_THROW(io::read_volume(dir / "t.mha"), InvalidInput);
  write_text_and_bytes(dir / "u.mha", common + "CompressedData = True\nElementDataFile = LOCAL\n",
                       std::vector<std::uint8_t>(z.begin(), z.begin() + static_cast<long>(z.size() / 2)));
  EXPECT_THROW(io::read_volume(dir / "u.mha"), InvalidInput);
  write_text_and_bytes(dir / "v.mha", "ObjectType = Image\nNDims = 3\nDimSize = 3 2 2\nElementType = MET_FANCY\nElementDataFile = LOCAL\n", le);
  EXPECT_THROW(io::read_volume(dir / "v.mha"), InvalidInput);
}

// ---------------------------------------------------------------- NIfTI

/// Minimal NIfTI-1 header (little endian) for a 3-D volume.
std::vector<std::uint8_t> nifti_header(int nx, int ny, int nz, short datatype, short bitpix) {
  std::vector<std::uint8_t> h(352, 0);
  auto put_i32 = [&](std::size_t o, std::int32_t v) { std::memcpy(&h[o], &v, 4); };
  auto put_i16 = [&](std::size_t o, std::int16_t v) { std::memcpy(&h[o], &v, 2); };
  auto put_f = [&](std::size_t o, float v) { std::memcpy(&h[o], &v, 4); };
  put_i32(0, 348);
  put_i16(40, 3);
  put_i16(42, static_cast<std::int16_t>(nx));
  put_i16(44, static_cast<std::int16_t>(ny));
  put_i16(46, static_cast<std::int16_t>(nz));
  put_i16(48, 1);
  put_i16(70, datatype);
  put_i16(72, bitpix);
  put_f(76, 1.0f);
  put_f(80, 0.8f);
  put_f(84, 0.9f);
  put_f(88, 2.5f);
  put_f(108, 352.0f);
  h[123] = 2;  // mm
  std::memcpy(&h[344], "n+1", 4);
  return h;
}

TEST(ReadNifti, SformQformScaleAndGzip) {
  const fs::path dir = test::scratch_dir();
  auto h = nifti_header(2, 3, 2, 512, 16);  // uint16
  auto put_f = [&](std::size_t o, float v) { std::memcpy(&h[o], &v, 4); };
  auto put_i16 = [&](std::size_t o, std::int16_t v) { std::memcpy(&h[o], &v, 2); };
  put_f(112, 2.0f);     // scl_slope
  put_f(116, -2048.f);  // scl_inter
  put_i16(254, 1);      // sform_code
  // sform (RAS): i -> (-0.8,0,0), j -> (0,-0.9,0), k -> (0,0,2.5), origin (10,20,-30)
  const float srow[3][4] = {{-0.8f, 0, 0, 10}, {0, -0.9f, 0, 20}, {0, 0, 2.5f, -30}};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) put_f(280 + 16 * r + 4 * c, srow[r][c]);
  std::vector<std::uint8_t> data;
  for (int s = 0; s < 12; ++s) {
    const auto v = static_cast<std::uint16_t>(100 * s);
    data.push_back(static_cast<std::uint8_t>(v & 0xff));
    data.push_back(static_cast<std::uint8_t>(v >> 8));
  }
  std::vector<std::uint8_t> file = h;
  file.insert(file.end(), data.begin(), data.end());
  write_text_and_bytes(dir / "s.nii", "", file);
  write_text_and_bytes(dir / "s.nii.gz", "", gzip_bytes(file));
  const auto r = io::read_volume(dir / "s.nii");
  const auto rz = io::read_volume(dir / "s.nii.gz");
  EXPECT_EQ(r.report.format, "nifti");
  for (int s = 0; s < 12; ++s) EXPECT_FLOAT_EQ(r.volume.values[s], 200.f * s - 2048.f);
  EXPECT_EQ(r.volume.values, rz.volume.values);
  EXPECT_EQ(r.volume.unit, ValueUnit::hounsfield);  // -2048 after scaling: air/padding present
  const Grid& g = r.volume.grid;
  // RAS (-0.8,0,0) is LPS (+0.8,0,0): axes identity in LPS.
  EXPECT_TRUE(g.axes.isApprox(Eigen::Matrix3d::Identity()));
  EXPECT_NEAR(g.spacing_x_mm, 0.8, 1e-6);
  EXPECT_NEAR(g.spacing_y_mm, 0.9, 1e-6);
  EXPECT_NEAR(g.slice_z_mm[1], 2.5, 1e-6);
  EXPECT_TRUE(g.origin_lps_mm.isApprox(Eigen::Vector3d(-10, -20, -30)));

  // qform only: quaternion (b,c,d) = (0,0,1) is a 180 deg rotation about z: RAS i -> (-1,0,0),
  // j -> (0,-1,0); with qfac = -1 the k axis flips to (0,0,-1).
  put_i16(254, 0);
  put_i16(252, 1);
  put_f(256, 0);
  put_f(260, 0);
  put_f(264, 1);
  put_f(268, 5);
  put_f(272, 6);
  put_f(276, 7);
  put_f(76, -1.0f);
  file = h;
  file.insert(file.end(), data.begin(), data.end());
  write_text_and_bytes(dir / "q.nii", "", file);
  const auto q = io::read_volume(dir / "q.nii");
  EXPECT_TRUE(q.volume.grid.axes.col(0).isApprox(Eigen::Vector3d(1, 0, 0), 1e-6));  // LPS
  EXPECT_TRUE(q.volume.grid.axes.col(1).isApprox(Eigen::Vector3d(0, 1, 0), 1e-6));
  EXPECT_TRUE(q.volume.grid.axes.col(2).isApprox(Eigen::Vector3d(0, 0, -1), 1e-6));
  EXPECT_TRUE(q.volume.grid.origin_lps_mm.isApprox(Eigen::Vector3d(-5, -6, 7)));

  file.pop_back();
  write_text_and_bytes(dir / "short.nii", "", file);
  EXPECT_THROW(io::read_volume(dir / "short.nii"), InvalidInput);
  auto h4 = h;
  const std::int16_t four = 4, two = 2;
  std::memcpy(&h4[40], &four, 2);
  std::memcpy(&h4[48], &two, 2);
  write_text_and_bytes(dir / "4d.nii", "", h4);
  EXPECT_THROW(io::read_volume(dir / "4d.nii"), InvalidInput);
}

TEST(RealData, NiftiSegmentationMatchesNrrdOnDicomGrid) {
  CTMESH_REQUIRE_SHARED_DATA("totalseg_abdomen_dicom/reference_seg.nii.gz");
  CTMESH_REQUIRE_SHARED_DATA("totalseg_abdomen_dicom/reference_seg.nrrd");
  const auto ni = io::read_volume(test::shared_data_dir() / "totalseg_abdomen_dicom/reference_seg.nii.gz");
  const auto nr = io::read_volume(test::shared_data_dir() / "totalseg_abdomen_dicom/reference_seg.nrrd");
  ASSERT_EQ(ni.volume.grid.voxel_count(), nr.volume.grid.voxel_count());
  // Same labels at the same LPS positions (the NRRD differs only by axis flips).
  const Grid& a = nr.volume.grid;
  const Grid& b = ni.volume.grid;
  std::size_t compared = 0, labelled = 0;
  for (int k = 0; k < a.nz; k += 3)
    for (int j = 0; j < a.ny; j += 7)
      for (int i = 0; i < a.nx; i += 7) {
        const Eigen::Vector3d g = b.to_grid(a.to_lps(a.grid_mm(i, j, k)));
        const int bi = static_cast<int>(std::lround(g.x() / b.spacing_x_mm));
        const int bj = static_cast<int>(std::lround(g.y() / b.spacing_y_mm));
        const int bk = static_cast<int>(std::lround(g.z() / b.mean_slice_step_mm()));
        ASSERT_TRUE(bi >= 0 && bi < b.nx && bj >= 0 && bj < b.ny && bk >= 0 && bk < b.nz) << i << " " << j << " " << k;
        ASSERT_NEAR(g.x(), bi * b.spacing_x_mm, 1e-3);
        ASSERT_EQ(nr.volume.at(i, j, k), ni.volume.at(bi, bj, bk)) << i << " " << j << " " << k;
        ++compared;
        labelled += nr.volume.at(i, j, k) != 0;
      }
  EXPECT_GT(compared, 1000u);
  EXPECT_GT(labelled, 100u);
  EXPECT_EQ(nr.volume.unit, ValueUnit::raw);
}

// ---------------------------------------------------------------- image stacks

TEST(ReadImageStack, FolderAndGlobOf16BitPngInNaturalOrder) {
  const fs::path dir = test::scratch_dir();
  fs::create_directories(dir / "stack");
  for (int k = 0; k < 11; ++k) {
    cv::Mat m(3, 4, CV_16U);
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 4; ++i) m.at<std::uint16_t>(j, i) = static_cast<std::uint16_t>(1000 * k + 10 * j + i);
    cv::imwrite((dir / "stack" / ("s" + std::to_string(k) + ".png")).string(), m);  // s10 after s9
  }
  write_text_and_bytes(dir / "stack" / "notes.txt", "not an image");
  io::ReadVolumeParams p;
  p.stack_spacing_mm = {0.5, 0.5, 1.25};
  p.stack_spacing_given = true;
  p.stack_rescale_slope = 1.0;
  p.stack_rescale_intercept = -1024.0;
  p.stack_rescale_to_hu = true;
  const auto r = io::read_volume(dir / "stack", p);
  EXPECT_EQ(r.report.format, "image-stack");
  EXPECT_EQ(r.report.stored_type, "uint16");
  EXPECT_EQ(r.volume.grid.nz, 11);
  EXPECT_DOUBLE_EQ(r.volume.grid.slice_z_mm[10], 12.5);
  EXPECT_EQ(r.volume.unit, ValueUnit::hounsfield);
  for (int k = 0; k < 11; ++k) EXPECT_EQ(r.volume.at(3, 2, k), 1000 * k + 23 - 1024) << k;
  const auto g = io::read_volume(dir / "stack" / "s1*.png");  // s1, s10
  EXPECT_EQ(g.volume.grid.nz, 2);
  EXPECT_EQ(g.volume.at(0, 0, 1), 10000);
  EXPECT_EQ(g.volume.unit, ValueUnit::raw);
}

TEST(ReadImageStack, BadFolders) {
  const fs::path dir = test::scratch_dir();
  fs::create_directories(dir / "empty");
  expect_invalid(dir / "empty", "empty folder");
  fs::create_directories(dir / "text");
  write_text_and_bytes(dir / "text" / "a.txt", "hello");
  write_text_and_bytes(dir / "text" / "b.txt", "world");
  expect_invalid(dir / "text", "neither DICOM slices nor PNG/TIFF images");
  fs::create_directories(dir / "mixed");
  cv::imwrite((dir / "mixed" / "a.png").string(), cv::Mat(3, 4, CV_8U, cv::Scalar(1)));
  cv::imwrite((dir / "mixed" / "b.png").string(), cv::Mat(4, 4, CV_8U, cv::Scalar(1)));
  expect_invalid(dir / "mixed", "mixed sizes");
  fs::create_directories(dir / "fake");
  write_text_and_bytes(dir / "fake" / "a.png", "not really a png");
  expect_invalid(dir / "fake", "not a PNG or TIFF image");
  expect_invalid(dir / "nomatch_*.png", "no files match");
}

// ---------------------------------------------------------------- DICOM

const char* kUncompressed = "totalseg_abdomen_dicom/dicom_uncompressed";
const char* kJ2k = "totalseg_abdomen_dicom/dicom_j2k";

void expect_totalseg(const io::ReadVolumeResult& r) {
  const Grid& g = r.volume.grid;
  EXPECT_EQ(r.report.format, "dicom");
  EXPECT_EQ(r.report.files_read, 20u);
  EXPECT_EQ(g.nx, 512);
  EXPECT_EQ(g.ny, 512);
  ASSERT_EQ(g.nz, 20);
  EXPECT_DOUBLE_EQ(g.spacing_x_mm, 0.9765625);
  EXPECT_DOUBLE_EQ(g.spacing_y_mm, 0.9765625);
  for (int k = 0; k < 20; ++k) EXPECT_NEAR(g.slice_z_mm[k], 2.0 * k, 1e-6);  // from positions, not SliceThickness 3.0
  EXPECT_NEAR(g.origin_lps_mm.x(), -249.51, 0.006);
  EXPECT_NEAR(g.origin_lps_mm.y(), -437.51, 0.006);
  EXPECT_NEAR(g.origin_lps_mm.z(), -804.5, 1e-6);
  EXPECT_TRUE(g.axes.isApprox(Eigen::Matrix3d::Identity()));
  EXPECT_EQ(r.volume.unit, ValueUnit::hounsfield);
  EXPECT_EQ(r.report.gantry_tilt_deg, 0.0);
  float lo = 1e9f, hi = -1e9f;
  for (float v : r.volume.values) lo = std::min(lo, v), hi = std::max(hi, v);
  EXPECT_EQ(lo, -1024.0f);
  EXPECT_EQ(hi, 1839.0f);
}

TEST(RealData, DicomUncompressedAndJ2kAgree) {
  CTMESH_REQUIRE_SHARED_DATA(kUncompressed);
  CTMESH_REQUIRE_SHARED_DATA(kJ2k);
  const auto u = io::read_volume(test::shared_data_dir() / kUncompressed);
  const auto j = io::read_volume(test::shared_data_dir() / kJ2k);
  expect_totalseg(u);
  expect_totalseg(j);
  EXPECT_NE(j.report.encoding.find("1.2.840.10008.1.2.4.90"), std::string::npos) << j.report.encoding;
  EXPECT_EQ(u.volume.values, j.volume.values);
}

/// Copies the uncompressed series into `dir`, editing slices with `edit(k, dataset)` (k = file order).
std::vector<fs::path> copy_series(const fs::path& dir, const std::function<bool(int, gdcm::DataSet&)>& edit) {
  std::vector<fs::path> in;
  for (const auto& e : fs::directory_iterator(test::shared_data_dir() / kUncompressed)) in.push_back(e.path());
  std::sort(in.begin(), in.end());
  std::vector<fs::path> out;
  for (std::size_t k = 0; k < in.size(); ++k) {
    gdcm::Reader r;
    r.SetFileName(in[k].c_str());
    EXPECT_TRUE(r.Read());
    if (!edit(static_cast<int>(k), r.GetFile().GetDataSet())) continue;
    gdcm::Writer w;
    w.SetFile(r.GetFile());
    // reversed names: the reader must sort by position, not by name
    const fs::path p = dir / ("z" + std::to_string(100 - k) + ".dcm");
    w.SetFileName(p.c_str());
    EXPECT_TRUE(w.Write());
    out.push_back(p);
  }
  return out;
}

std::vector<double> get_ds(const gdcm::DataSet& ds, std::uint16_t g, std::uint16_t e) {
  const auto* bv = ds.GetDataElement(gdcm::Tag(g, e)).GetByteValue();
  std::string s(bv->GetPointer(), bv->GetLength());
  std::vector<double> v;
  std::stringstream in(s);
  std::string part;
  while (std::getline(in, part, '\\')) v.push_back(std::stod(part));
  return v;
}

void set_ds(gdcm::DataSet& ds, std::uint16_t g, std::uint16_t e, const std::string& value) {
  std::string v = value;
  if (v.size() % 2) v += ' ';
  gdcm::DataElement de(gdcm::Tag(g, e));
  de.SetVR(gdcm::VR::DS);
  de.SetByteValue(v.data(), static_cast<std::uint32_t>(v.size()));
  ds.Replace(de);
}

TEST(ReadDicom, UnevenStepsAreKeptAsTruePositions) {
  CTMESH_REQUIRE_SHARED_DATA(kUncompressed);
  const fs::path dir = test::scratch_dir();
  // drop the slice at z = -794.5 (the 6th from the bottom): steps 2,2,2,2,4,2,...
  copy_series(dir, [](int, gdcm::DataSet& ds) { return std::abs(get_ds(ds, 0x20, 0x32)[2] + 794.5) > 1e-6; });
  const auto r = io::read_volume(dir);
  ASSERT_EQ(r.volume.grid.nz, 19);
  EXPECT_NEAR(r.volume.grid.slice_z_mm[4], 8.0, 1e-6);
  EXPECT_NEAR(r.volume.grid.slice_z_mm[5], 12.0, 1e-6);
  EXPECT_NEAR(r.volume.grid.slice_z_mm[18], 38.0, 1e-6);
  bool warned = false;
  for (const auto& w : r.report.warnings) warned |= w.find("uneven slice spacing") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(ReadDicom, GantryTiltIsResampledByInPlaneShift) {
  CTMESH_REQUIRE_SHARED_DATA(kUncompressed);
  const auto ref = io::read_volume(test::shared_data_dir() / kUncompressed);
  const fs::path dir = test::scratch_dir();
  // Shift every slice by exactly one pixel per 2 mm step along the row direction (x):
  // slice at z0 + 2k has its first pixel at x0 + k*dx, so output (i,j,k) = original (i-k, j, k).
  copy_series(dir, [](int, gdcm::DataSet& ds) {
    auto ipp = get_ds(ds, 0x20, 0x32);
    const double k = (ipp[2] + 804.5) / 2.0;
    std::ostringstream s;
    s.precision(12);
    s << ipp[0] + k * 0.9765625 << "\\" << ipp[1] << "\\" << ipp[2];
    set_ds(ds, 0x20, 0x32, s.str());
    return true;
  });
  const auto r = io::read_volume(dir);
  EXPECT_TRUE(r.report.tilt_resampled);
  EXPECT_NEAR(r.report.gantry_tilt_deg, std::atan(0.9765625 / 2.0) * 180.0 / M_PI, 1e-3);
  const Grid& g = r.volume.grid;
  ASSERT_EQ(g.nz, 20);
  EXPECT_TRUE(g.axes.isApprox(Eigen::Matrix3d::Identity()));
  for (int k : {0, 7, 19})
    for (int j = 100; j < 400; j += 37)
      for (int i = 30; i < 500; i += 41) ASSERT_FLOAT_EQ(r.volume.at(i, j, k), ref.volume.at(i - k, j, k)) << i << " " << j << " " << k;
  // pixels shifted in from outside the scan take the minimum
  EXPECT_EQ(r.volume.at(0, 300, 19), -1024.0f);
}

TEST(ReadDicom, MixedSizesAndDuplicatesAreRefused) {
  CTMESH_REQUIRE_SHARED_DATA(kUncompressed);
  const fs::path dir = test::scratch_dir();
  fs::create_directories(dir / "dup");
  copy_series(dir / "dup", [](int k, gdcm::DataSet& ds) {
    if (k == 3) set_ds(ds, 0x20, 0x32, "-249.51\\-437.51\\-804.5");  // same as the lowest slice
    return true;
  });
  expect_invalid(dir / "dup", "same position");
  fs::create_directories(dir / "sizes");
  copy_series(dir / "sizes", [](int k, gdcm::DataSet& ds) {
    if (k == 5) {
      gdcm::DataElement de(gdcm::Tag(0x28, 0x10));
      de.SetVR(gdcm::VR::US);
      const std::uint16_t rows = 256;
      de.SetByteValue(reinterpret_cast<const char*>(&rows), 2);
      ds.Replace(de);
    }
    return true;
  });
  expect_invalid(dir / "sizes", "mixed sizes");
  // A slice whose pixel data is cut short.
  fs::create_directories(dir / "cut");
  const auto files = copy_series(dir / "cut", [](int, gdcm::DataSet&) { return true; });
  fs::resize_file(files[4], fs::file_size(files[4]) - 100000);
  EXPECT_THROW(io::read_volume(dir / "cut"), InvalidInput);
}

// ---------------------------------------------------------------- CLI

TEST(CliInfo, PrintsGeometryAndJson) {
  if (!fs::exists(test::ctmesh_exe())) GTEST_SKIP() << "ctmesh executable not built";
  const fs::path dir = test::scratch_dir();
  const Volume v = test_volume();
  io::write_nrrd(v, dir / "v.nrrd");
  std::string out;
  ASSERT_EQ(test::run_command(test::ctmesh_exe().string() + " info " + (dir / "v.nrrd").string(), &out), 0) << out;
  EXPECT_NE(out.find("5 x 4 x 6"), std::string::npos) << out;
  EXPECT_NE(out.find("uneven"), std::string::npos) << out;
  EXPECT_NE(out.find("histogram"), std::string::npos) << out;
  ASSERT_EQ(test::run_command(test::ctmesh_exe().string() + " info --json --report " + (dir / "r.json").string() + " " +
                                  (dir / "v.nrrd").string() + " 2>/dev/null",
                              &out),
            0);
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j["volume"]["dimensions"], nlohmann::json({5, 4, 6}));
  EXPECT_EQ(j["volume"]["unit"], "HU");
  EXPECT_EQ(j["read"]["format"], "nrrd");
  EXPECT_EQ(j["volume"]["slices"]["z_mm"].size(), 6u);
  std::size_t total = 0;
  for (const auto& c : j["volume"]["histogram"]["counts"]) total += c.get<std::size_t>();
  EXPECT_EQ(total, v.values.size());
  EXPECT_TRUE(fs::exists(dir / "r.json"));
}

TEST(CliInfo, BadInputsExitTwoWithOneLineAndNoReport) {
  if (!fs::exists(test::ctmesh_exe())) GTEST_SKIP() << "ctmesh executable not built";
  const fs::path dir = test::scratch_dir();
  const std::string h = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n";
  write_text_and_bytes(dir / "trunc.nrrd", h, std::vector<std::uint8_t>(5, 1));
  write_text_and_bytes(dir / "long.nrrd", h, std::vector<std::uint8_t>(12, 1));
  write_text_and_bytes(dir / "huge.nrrd", "NRRD0004\ntype: float\ndimension: 3\nsizes: 4096 4096 4096\nendian: little\nencoding: raw\n\n");
  write_text_and_bytes(dir / "garbage.nrrd", "NRRD0004\nthis is not a header\n\n");
  write_text_and_bytes(dir / "random.bin", std::string(1000, 'x'));
  write_text_and_bytes(dir / "empty.nii", "");
  fs::create_directories(dir / "emptydir");
  fs::create_directories(dir / "txtdir");
  write_text_and_bytes(dir / "txtdir" / "a.txt", "abc");
  std::vector<std::uint8_t> fb(8 * 4, 0);
  const float nan = std::nanf("");
  std::memcpy(fb.data() + 4, &nan, 4);
  write_text_and_bytes(dir / "nan.nrrd", "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: raw\n\n", fb);
  write_text_and_bytes(dir / "type.nrrd", "NRRD0004\ntype: quaternion\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n");
  write_text_and_bytes(dir / "enc.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: bzip2\n\n");
  write_text_and_bytes(dir / "det.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: gone.raw\n");
  write_text_and_bytes(dir / "trunc.mha", "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n",
                       std::vector<std::uint8_t>(3, 0));
  auto nii = nifti_header(2, 2, 2, 2, 8);
  nii.resize(352 + 5);
  write_text_and_bytes(dir / "trunc.nii", "", nii);
  write_text_and_bytes(dir / "binary.nrrd", "NRRD0004\n" + std::string(3u << 20, 'x'));  // no newline: not a header
  fs::create_directories(dir / "mixed");
  cv::imwrite((dir / "mixed" / "a.png").string(), cv::Mat(3, 4, CV_8U, cv::Scalar(1)));
  cv::imwrite((dir / "mixed" / "b.png").string(), cv::Mat(4, 4, CV_8U, cv::Scalar(1)));
  for (const char* name : {"trunc.nrrd", "long.nrrd", "huge.nrrd", "garbage.nrrd", "random.bin", "empty.nii", "emptydir",
                           "txtdir", "missing.nrrd", "nan.nrrd", "type.nrrd", "enc.nrrd", "det.nhdr", "trunc.mha",
                           "trunc.nii", "binary.nrrd", "mixed"}) {
    std::string out;
    const fs::path report = dir / (std::string(name) + ".json");
    const int rc = test::run_command(test::ctmesh_exe().string() + " info --max-memory 1024 --report " + report.string() +
                                         " " + (dir / name).string(),
                                     &out);
    EXPECT_EQ(rc, 2) << name << ": " << out;
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << name << ": " << out;
    EXPECT_NE(out.find(name), std::string::npos) << out;
    EXPECT_FALSE(fs::exists(report)) << name;
  }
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

namespace ctmesh {
namespace {

// lidc2: the MetaImage original and its NRRD copy agree voxel for voxel and in geometry.
TEST(RealData, Lidc2MetaImageMatchesNrrd) {
  CTMESH_REQUIRE_SHARED_DATA("lidc2_chest/LIDC2.mha");
  CTMESH_REQUIRE_SHARED_DATA("lidc2_chest/lidc2.nrrd");
  const auto m = io::read_volume(test::shared_data_dir() / "lidc2_chest/LIDC2.mha");
  const auto n = io::read_volume(test::shared_data_dir() / "lidc2_chest/lidc2.nrrd");
  EXPECT_EQ(m.report.format, "metaimage");
  EXPECT_EQ(m.volume.grid.nx, 256);
  EXPECT_EQ(m.volume.grid.ny, 256);
  EXPECT_EQ(m.volume.grid.nz, 133);
  expect_same_grid(m.volume.grid, n.volume.grid, 1e-9);
  EXPECT_NEAR(m.volume.grid.spacing_x_mm, 1.40625, 1e-9);
  EXPECT_NEAR(m.volume.grid.mean_slice_step_mm(), 2.5, 1e-9);
  EXPECT_TRUE(m.volume.grid.axes.col(2).isApprox(Eigen::Vector3d(0, 0, -1), 1e-9));  // k runs head to feet
  EXPECT_NEAR(m.volume.grid.origin_lps_mm.y(), 360.0, 1e-9);
  EXPECT_EQ(m.volume.values, n.volume.values);
  EXPECT_EQ(m.volume.unit, ValueUnit::raw);
  EXPECT_EQ(n.volume.unit, ValueUnit::raw);
}

}  // namespace
}  // namespace ctmesh
