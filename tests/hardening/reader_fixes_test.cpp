// Reader bugs found while hardening (issue #8) that the fuzz targets cannot reach, because
// their inputs always have the expected file names (fuzz::lay_out()).

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <array>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <vector>

#include "core/errors.h"
#include "core/memory.h"
#include "io/read_volume.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

namespace fs = std::filesystem;

// A PNG recognised by its magic bytes but named without an extension used to throw
// std::out_of_range (the encoding was taken from the extension) instead of being read.
TEST(ReaderFixes, SingleImageWithoutExtensionIsRead) {
  const fs::path dir = test::scratch_dir();
  cv::Mat m(3, 4, CV_16U, cv::Scalar(1000));
  std::vector<std::uint8_t> png;
  ASSERT_TRUE(cv::imencode(".png", m, png));
  {
    std::ofstream out(dir / "slice", std::ios::binary);
    out.write(reinterpret_cast<const char*>(png.data()), static_cast<std::streamsize>(png.size()));
  }
  const auto r = io::read_volume(dir / "slice");
  EXPECT_EQ(r.report.format, "image-stack");
  EXPECT_EQ(r.volume.grid.nx, 4);
  EXPECT_EQ(r.volume.grid.ny, 3);
  EXPECT_EQ(r.volume.values.front(), 1000.0f);
}

/// A little-endian, uncompressed, single-strip 16-bit greyscale TIFF of `w` x `h` announced
/// pixels, holding `pixels`; its directory (IFD) is written after `padding` bytes of filler.
std::string hand_made_tiff(std::uint32_t w, std::uint32_t h, const std::vector<std::uint16_t>& pixels, std::size_t padding,
                           std::uint32_t ifd_offset_override = 0) {
  std::string b = std::string("II*\0", 4);
  auto u16 = [&b](std::uint32_t v) {
    b.push_back(static_cast<char>(v & 0xff));
    b.push_back(static_cast<char>((v >> 8) & 0xff));
  };
  auto u32 = [&](std::uint32_t v) {
    u16(v & 0xffff);
    u16(v >> 16);
  };
  const std::uint32_t data_at = 8;
  const auto data_bytes = static_cast<std::uint32_t>(2 * pixels.size());
  const auto ifd = static_cast<std::uint32_t>(data_at + data_bytes + padding);
  u32(ifd_offset_override ? ifd_offset_override : ifd);
  for (auto p : pixels) u16(p);
  b.append(padding, '\0');
  const std::vector<std::array<std::uint32_t, 3>> entries = {  // tag, type (3 SHORT, 4 LONG), value
      {256, 4, w}, {257, 4, h}, {258, 3, 16}, {259, 3, 1}, {262, 3, 1}, {273, 4, data_at},
      {277, 3, 1}, {278, 4, h}, {279, 4, data_bytes}};
  u16(static_cast<std::uint32_t>(entries.size()));
  for (const auto& e : entries) {
    u16(e[0]);
    u16(e[1]);
    u32(1);
    if (e[1] == 3) {
      u16(e[2]);
      u16(0);
    } else {
      u32(e[2]);
    }
  }
  u32(0);  // no next IFD
  return b;
}

void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string refusal(const fs::path& p) {
  try {
    io::read_volume(p);
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return "(read without an error)";
}

// The image-stack reader checked only the first 64 KiB for the TIFF directory and left
// every layout it did not know to OpenCV, which also decodes PGM, BMP, JPEG, HDR, ...:
// fuzz_image_stack found a header that made OpenCV allocate 3.7 GB.
TEST(ReaderFixes, TiffDirectoryBeyondTheFirst64KiBIsFoundAndRead) {
  const fs::path dir = test::scratch_dir();
  std::vector<std::uint16_t> px(12);
  for (std::size_t i = 0; i < px.size(); ++i) px[i] = static_cast<std::uint16_t>(100 * i);
  write_bytes(dir / "far.tif", hand_made_tiff(4, 3, px, 100000));
  const auto r = io::read_volume(dir / "far.tif");
  EXPECT_EQ(r.volume.grid.nx, 4);
  EXPECT_EQ(r.volume.grid.ny, 3);
  EXPECT_EQ(r.volume.at(3, 2, 0), 1100.0f);
}

TEST(ReaderFixes, TiffAnnouncingMoreThanTheBudgetIsRefusedBeforeDecoding) {
  const fs::path dir = test::scratch_dir();
  const std::size_t budget = memory_budget_bytes();
  set_memory_budget_bytes(std::size_t{256} << 20);
  write_bytes(dir / "huge.tif", hand_made_tiff(60000, 60000, std::vector<std::uint16_t>(12, 7), 100000));
  const std::string why = refusal(dir / "huge.tif");
  set_memory_budget_bytes(budget);
  EXPECT_NE(why.find("huge.tif"), std::string::npos) << why;
  EXPECT_NE(why.find("60000x60000"), std::string::npos) << why;
  EXPECT_NE(why.find("memory budget"), std::string::npos) << why;
}

TEST(ReaderFixes, TiffDirectoryOutsideTheFileIsRefused) {
  const fs::path dir = test::scratch_dir();
  write_bytes(dir / "lost.tif", hand_made_tiff(4, 3, std::vector<std::uint16_t>(12, 7), 0, 0x7fffff00u));
  const std::string why = refusal(dir / "lost.tif");
  EXPECT_NE(why.find("lost.tif"), std::string::npos) << why;
  EXPECT_NE(why.find("outside the file"), std::string::npos) << why;
}

TEST(ReaderFixes, OtherImageFormatsNamedPngAreRefused) {
  const fs::path dir = test::scratch_dir();
  // A binary PGM announcing 60000 x 60000 16-bit pixels, which OpenCV would allocate.
  write_bytes(dir / "slice.png", "P5\n60000 60000\n65535\n" + std::string(64, '\x01'));
  const std::string why = refusal(dir / "slice.png");
  EXPECT_NE(why.find("slice.png"), std::string::npos) << why;
  EXPECT_NE(why.find("not a PNG or TIFF image"), std::string::npos) << why;
}

}  // namespace
}  // namespace ctmesh
