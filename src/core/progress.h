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

/// One progress line "label: stage  [#####     ]  42%  12.3 s  ~17 s left" rewritten in place,
/// at most ~10 times a second. The estimate of what is left assumes the remaining units take
/// as long each as the finished ones did; it is shown once a unit is done and a second passed.
class Progress {
 public:
  Progress(std::string label, std::size_t total);
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  ~Progress();
  /// Adds `n` finished units (callable from worker threads).
  void advance(std::size_t n = 1);
  /// Names what is running now (shown after the label, "label: stage"); redrawn at once.
  void set_stage(std::string stage);

  /// The line as drawn (without the leading carriage return), for `done` of `total` units
  /// after `seconds`; exposed for the tests.
  static std::string format(const std::string& label, std::size_t done, std::size_t total, double seconds, bool final);

 private:
  void draw(bool final);
  std::string label_;
  std::string stage_;  // guarded by the drawing mutex
  std::size_t total_;
  std::atomic<std::size_t> done_{0};
  std::atomic<long long> last_draw_ms_{-1000};
  std::chrono::steady_clock::time_point start_;
  bool enabled_;
};

}  // namespace ctmesh
