#pragma once
// Shared helpers of the libFuzzer targets in fuzz/ (see fuzz/README.md).
//
// The readers take paths, so every run writes the input to a file under one
// per-process folder in /dev/shm (memory, no disk wear) and calls the reader
// through its public API. A reader may succeed or throw InvalidInput; any other
// exception escapes and libFuzzer reports it as a crash ("uncaught exception"),
// as it does for ASan/UBSan reports, aborts and timeouts.
//
// Multi-file inputs (detached headers, DICOM / image folders) hold their files in
// one buffer, separated by kSplit; split_files() cuts them apart and lay_out() writes
// them under the names each target documents (targets()).

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "core/errors.h"
#include "core/memory.h"
#include "io/read_volume.h"
#include "meshio/read_mesh.h"

namespace ctmesh::fuzz {

/// Separator between the files of a multi-file input (also written by the seed maker).
inline constexpr std::string_view kSplit = "\n--ctmesh-fuzz-next-file--\n";

/// Memory budget of the fuzzed readers: headers announcing more are refused with
/// InvalidInput by check_allocation(), well below libFuzzer's -rss_limit_mb=2048.
inline constexpr std::size_t kFuzzBudgetBytes = std::size_t{256} << 20;

/// The per-process scratch folder (created once; /dev/shm when present, else $TMPDIR or /tmp).
inline const std::filesystem::path& scratch_dir() {
  static const std::filesystem::path dir = [] {
    namespace fs = std::filesystem;
    fs::path base = fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    fs::path d = base / ("ctmesh_fuzz_" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

/// A fresh, empty sub-folder `name` of the scratch folder.
inline std::filesystem::path fresh_dir(const std::string& name) {
  const std::filesystem::path d = scratch_dir() / name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

/// Writes bytes to `path` (truncating).
inline void write_bytes(const std::filesystem::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

/// The files of a multi-file input: the buffer cut at each kSplit (at most max_files;
/// the last part keeps any further separators).
inline std::vector<std::string_view> split_files(const std::uint8_t* data, std::size_t size, std::size_t max_files) {
  std::vector<std::string_view> parts;
  std::string_view rest(reinterpret_cast<const char*>(data), size);
  while (parts.size() + 1 < max_files) {
    const std::size_t at = rest.find(kSplit);
    if (at == std::string_view::npos) break;
    parts.push_back(rest.substr(0, at));
    rest.remove_prefix(at + kSplit.size());
  }
  parts.push_back(rest);
  return parts;
}

/// The targets and the layout of their inputs (the fuzz target, the regression test
/// tests/hardening/fuzz_regressions_test.cpp and the seed maker share this):
/// * nrrd: one attached .nrrd file.
/// * nhdr: detached NRRD: header, kSplit, data file; written as in.nhdr and d.raw
///   (the seeds say "data file: d.raw").
/// * metaimage: one part = in.mha (LOCAL data); two parts = in.mhd + d.raw
///   (the seeds say "ElementDataFile = d.raw").
/// * nifti: one part = in.nii (in.nii.gz when it starts with the gzip magic);
///   two parts = in.hdr + in.img.
/// * dicom: up to 4 slices s0.dcm ... in a folder, read as a series (GDCM).
/// * image_stack: one part = a single image; up to 4 parts = a folder of slices, each
///   named .tif when it starts like a TIFF, else .png (OpenCV decodes them).
/// * stl, ply, obj, off: one mesh file in.<ext>, read by meshio::read_mesh().
inline const std::vector<std::string>& targets() {
  static const std::vector<std::string> t = {"nrrd", "nhdr", "metaimage", "nifti", "dicom",
                                             "image_stack", "stl", "ply", "obj", "off"};
  return t;
}

inline bool is_mesh_target(const std::string& target) {
  return target == "stl" || target == "ply" || target == "obj" || target == "off";
}

/// Writes `input` into the empty folder `dir` as the files of `target` (see targets())
/// and returns the path to hand to the reader.
inline std::filesystem::path lay_out(const std::string& target, std::string_view input,
                                     const std::filesystem::path& dir) {
  const auto* data = reinterpret_cast<const std::uint8_t*>(input.data());
  const std::size_t size = input.size();
  if (target == "nhdr" || target == "metaimage" || target == "nifti") {
    const auto parts = split_files(data, size, 2);
    std::string header = target == "nhdr" ? "in.nhdr" : target == "metaimage" ? "in.mhd" : "in.hdr";
    if (parts.size() > 1) {
      write_bytes(dir / (target == "nifti" ? "in.img" : "d.raw"), parts[1]);
    } else if (target == "metaimage") {
      header = "in.mha";
    } else if (target == "nifti") {
      header = size >= 2 && data[0] == 0x1f && data[1] == 0x8b ? "in.nii.gz" : "in.nii";
    }
    write_bytes(dir / header, parts[0]);
    return dir / header;
  }
  if (target == "dicom" || target == "image_stack") {
    const auto parts = split_files(data, size, 4);
    std::filesystem::path first;
    for (std::size_t n = 0; n < parts.size(); ++n) {
      std::string ext = ".dcm";
      if (target == "image_stack")
        ext = parts[n].rfind("II*", 0) == 0 || parts[n].rfind(std::string_view("MM\0*", 4), 0) == 0 ? ".tif" : ".png";
      const auto p = dir / ("s" + std::to_string(n) + ext);
      write_bytes(p, parts[n]);
      if (n == 0) first = p;
    }
    return target == "image_stack" && parts.size() == 1 ? first : dir;
  }
  const auto p = dir / ("in." + (target == "nrrd" ? std::string("nrrd") : target));
  write_bytes(p, input);
  return p;
}

/// Reads `path` with the reader of `target` through the public API (io::read_volume()
/// or meshio::read_mesh()). Returns "" on success and the message on InvalidInput; any
/// other exception propagates.
inline std::string read_with(const std::string& target, const std::filesystem::path& path) {
  try {
    if (is_mesh_target(target))
      (void)meshio::read_mesh(path);
    else
      (void)io::read_volume(path);
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return {};
}

/// One fuzz input: fresh scratch folder, lay_out(), read_with().
inline void run_one(const std::string& target, const std::uint8_t* data, std::size_t size) {
  const auto dir = fresh_dir(target);
  (void)read_with(target, lay_out(target, {reinterpret_cast<const char*>(data), size}, dir));
}

/// Common set-up of every target: the memory budget (and the scratch folder, removed at exit).
inline void init() {
  set_memory_budget_bytes(kFuzzBudgetBytes);
  (void)scratch_dir();
  std::atexit([] {
    std::error_code ec;
    std::filesystem::remove_all(scratch_dir(), ec);
  });
}

}  // namespace ctmesh::fuzz
