// Resource limits (issue #8): every header that announces sizes is checked against the
// memory budget (core/memory.h) and against the file size before anything is allocated,
// and the refusal says how much the input would need. The CLI sets the budget with the
// global --max-memory option of every command.

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/errors.h"
#include "core/memory.h"
#include "io/read_volume.h"
#include "meshio/read_mesh.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

namespace fs = std::filesystem;

void write(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

/// Restores the default budget after each test.
class Budget : public ::testing::Test {
 protected:
  void TearDown() override { set_memory_budget_bytes(0); }
};

/// Expects InvalidInput whose message contains every part.
template <typename F>
void expect_refused(F&& read, std::initializer_list<const char*> parts) {
  try {
    read();
    ADD_FAILURE() << "read without an error";
  } catch (const InvalidInput& e) {
    const std::string msg = e.what();
    for (const char* p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
  }
}

std::string le16(std::uint16_t v) { return {static_cast<char>(v & 0xff), static_cast<char>(v >> 8)}; }
std::string le32(std::uint32_t v) { return le16(static_cast<std::uint16_t>(v & 0xffff)) + le16(static_cast<std::uint16_t>(v >> 16)); }

/// One explicit-VR little-endian DICOM element (short form; OB/OW with the long form).
std::string element(std::uint16_t g, std::uint16_t e, const char* vr, std::string value) {
  if (value.size() % 2) value += (std::strcmp(vr, "UI") == 0 ? '\0' : ' ');
  const bool long_form = std::strcmp(vr, "OB") == 0 || std::strcmp(vr, "OW") == 0;
  return le16(g) + le16(e) + vr + (long_form ? std::string(2, '\0') + le32(static_cast<std::uint32_t>(value.size()))
                                             : le16(static_cast<std::uint16_t>(value.size()))) + value;
}

/// A CT slice of rows x cols 16-bit pixels whose pixel data holds only `pixel_bytes` bytes.
std::string dicom_slice(std::uint16_t rows, std::uint16_t cols, std::size_t pixel_bytes) {
  const std::string meta_body = element(2, 1, "OB", std::string("\0\1", 2)) + element(2, 2, "UI", "1.2.840.10008.5.1.4.1.1.2") +
                                element(2, 3, "UI", "1.2.3.4") + element(2, 0x10, "UI", "1.2.840.10008.1.2.1");
  const std::string meta = element(2, 0, "UL", le32(static_cast<std::uint32_t>(meta_body.size()))) + meta_body;
  const std::string ds = element(8, 0x16, "UI", "1.2.840.10008.5.1.4.1.1.2") + element(8, 0x60, "CS", "CT") +
                         element(0x20, 0x32, "DS", "0\\0\\0") + element(0x20, 0x37, "DS", "1\\0\\0\\0\\1\\0") +
                         element(0x28, 2, "US", le16(1)) + element(0x28, 4, "CS", "MONOCHROME2") +
                         element(0x28, 0x10, "US", le16(rows)) + element(0x28, 0x11, "US", le16(cols)) +
                         element(0x28, 0x30, "DS", "0.5\\0.5") + element(0x28, 0x100, "US", le16(16)) +
                         element(0x28, 0x101, "US", le16(12)) + element(0x28, 0x103, "US", le16(0)) +
                         element(0x28, 0x1052, "DS", "-1024") + element(0x28, 0x1053, "DS", "1") +
                         element(0x7fe0, 0x10, "OW", std::string(pixel_bytes, '\0'));
  return std::string(128, '\0') + "DICM" + meta + ds;
}

TEST_F(Budget, DefaultIsThreeQuartersOfPhysicalMemoryAndZeroRestoresIt) {
  const std::size_t phys = physical_memory_bytes();
  set_memory_budget_bytes(0);
  EXPECT_EQ(memory_budget_bytes(), phys ? phys / 4 * 3 : std::size_t{8} << 30);
  set_memory_budget_bytes(std::size_t{5} << 20);
  EXPECT_EQ(memory_budget_bytes(), std::size_t{5} << 20);
  expect_refused([] { check_allocation(std::size_t{6} << 20, "x"); }, {"x: needs 6 MiB", "memory budget of 5 MiB"});
  expect_refused([] { check_allocation(saturating_mul(SIZE_MAX / 2, 3), "y"); }, {"more than 2^64 bytes"});
}

TEST_F(Budget, VolumeHeadersAreRefusedBeforeAllocationWithTheNeededSize) {
  const fs::path dir = test::scratch_dir();
  set_memory_budget_bytes(std::size_t{64} << 20);
  // 2000 x 2000 x 100 samples: 4e8 floats + 1 byte each in the file = 1907 MiB.
  write(dir / "a.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2000 2000 100\nencoding: raw\n\n");
  expect_refused([&] { io::read_volume(dir / "a.nrrd"); }, {"a.nrrd", "2000x2000x100", "needs 1907 MiB", "budget of 64 MiB"});
  write(dir / "b.mha", "ObjectType = Image\nNDims = 3\nDimSize = 2000 2000 100\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n");
  expect_refused([&] { io::read_volume(dir / "b.mha"); }, {"b.mha", "needs 1907 MiB", "budget of 64 MiB"});
  std::string nii(352, '\0');
  const std::int32_t hdr = 348;
  const std::int16_t dims[4] = {3, 2000, 2000, 100}, type[2] = {2, 8};
  const float vox = 352.0f;
  std::memcpy(&nii[0], &hdr, 4);
  std::memcpy(&nii[40], dims, 8);
  std::memcpy(&nii[70], type, 4);
  std::memcpy(&nii[108], &vox, 4);
  std::memcpy(&nii[344], "n+1", 4);
  write(dir / "c.nii", nii);
  // NIfTI stores no extra byte per sample beyond the floats: 4e8 * 4 bytes = 1525 MiB.
  expect_refused([&] { io::read_volume(dir / "c.nii"); }, {"c.nii", "needs 1525 MiB", "budget of 64 MiB"});
  // A DICOM slice of 4096 x 4096 pixels: decoded floats + buffers need 192 MiB.
  fs::create_directories(dir / "dcm");
  write(dir / "dcm" / "s.dcm", dicom_slice(4096, 4096, 64));
  expect_refused([&] { io::read_volume(dir / "dcm"); }, {"needs 192 MiB", "budget of 64 MiB"});
}

TEST_F(Budget, SizesBeyondTheFileAreRefusedUnderTheDefaultBudget) {
  const fs::path dir = test::scratch_dir();
  // The default budget (75 % of RAM) admits these sizes; the file size does not.
  write(dir / "gz.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1000 1000 100\nencoding: gzip\n\n" + std::string(40, 'x'));
  expect_refused([&] { io::read_volume(dir / "gz.nrrd"); }, {"gz.nrrd", "40 compressed bytes", "truncated"});
  write(dir / "t.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1000 1000 100\nencoding: ascii\n\n1 2 3\n");
  expect_refused([&] { io::read_volume(dir / "t.nrrd"); }, {"t.nrrd", "too few for the 100000000 samples"});
  fs::create_directories(dir / "dcm");
  write(dir / "dcm" / "s.dcm", dicom_slice(512, 512, 64));
  expect_refused([&] { io::read_volume(dir / "dcm"); }, {"s.dcm", "pixel data is truncated"});
  // PNG announcing 20000 x 20000 16-bit grey pixels (800 MB decoded) in a few bytes.
  std::string png = std::string("\x89PNG\r\n\x1a\n", 8) + std::string("\0\0\0\x0dIHDR", 8);
  png += std::string("\0\0\x4e\x20\0\0\x4e\x20\x10\0\0\0\0", 13) + std::string(4, '\0') + std::string("\0\0\0\0IEND", 8);
  write(dir / "p.png", png);
  expect_refused([&] { io::read_volume(dir / "p.png"); }, {"p.png", "20000x20000", "cannot fit in"});
}

TEST_F(Budget, MeshCountsAreCheckedAgainstTheFileAndTheBudget) {
  const fs::path dir = test::scratch_dir();
  write(dir / "a.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\n"
                       "property float z\nend_header\n" + std::string(24, '\0'));
  expect_refused([&] { meshio::read_mesh(dir / "a.ply"); }, {"a.ply", "count 1000000000", "does not fit in the file"});
  write(dir / "a.off", "OFF\n100000000 1 0\n0 0 0\n");
  expect_refused([&] { meshio::read_mesh(dir / "a.off"); }, {"a.off", "do not fit the file size"});
  // A binary STL of 20000 triangles (1 MB) under a 256 KiB budget: refused before reading.
  std::string stl(80, ' ');
  stl += le32(20000) + std::string(50 * 20000, '\0');
  write(dir / "a.stl", stl);
  set_memory_budget_bytes(std::size_t{256} << 10);
  expect_refused([&] { meshio::read_mesh(dir / "a.stl"); }, {"a.stl", "needs 977 KiB", "memory budget of 256 KiB"});
}

TEST_F(Budget, MaxMemoryIsAGlobalOptionOfEveryCommand) {
  if (!fs::exists(test::ctmesh_exe())) GTEST_SKIP() << "ctmesh executable not built";
  const fs::path dir = test::scratch_dir();
  write(dir / "a.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2000 2000 100\nencoding: raw\n\n");
  const std::string exe = test::ctmesh_exe().string();
  for (const std::string& cmd : {exe + " --max-memory 100 info " + (dir / "a.nrrd").string(),
                                 exe + " info " + (dir / "a.nrrd").string() + " --max-memory 100",
                                 exe + " mc " + (dir / "a.nrrd").string() + " -t 1 -o " + (dir / "m.stl").string() +
                                     " --max-memory 100"}) {
    std::string out;
    EXPECT_EQ(test::run_command(cmd, &out), 2) << cmd << "\n" << out;
    EXPECT_NE(out.find("needs 1907 MiB, more than the memory budget of 100 MiB"), std::string::npos) << cmd << "\n" << out;
  }
  std::string out;
  EXPECT_EQ(test::run_command(exe + " check " + (dir / "none.stl").string() + " --max-memory 1", &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " info " + (dir / "a.nrrd").string() + " --max-memory -5", &out), 2) << out;
  EXPECT_FALSE(fs::exists(dir / "m.stl"));
}

}  // namespace
}  // namespace ctmesh
