#include "core/signals.h"

#include <atomic>
#include <csignal>
#include <cstring>
#include <unistd.h>

namespace ctmesh {
namespace {

constexpr int kSlots = 64;         // simultaneous temporary outputs; a run writes a handful
constexpr int kPathMax = 4096;     // PATH_MAX on Linux
char g_paths[kSlots][kPathMax];
std::atomic<int> g_state[kSlots];  // 0 free, 1 being filled, 2 registered

void handle(int sig) {
  for (int s = 0; s < kSlots; ++s)
    if (g_state[s].load() == 2) ::unlink(g_paths[s]);
  const char* msg = sig == SIGINT ? "ctmesh: interrupted (SIGINT); no output file was written\n"
                                  : "ctmesh: terminated (SIGTERM); no output file was written\n";
  [[maybe_unused]] auto n = ::write(2, msg, std::strlen(msg));
  ::_exit(128 + sig);
}

}  // namespace

void install_signal_handlers() {
  struct sigaction sa {};
  sa.sa_handler = handle;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

int register_temp_file(const char* path) {
  if (std::strlen(path) >= static_cast<std::size_t>(kPathMax)) return -1;
  for (int s = 0; s < kSlots; ++s) {
    int expected = 0;
    // Claim the slot first (state 1) so a concurrent signal never sees a half-copied path.
    if (g_state[s].compare_exchange_strong(expected, 1)) {
      std::strcpy(g_paths[s], path);
      g_state[s].store(2);
      return s;
    }
  }
  return -1;
}

void unregister_temp_file(int slot) {
  if (slot >= 0 && slot < kSlots) g_state[slot].store(0);
}

}  // namespace ctmesh
