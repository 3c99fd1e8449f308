#pragma once
// Internal helpers shared by the readers of src/io (not a public header).

#include <Eigen/Dense>

#include <cstddef>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <istream>
#include <limits>
#include <string>
#include <vector>

#include "core/volume.h"
#include "io/read_volume.h"

namespace ctmesh::io::detail {

/// Longest header line accepted by the NRRD and MetaImage readers (space directions of a 3-D
/// volume fit in a few hundred bytes; write_nrrd()'s ctmesh_slice_z_mm holds ~20 bytes per slice).
inline constexpr std::size_t kMaxLine = std::size_t{1} << 20;

/// Scalar sample types of the file formats.
enum class Scalar { int8, uint8, int16, uint16, int32, uint32, int64, uint64, float32, float64 };

std::size_t scalar_size(Scalar t);
const char* scalar_name(Scalar t);
bool scalar_is_float(Scalar t);

/// The message prefix for a file: "<path>: ".
std::string where(const std::filesystem::path& p);
[[noreturn]] void fail(const std::filesystem::path& p, const std::string& reason);

/// Whole file into memory (checked against the memory budget). Throws InvalidInput.
std::vector<std::uint8_t> read_file(const std::filesystem::path& p);
/// File size; throws InvalidInput "not found" / "not a regular file".
std::uintmax_t file_size_checked(const std::filesystem::path& p);

/// Inflates a zlib or gzip stream (auto-detected) into exactly `expected` bytes.
/// Throws InvalidInput naming `file` when the stream is corrupt, ends early
/// (truncated) or holds more data (over-long). Trailing whitespace is tolerated.
std::vector<std::uint8_t> inflate_exact(const std::uint8_t* data, std::size_t size, std::size_t expected,
                                        const std::filesystem::path& file);
/// Inflates a whole gzip file of unknown size (NIfTI .nii.gz); at most `limit` bytes.
std::vector<std::uint8_t> inflate_all(const std::uint8_t* data, std::size_t size, std::size_t limit,
                                      const std::filesystem::path& file);

/// Converts `count` samples of type t (byte order big_endian) to float.
/// Rejects NaN / infinity of float inputs naming the file and the sample.
void decode_samples(const std::uint8_t* data, std::size_t count, Scalar t, bool big_endian, float* out,
                    const std::filesystem::path& file);

/// True when `v` is finite and within the float range: only then is static_cast<float>(v)
/// defined (a finite double beyond FLT_MAX is undefined behaviour; NaN and inf are refused too).
inline bool fits_float(double v) { return std::abs(v) <= static_cast<double>(std::numeric_limits<float>::max()); }

/// Largest expansion of a deflate stream (zlib's own bound is 1032:1): a header announcing
/// more decompressed bytes than compressed_bytes * kMaxDeflateRatio + kDeflateSlack is
/// refused as truncated before the output is allocated.
inline constexpr std::size_t kMaxDeflateRatio = 1032;
inline constexpr std::size_t kDeflateSlack = 1024;

/// Throws InvalidInput unless nx*ny*nz (and the extra per-sample bytes) fit the memory budget.
std::size_t checked_voxel_count(const std::array<long long, 3>& dims, std::size_t extra_bytes_per_sample,
                                const std::filesystem::path& file);

/// Builds axes and spacings from three direction vectors (LPS, mm per index step).
/// Refuses zero, non-finite and non-orthogonal (sheared) directions.
void set_geometry(Grid& grid, const Eigen::Matrix3d& directions_lps, const Eigen::Vector3d& origin_lps,
                  const std::filesystem::path& file);

/// Sets volume.unit: `known` (when the file says) else from the value range; fills the report.
enum class UnitHint { unknown, hounsfield, raw };
void decide_unit(Volume& volume, UnitHint hint, const std::string& hint_reason, const ReadVolumeParams& params,
                 ReadVolumeReport& report);

/// std::getline that refuses lines longer than `max_len` bytes (a binary file without
/// newlines must not be read whole as one header line). Throws InvalidInput.
bool read_line(std::istream& in, std::string& line, std::size_t max_len, const std::filesystem::path& file);

/// A number for messages: 6 significant digits ("1e+300", not 300 digits of std::to_string).
std::string num(double v);

/// Lower-case copy; trimmed copy.
std::string lower(std::string s);
std::string trim(const std::string& s);
/// Parses a double / integer, throwing InvalidInput naming file and field.
double parse_double(const std::string& s, const std::filesystem::path& file, const std::string& field);
long long parse_int(const std::string& s, const std::filesystem::path& file, const std::string& field);
/// Splits on whitespace.
std::vector<std::string> split_ws(const std::string& s);

// Per-format readers (each returns a volume with grid and values set; read_volume()
// then decides the unit, adds common warnings and validates).
struct Partial {
  Volume volume;
  ReadVolumeReport report;
  UnitHint unit_hint = UnitHint::unknown;
  std::string unit_reason;
};
Partial read_nrrd(const std::filesystem::path& file);
Partial read_metaimage(const std::filesystem::path& file);
Partial read_nifti(const std::filesystem::path& file);
Partial read_dicom_folder(const std::filesystem::path& folder, const std::vector<std::filesystem::path>& files);
Partial read_image_stack(const std::filesystem::path& input, const std::vector<std::filesystem::path>& files,
                         const ReadVolumeParams& params);
/// True when the file starts with a DICOM preamble ("DICM" at 128) or looks like DICOM to GDCM.
bool looks_like_dicom(const std::filesystem::path& file);

}  // namespace ctmesh::io::detail
