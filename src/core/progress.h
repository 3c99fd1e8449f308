#pragma once
/// \file progress.h
/// Progress display on stderr for long stages. Shown only when enabled
/// globally (the CLI enables it when stderr is a terminal and --quiet is not
/// given); otherwise every call is a cheap no-op. Thread-safe.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <string>

namespace ctmesh {

/// Enables or disables all progress output (default: disabled).
void set_progress_enabled(bool enabled);
bool progress_enabled();

/// Text put before every progress label, e.g. "[3/8 tetra] " while `ctmesh run` is in its
/// third of eight steps, so that a whole run reads as one display. Empty by default.
void set_progress_prefix(const std::string& prefix);

/// One progress line "label  42%" rewritten in place, at most ~10 times a second.
class Progress {
 public:
  Progress(std::string label, std::size_t total);
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  ~Progress();
  /// Adds `n` finished units (callable from worker threads).
  void advance(std::size_t n = 1);

 private:
  void draw(bool final);
  std::string label_;
  std::size_t total_;
  std::atomic<std::size_t> done_{0};
  std::atomic<long long> last_draw_ms_{-1000};
  std::chrono::steady_clock::time_point start_;
  bool enabled_;
};

}  // namespace ctmesh
