// Reader bugs found while hardening (issue #8) that the fuzz targets cannot reach, because
// their inputs always have the expected file names (fuzz::lay_out()).

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <fstream>
#include <vector>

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

}  // namespace
}  // namespace ctmesh
