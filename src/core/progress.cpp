#include "core/progress.h"

#include <cstdio>
#include <mutex>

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

void Progress::draw(bool final) {
  std::lock_guard<std::mutex> lock(g_draw_mutex);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const std::size_t done = final ? total_ : std::min(done_.load(), total_);
  const int percent = total_ ? static_cast<int>(100.0 * static_cast<double>(done) / static_cast<double>(total_)) : 100;
  const std::string label = g_prefix + label_;
  std::fprintf(stderr, "\r%-44s %3d%%  %6.1f s%s", label.c_str(), percent, seconds, final ? "\n" : "");
  std::fflush(stderr);
}

}  // namespace ctmesh
