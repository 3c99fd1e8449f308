// core/progress.h: the progress line (bar, percent, elapsed time, the estimate of what is left),
// the stage name after the label, and silence when disabled.
#include "core/progress.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

namespace ctmesh {
namespace {

TEST(Progress, LineShowsBarPercentTimeAndTheEstimate) {
  const std::string half = Progress::format("reconstruct: cover", 500, 1000, 10.0, false);
  EXPECT_EQ(half.rfind("reconstruct: cover", 0), 0u) << half;
  EXPECT_NE(half.find("[##########          ]"), std::string::npos) << half;
  EXPECT_NE(half.find(" 50%"), std::string::npos) << half;
  EXPECT_NE(half.find("10.0 s"), std::string::npos) << half;
  EXPECT_NE(half.find("~10 s left"), std::string::npos) << half;  // as long again as so far
  const std::string quarter = Progress::format("x", 250, 1000, 10.0, false);
  EXPECT_NE(quarter.find("~30 s left"), std::string::npos) << quarter;
  // No estimate before a second has passed, before a unit is done, or on the final line.
  EXPECT_EQ(Progress::format("x", 500, 1000, 0.5, false).find("left"), std::string::npos);
  EXPECT_EQ(Progress::format("x", 0, 1000, 5.0, false).find("left"), std::string::npos);
  const std::string done = Progress::format("x", 1000, 1000, 12.0, true);
  EXPECT_EQ(done.find("left"), std::string::npos) << done;
  EXPECT_NE(done.find("[####################]"), std::string::npos) << done;
  EXPECT_NE(done.find("100%"), std::string::npos) << done;
  // More done than the total is shown as the total.
  EXPECT_NE(Progress::format("x", 5000, 1000, 1.0, false).find("100%"), std::string::npos);
}

// What a Progress draws on stderr: captured through a file put in place of file descriptor 2.
std::string drawn(bool enabled) {
  const std::string path = ::testing::TempDir() + "progress_stderr.txt";
  std::fflush(stderr);
  const int saved = ::dup(2);
  FILE* file = std::fopen(path.c_str(), "w");
  EXPECT_NE(file, nullptr);
  ::dup2(::fileno(file), 2);
  set_progress_enabled(enabled);
  {
    Progress bar("reconstruct", 10);
    bar.set_stage("segment");
    bar.advance(4);
    bar.set_stage("repair");
  }
  set_progress_enabled(false);
  std::fflush(stderr);
  ::dup2(saved, 2);
  ::close(saved);
  std::fclose(file);
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

TEST(Progress, NamesTheStageAndEndsTheLine) {
  const std::string text = drawn(true);
  EXPECT_NE(text.find("reconstruct: segment"), std::string::npos) << text;
  EXPECT_NE(text.find("reconstruct: repair"), std::string::npos) << text;
  EXPECT_NE(text.find("100%"), std::string::npos) << text;
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n');
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << "one line, rewritten in place";
}

TEST(Progress, SilentWhenDisabled) { EXPECT_EQ(drawn(false), ""); }

}  // namespace
}  // namespace ctmesh
