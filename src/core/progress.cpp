#include "core/progress.h"

#include <algorithm>
#include <cstdio>
#include <mutex>
#include <string>
#include <utility>

namespace ctmesh {
namespace {
std::atomic<bool> g_enabled{false};
std::mutex g_draw_mutex;
std::string g_prefix;  // guarded by g_draw_mutex
}  // namespace

void set_progress_enabled(bool enabled) { g_enabled.store(enabled); }
bool progress_enabled() { return g_enabled.load(); }

void set_progress_prefix(const std::string& prefix) {
  std::lock_guard<std::mutex> lock(g_draw_mutex);
  g_prefix = prefix;
}

Progress::Progress(std::string label, std::size_t total)
    : label_(std::move(label)), total_(total), start_(std::chrono::steady_clock::now()), enabled_(progress_enabled()) {
  if (enabled_) draw(false);
}

Progress::~Progress() {
  if (enabled_) draw(true);
}

void Progress::advance(std::size_t n) {
  done_.fetch_add(n);
  if (!enabled_) return;
  const auto now_ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - start_).count();
  auto last = last_draw_ms_.load();
  if (now_ms - last >= 100 && last_draw_ms_.compare_exchange_strong(last, now_ms)) draw(false);
}

void Progress::set_stage(std::string stage) {
  {
    std::lock_guard<std::mutex> lock(g_draw_mutex);
    stage_ = std::move(stage);
  }
  if (enabled_) draw(false);
}

std::string Progress::format(const std::string& label, std::size_t done, std::size_t total, double seconds, bool final) {
  const double f = total ? static_cast<double>(std::min(done, total)) / static_cast<double>(total) : 1.0;
  constexpr int kBar = 20;
  const int filled = static_cast<int>(f * kBar);
  char line[256];
  int n = std::snprintf(line, sizeof line, "%-44s [%s%s] %3d%%  %6.1f s", label.c_str(), std::string(static_cast<std::size_t>(filled), '#').c_str(),
                        std::string(static_cast<std::size_t>(kBar - filled), ' ').c_str(), static_cast<int>(100.0 * f), seconds);
  if (!final && f > 0 && f < 1 && seconds >= 1.0 && n > 0 && n < static_cast<int>(sizeof line))
    n += std::snprintf(line + n, sizeof line - static_cast<std::size_t>(n), "  ~%.0f s left", seconds * (1.0 - f) / f);
  else if (n > 0 && n < static_cast<int>(sizeof line))
    n += std::snprintf(line + n, sizeof line - static_cast<std::size_t>(n), "%14s", "");  // clears a longer line before
  return line;
}

void Progress::draw(bool final) {
  std::lock_guard<std::mutex> lock(g_draw_mutex);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const std::size_t done = final ? total_ : std::min(done_.load(), total_);
  const std::string label = g_prefix + label_ + (stage_.empty() ? std::string() : ": " + stage_);
  std::fprintf(stderr, "\r%s%s", format(label, done, total_, seconds, final).c_str(), final ? "\n" : "");
  std::fflush(stderr);
}

}  // namespace ctmesh
