#pragma once
/// \file child_process.h
/// Running fragile third-party code (GDCM's parser, TetGen) in a forked child process, so
/// that an abort(), exit(), a crash or a runaway allocation in it ends the child, never
/// ctmesh. The child talks back through a pipe; the parent collects all of it and the way
/// the child ended. The child dies with its parent: it gets SIGKILL when the thread that
/// forked it ends (PR_SET_PDEATHSIG), so an interrupted ctmesh leaves no orphan behind.

#include <cstddef>
#include <functional>
#include <optional>
#include <string>

namespace ctmesh {

/// How a child run by run_in_child() ended.
struct ChildResult {
  std::string output;   ///< every byte the child wrote to its pipe
  bool exited = false;  ///< true: it called _exit (exit_code is valid); false: a signal ended it
  int exit_code = 0;    ///< the child's exit status when `exited`
  int signal = 0;       ///< the signal that ended it when not `exited`
};

struct ChildOptions {
  bool silence_stdout = false;  ///< the child's stdout goes to /dev/null (chatty libraries)
};

/// Exit status of a child whose body let an exception escape.
constexpr int kChildUncaughtException = 125;

/// Forks; the child runs `body(fd)` (fd: the write end of the pipe) with SIGINT, SIGTERM,
/// SIGABRT and the crash signals (SEGV, BUS, FPE, ILL) at their default actions, and _exits
/// with its return value. The parent reads the pipe to its end, reaps the child and returns
/// how it ended. std::nullopt when no pipe or process could be created (errno tells why); the
/// caller decides whether to run in-process.
std::optional<ChildResult> run_in_child(const std::function<int(int fd)>& body, const ChildOptions& options = {});

/// Writes all `bytes` to `fd`, retrying on EINTR and short writes; false on an error.
bool write_all(int fd, const void* data, std::size_t bytes);

}  // namespace ctmesh
