#pragma once
/// \file atomic_file.h
/// Output files are written to a temporary file beside the target and renamed
/// onto it only when complete, so that a failed or interrupted run never leaves
/// a partial output. Temporary files are registered with the signal handler of
/// core/signals.h, which removes them on SIGINT / SIGTERM.

#include <filesystem>
#include <functional>

namespace ctmesh {

/// RAII handle of one output file in progress.
class AtomicFile {
 public:
  /// Reserves `<dir of target>/.<name>.tmp-<pid>-<n>`; nothing is created yet.
  explicit AtomicFile(std::filesystem::path target);
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  /// Removes the temporary file unless commit() succeeded.
  ~AtomicFile();

  /// Where the writer must put the data.
  const std::filesystem::path& temp_path() const { return temp_; }
  const std::filesystem::path& target() const { return target_; }
  /// Renames the temporary file onto the target. Throws IoError if the temporary
  /// file is missing or the rename fails.
  void commit();

 private:
  std::filesystem::path target_;
  std::filesystem::path temp_;
  int slot_ = -1;
  bool committed_ = false;
};

/// Calls `write(temp_path)` and then commits; on any exception the temporary
/// file is removed and the exception propagates.
void write_file_atomically(const std::filesystem::path& target,
                           const std::function<void(const std::filesystem::path& temp_path)>& write);

}  // namespace ctmesh
