#pragma once
/// \file test_paths.h
/// Where tests find data and put scratch files.

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

namespace ctmesh::test {

/// ../shared/data beside the project (real CT volumes; may be absent).
std::filesystem::path shared_data_dir();
/// True when shared_data_dir()/relative exists.
bool has_shared_data(const std::string& relative);
/// A fresh, empty scratch directory for the current test, under the build tree.
std::filesystem::path scratch_dir();
/// The ctmesh executable of this build (for CLI tests).
std::filesystem::path ctmesh_exe();
/// Runs a shell command; returns its exit code and captures stdout+stderr into `output`.
int run_command(const std::string& command, std::string* output = nullptr);
/// True when `program` is on PATH.
bool have_program(const std::string& program);

}  // namespace ctmesh::test

/// Skips the current test with a reason when ../shared/data/<relative> is absent.
#define CTMESH_REQUIRE_SHARED_DATA(relative)                                                   \
  do {                                                                                         \
    if (!::ctmesh::test::has_shared_data(relative))                                            \
      GTEST_SKIP() << "shared data " << (relative) << " not present at "                      \
                   << ::ctmesh::test::shared_data_dir().string();                              \
  } while (0)

/// Skips the current test with a reason when an external program is not installed.
#define CTMESH_REQUIRE_PROGRAM(program)                                                        \
  do {                                                                                         \
    if (!::ctmesh::test::have_program(program))                                                \
      GTEST_SKIP() << "'" << (program) << "' is not installed (the README test command installs it)"; \
  } while (0)
