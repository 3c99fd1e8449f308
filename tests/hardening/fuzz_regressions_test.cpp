// Every input kept in tests/fuzz_regressions/<target>/ (crashes, hangs and other findings
// of the fuzz targets in fuzz/) is fed to its reader through the normal API, laid out
// exactly as the fuzz target does (fuzz::lay_out()). The reader must succeed or throw
// InvalidInput; a crash, an abort or any other exception fails the test. The readers run
// with the default memory budget here, so the size checks against the file must refuse
// over-large headers before anything is allocated.

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <string>
#include <vector>

#include "fuzz/fuzz_common.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

namespace fs = std::filesystem;

const fs::path kRegressions = CTMESH_FUZZ_REGRESSIONS_DIR;

std::vector<fs::path> inputs_of(const std::string& target) {
  std::vector<fs::path> out;
  std::error_code ec;
  for (fs::directory_iterator it(kRegressions / target, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file() && it->path().filename() != "README.md") out.push_back(it->path());
  std::sort(out.begin(), out.end());
  return out;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The targets that have kept inputs (a reader without findings has no folder; instantiating
// it would only produce a skip that can never fail).
std::vector<std::string> targets_with_inputs() {
  std::vector<std::string> out;
  for (const auto& t : fuzz::targets())
    if (!inputs_of(t).empty()) out.push_back(t);
  return out;
}

class FuzzRegressions : public ::testing::TestWithParam<std::string> {};

TEST_P(FuzzRegressions, EveryKeptInputEndsInSuccessOrInvalidInput) {
  const std::string target = GetParam();
  const auto inputs = inputs_of(target);
  ASSERT_FALSE(inputs.empty()) << "no regression inputs for " << target;
  for (const auto& input : inputs) {
    SCOPED_TRACE(input.filename().string());
    const fs::path dir = test::scratch_dir() / input.filename();
    fs::create_directories(dir);
    const fs::path path = fuzz::lay_out(target, slurp(input), dir);
    std::string why;
    EXPECT_NO_THROW(why = fuzz::read_with(target, path));
    std::cout << "  " << target << "/" << input.filename().string() << ": "
              << (why.empty() ? std::string("read") : "InvalidInput: " + why) << "\n";
    fs::remove_all(dir);
  }
}

INSTANTIATE_TEST_SUITE_P(Readers, FuzzRegressions, ::testing::ValuesIn(targets_with_inputs()),
                         [](const auto& info) { return info.param; });

TEST(FuzzRegressions, EveryFolderNamesAFuzzTarget) {
  std::error_code ec;
  for (fs::directory_iterator it(kRegressions, ec), end; !ec && it != end; it.increment(ec)) {
    if (!it->is_directory()) continue;
    const std::string name = it->path().filename().string();
    EXPECT_NE(std::find(fuzz::targets().begin(), fuzz::targets().end(), name), fuzz::targets().end())
        << "tests/fuzz_regressions/" << name << " is not a fuzz target";
  }
}

}  // namespace
}  // namespace ctmesh
