#include "core/atomic_file.h"

#include <atomic>
#include <system_error>
#include <unistd.h>

#include "core/errors.h"
#include "core/signals.h"

namespace ctmesh {
namespace {
std::atomic<unsigned> g_counter{0};
}

AtomicFile::AtomicFile(std::filesystem::path target) : target_(std::move(target)) {
  if (target_.filename().empty()) throw IoError(target_.string() + ": output path names no file");
  auto dir = target_.parent_path();
  temp_ = dir / ("." + target_.filename().string() + ".tmp-" + std::to_string(::getpid()) + "-" +
                 std::to_string(g_counter.fetch_add(1)));
  slot_ = register_temp_file(temp_.c_str());
}

AtomicFile::~AtomicFile() {
  if (!committed_) {
    std::error_code ec;
    std::filesystem::remove(temp_, ec);
  }
  unregister_temp_file(slot_);
}

void AtomicFile::commit() {
  std::error_code ec;
  if (!std::filesystem::exists(temp_, ec))
    throw IoError(target_.string() + ": nothing was written (temporary file missing)");
  std::filesystem::rename(temp_, target_, ec);
  if (ec) throw IoError(target_.string() + ": cannot move the finished file into place: " + ec.message());
  committed_ = true;
}

void write_file_atomically(const std::filesystem::path& target,
                           const std::function<void(const std::filesystem::path&)>& write) {
  AtomicFile file(target);
  write(file.temp_path());
  file.commit();
}

}  // namespace ctmesh
