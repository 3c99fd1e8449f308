// Interruption (issue #8): SIGTERM / SIGINT sent to a running `ctmesh` ends it with
// 128 + the signal number and one clear line on stderr, and leaves neither the output
// file nor any temporary file (core/atomic_file.h, core/signals.h) behind. Two moments
// are covered: during the computation (reconstruct, before any output exists) and during
// the write itself (phantom, while the temporary output file is being filled).

#include <gtest/gtest.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "support/test_paths.h"

extern char** environ;

namespace ctmesh {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

/// A started ctmesh process with stderr redirected to a file.
struct Child {
  pid_t pid = -1;
  fs::path stderr_path;
};

Child spawn_ctmesh(const std::vector<std::string>& args, const fs::path& stderr_path) {
  std::vector<std::string> all{test::ctmesh_exe().string()};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 2, stderr_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  Child c;
  c.stderr_path = stderr_path;
  const int rc = posix_spawn(&c.pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) c.pid = -1;
  return c;
}

/// Waits for the child; returns the wait status.
int wait_for(const Child& c) {
  int status = 0;
  while (::waitpid(c.pid, &status, 0) < 0 && errno == EINTR) {
  }
  return status;
}

bool still_running(const Child& c) {
  int status = 0;
  return ::waitpid(c.pid, &status, WNOHANG) == 0;
}

/// True once the process catches `sig` (bit sig-1 of SigCgt in /proc/<pid>/status), i.e.
/// main() has installed ctmesh's handlers: a signal sent earlier would kill it by default.
bool catches(const Child& c, int sig) {
  std::ifstream in("/proc/" + std::to_string(c.pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("SigCgt:", 0) == 0) return (std::stoull(line.substr(7), nullptr, 16) >> (sig - 1)) & 1u;
  return false;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// Names in `dir` that are ctmesh temporaries (".<name>.tmp-<pid>-<n>", core/atomic_file.h).
std::vector<std::string> temp_files(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.find(".tmp-") != std::string::npos) out.push_back(name);
  }
  return out;
}

/// Runs `ctmesh phantom` (not interrupted) to make an input volume.
void make_phantom(const fs::path& out, const std::string& extra) {
  std::string log;
  const int rc = test::run_command(test::ctmesh_exe().string() + " phantom --quiet " + extra + " -o " + out.string(), &log);
  ASSERT_EQ(rc, 0) << log;
}

void expect_interrupted(const Child& c, int sig, const fs::path& dir, const std::vector<fs::path>& outputs) {
  const int status = wait_for(c);
  ASSERT_TRUE(WIFEXITED(status)) << "ctmesh did not exit by itself (killed by signal "
                                 << (WIFSIGNALED(status) ? WTERMSIG(status) : 0) << ")";
  EXPECT_EQ(WEXITSTATUS(status), 128 + sig);
  const std::string err = slurp(c.stderr_path);
  EXPECT_NE(err.find(sig == SIGTERM ? "terminated (SIGTERM)" : "interrupted (SIGINT)"), std::string::npos) << err;
  EXPECT_NE(err.find("no output file was written"), std::string::npos) << err;
  for (const auto& o : outputs) EXPECT_FALSE(fs::exists(o)) << o << " exists after the signal";
  const auto temps = temp_files(dir);
  EXPECT_TRUE(temps.empty()) << "temporary file left behind: " << temps.front();
}

class Interrupt : public ::testing::TestWithParam<int> {
 protected:
  void SetUp() override {
    if (!fs::exists(test::ctmesh_exe())) GTEST_SKIP() << "ctmesh executable not built (" << test::ctmesh_exe() << ")";
  }
};

TEST_P(Interrupt, DuringReconstructionLeavesNoOutput) {
  const int sig = GetParam();
  const fs::path dir = test::scratch_dir();
  // A vertebra at 0.35 x 0.35 x 0.5 mm: the reconstruction runs for many seconds.
  make_phantom(dir / "v.nrrd", "--shape vertebra --spacing 0.35,0.35,0.5 --noise-hu 20");
  const fs::path out = dir / "out.stl";
  const Child c = spawn_ctmesh({"reconstruct", (dir / "v.nrrd").string(), "-o", out.string(), "--quiet",
                                "--report", (dir / "out.json").string()},
                               dir / "stderr.txt");
  ASSERT_GT(c.pid, 0) << "cannot start " << test::ctmesh_exe();
  // Under load, loading the shared libraries alone can take seconds: wait for the handlers.
  const auto deadline = Clock::now() + std::chrono::minutes(2);
  while (!catches(c, sig) && Clock::now() < deadline && still_running(c))
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  ASSERT_TRUE(still_running(c)) << "reconstruct finished within 1 s: the test volume is too small to interrupt";
  ASSERT_TRUE(catches(c, sig)) << "ctmesh never installed its signal handlers";
  ::kill(c.pid, sig);
  expect_interrupted(c, sig, dir, {out, dir / "out.json"});
}

TEST_P(Interrupt, WhileWritingTheOutputRemovesTheTemporaryFile) {
  const int sig = GetParam();
  const fs::path dir = test::scratch_dir();
  const fs::path out = dir / "big.nrrd";
  // 400^3 noisy voxels: the gzip NRRD output is written for seconds.
  const Child c = spawn_ctmesh({"phantom", "--quiet", "--shape", "sphere", "--radius-mm", "50", "--spacing",
                                "0.35,0.35,0.35", "--dims", "400,400,400", "--supersample", "1", "--noise-hu", "30",
                                "-o", out.string()},
                               dir / "stderr.txt");
  ASSERT_GT(c.pid, 0) << "cannot start " << test::ctmesh_exe();
  // Signal as soon as the temporary output appears (the phantom is computed first).
  const auto deadline = Clock::now() + std::chrono::minutes(5);
  bool seen = false;
  while (!seen && Clock::now() < deadline && still_running(c)) {
    seen = !temp_files(dir).empty();
    if (!seen) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ASSERT_TRUE(seen) << "no temporary output file appeared while ctmesh phantom ran";
  ::kill(c.pid, sig);
  expect_interrupted(c, sig, dir, {out, dir / "big.json"});
}

/// Child processes of `parent` (scanning /proc/<pid>/stat for the parent pid).
std::vector<pid_t> children_of(pid_t parent) {
  std::vector<pid_t> out;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream in(e.path() / "stat");
    std::string stat;
    std::getline(in, stat);
    const auto close = stat.rfind(')');  // the command name may hold spaces and parentheses
    if (close == std::string::npos) continue;
    std::istringstream rest(stat.substr(close + 1));
    char state = 0;
    long ppid = 0;
    if (rest >> state >> ppid && ppid == parent) out.push_back(static_cast<pid_t>(std::stol(name)));
  }
  return out;
}

/// True while `pid` exists and is not a zombie (an orphan that nobody reaped has ended too).
bool alive(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat;
  if (!std::getline(in, stat)) return false;
  const auto close = stat.rfind(')');
  return close != std::string::npos && close + 2 < stat.size() && stat[close + 2] != 'Z' && stat[close + 2] != 'X';
}

TEST_P(Interrupt, DuringTetgenEndsTheTetgenChildToo) {
  const int sig = GetParam();
  const fs::path dir = test::scratch_dir();
  make_phantom(dir / "s.nrrd", "--shape sphere --radius-mm 6 --noise-hu 20");
  std::string log;
  ASSERT_EQ(test::run_command(test::ctmesh_exe().string() + " reconstruct --quiet " + (dir / "s.nrrd").string() + " -o " +
                                  (dir / "s.ply").string(),
                              &log),
            0)
      << log;
  // Tiny tetrahedra: TetGen (in its own child process, tetmesh/tetrahedralize.cpp) runs for seconds.
  const fs::path out = dir / "s.inp";
  const Child c = spawn_ctmesh({"tetra", (dir / "s.ply").string(), "-o", out.string(), "--quiet", "--max-volume-mm3",
                                "0.0005"},
                               dir / "stderr.txt");
  ASSERT_GT(c.pid, 0) << "cannot start " << test::ctmesh_exe();
  const auto deadline = Clock::now() + std::chrono::minutes(3);
  std::vector<pid_t> kids;
  while (kids.empty() && Clock::now() < deadline && still_running(c)) {
    kids = children_of(c.pid);
    if (kids.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_EQ(kids.size(), 1u) << "ctmesh tetra never started its TetGen child";
  ASSERT_TRUE(catches(c, sig)) << "ctmesh never installed its signal handlers";
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ASSERT_TRUE(alive(kids[0])) << "TetGen finished too soon for the test to interrupt it";
  ::kill(c.pid, sig);  // the parent only, as a batch scheduler or `kill` does
  expect_interrupted(c, sig, dir, {out});
  // SIGKILL from the kernel is immediate; TetGen alone would run for about 10 s more.
  const auto gone_by = Clock::now() + std::chrono::seconds(3);
  while (alive(kids[0]) && Clock::now() < gone_by) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_FALSE(alive(kids[0])) << "the TetGen child " << kids[0] << " outlived the interrupted ctmesh";
}

INSTANTIATE_TEST_SUITE_P(Signals, Interrupt, ::testing::Values(SIGTERM, SIGINT),
                         [](const auto& info) { return info.param == SIGTERM ? "SIGTERM" : "SIGINT"; });

}  // namespace
}  // namespace ctmesh
