#include "support/test_paths.h"

#include <array>
#include <cstdio>
#include <sys/wait.h>

namespace ctmesh::test {

std::filesystem::path shared_data_dir() {
  if (const char* env = std::getenv("CTMESH_SHARED_DATA")) return env;
  return std::filesystem::path(CTMESH_SHARED_DATA_DIR).lexically_normal();
}

bool has_shared_data(const std::string& relative) {
  std::error_code ec;
  return std::filesystem::exists(shared_data_dir() / relative, ec);
}

std::filesystem::path scratch_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "scratch";
  for (char& c : name)
    if (c == '/') c = '_';
  auto dir = std::filesystem::path(CTMESH_BINARY_DIR) / "test_scratch" / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

std::filesystem::path ctmesh_exe() { return std::filesystem::path(CTMESH_BINARY_DIR) / "apps" / "ctmesh" / "ctmesh"; }

int run_command(const std::string& command, std::string* output) {
  const std::string full = command + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buffer{};
  std::string text;
  std::size_t n;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) text.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  if (output) *output = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

bool have_program(const std::string& program) {
  return run_command("command -v " + program + " >/dev/null") == 0;
}

}  // namespace ctmesh::test
