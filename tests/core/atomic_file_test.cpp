#include <gtest/gtest.h>

#include <fstream>

#include "core/atomic_file.h"
#include "core/errors.h"
#include "core/memory.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

std::size_t count_files(const std::filesystem::path& dir) {
  std::size_t n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++n;
  return n;
}

TEST(AtomicFile, CommitMovesCompleteFileIntoPlace) {
  const auto dir = test::scratch_dir();
  const auto target = dir / "out.txt";
  write_file_atomically(target, [](const std::filesystem::path& tmp) { std::ofstream(tmp) << "hello"; });
  std::ifstream in(target);
  std::string s;
  in >> s;
  EXPECT_EQ(s, "hello");
  EXPECT_EQ(count_files(dir), 1u);
}

TEST(AtomicFile, FailureLeavesNoFile) {
  const auto dir = test::scratch_dir();
  const auto target = dir / "out.txt";
  EXPECT_THROW(write_file_atomically(target,
                                     [](const std::filesystem::path& tmp) {
                                       std::ofstream(tmp) << "partial";
                                       throw InvalidInput("writer failed halfway");
                                     }),
               InvalidInput);
  EXPECT_EQ(count_files(dir), 0u);
}

TEST(Memory, BudgetRefusesHugeAllocations) {
  EXPECT_NO_THROW(check_allocation(1 << 20, "small"));
  EXPECT_THROW(check_allocation(saturating_mul(std::size_t{1} << 40, std::size_t{1} << 30), "huge"), InvalidInput);
  set_memory_budget_bytes(1000);
  EXPECT_THROW(check_allocation(1001, "over"), InvalidInput);
  set_memory_budget_bytes(0);
}

}  // namespace
}  // namespace ctmesh
