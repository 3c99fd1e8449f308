#pragma once
/// \file read_volume.h
/// Reading CT volumes into core's Volume (see core/volume.h for the frames).
///
/// Supported inputs, chosen by content first and extension second:
/// * NRRD: attached `.nrrd` and detached `.nhdr` (+ data file); `raw`, `gzip` and
///   `ascii` encodings; every scalar type; both endiannesses; `space directions`,
///   `space origin`, `space` (LPS, RAS, LAS, scanner-xyz...) or plain `spacings`.
/// * MetaImage: `.mha` and `.mhd` + raw file; `CompressedData = True` (zlib).
/// * NIfTI-1: `.nii`, `.nii.gz`, `.hdr`/`.img`; sform (preferred) or qform mapped
///   from RAS to LPS; scl_slope / scl_inter applied.
/// * DICOM series: a folder of slices (GDCM; uncompressed and JPEG 2000 lossless).
///   Slices are sorted by ImagePositionPatient along the slice normal (UIDs are never
///   used); RescaleSlope/Intercept per slice; the slice step comes from the positions,
///   uneven steps are kept as true per-slice positions; a gantry tilt (slices shifted
///   in-plane against the normal) is resampled onto an orthogonal grid by shifting
///   every slice in-plane (bilinear), with a warning.
/// * Image stacks: a folder or a glob (`dir/slice_*.png`) of 8/16-bit PNG or TIFF
///   slices (sorted by natural name order), with ReadVolumeParams::stack_spacing_mm.
///
/// Mapping to Volume (the one convention every reader follows):
/// * axes: orthonormal columns in LPS; RAS/LAS files are converted by negating x/y.
/// * slice order: the data order of the file is kept, and axes.col(2) is the direction
///   in which the file's k index advances (so i, j, k voxel orientation is never
///   changed and slice_z_mm increases from 0). DICOM slices have no file order: they
///   are sorted ascending along n = row x column direction, so axes.col(2) = n.
/// * origin_lps_mm: LPS centre of voxel (0, 0, 0).
/// * unit: hounsfield after a DICOM/NIfTI rescale of a CT, or when the file says so
///   (key `ctmesh_unit` written by write_nrrd()); otherwise decided from the values:
///   a volume whose minimum is above -500 has no air at -1000 and is marked raw
///   (e.g. uint16 scanner units, uint8 display-windowed exports), with a warning.
///   ReadVolumeParams::unit overrides the decision.
/// Any problem with the input throws InvalidInput naming the file and the reason.

#include <nlohmann/json_fwd.hpp>

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "core/volume.h"

namespace ctmesh::io {

/// How the value unit of the result is decided.
enum class UnitOverride {
  automatic,   ///< from the file (rescale / key) or the value range (see file comment)
  hounsfield,  ///< force ValueUnit::hounsfield
  raw,         ///< force ValueUnit::raw
};

/// Parameters of read_volume().
struct ReadVolumeParams {
  /// Voxel size (x, y, z) in mm of an image stack (PNG/TIFF slices carry none).
  /// Default {1, 1, 1} (with a warning in the report); every entry finite and > 0.
  /// Ignored for the other formats, which carry their own geometry.
  std::array<double, 3> stack_spacing_mm{1.0, 1.0, 1.0};
  /// True when stack_spacing_mm was given by the user (suppresses the default-spacing warning).
  bool stack_spacing_given = false;
  /// Linear rescale of image-stack samples: value = stored * slope + intercept. Default 1.
  /// Finite and != 0.
  double stack_rescale_slope = 1.0;
  /// Intercept of the image-stack rescale (same unit as the result). Default 0; finite.
  double stack_rescale_intercept = 0.0;
  /// True when a rescale to HU was given for an image stack: the result is marked
  /// hounsfield (otherwise stack samples are raw). Default false.
  bool stack_rescale_to_hu = false;
  /// Overrides the value unit of the result. Default automatic.
  UnitOverride unit = UnitOverride::automatic;

  /// Throws InvalidParameter naming the field when one is out of range.
  void validate() const;
};

/// What read_volume() found; printed by `ctmesh info`.
struct ReadVolumeReport {
  /// "nrrd", "nhdr", "metaimage", "nifti", "dicom" or "image-stack".
  std::string format;
  /// Files read (1 for single-file formats, the header and data file for detached
  /// formats, the number of slices for DICOM / stacks).
  std::size_t files_read = 0;
  /// Sample type in the file ("uint16", "int16", "float32", ...).
  std::string stored_type;
  /// Encoding or transfer syntax ("raw", "gzip", "zlib", "ascii", "1.2.840.10008.1.2.4.90 (JPEG 2000 lossless)", ...).
  std::string encoding;
  /// The space (patient frame) the file declared ("left-posterior-superior", "RAS", "none", ...).
  std::string declared_space;
  /// Why the unit was chosen ("rescale slope/intercept", "file key ctmesh_unit", "value range", "override").
  std::string unit_reason;
  /// Rescale applied (DICOM: of the first slice; slopes may differ per slice).
  double rescale_slope = 1.0;
  double rescale_intercept = 0.0;
  /// DICOM: true when rescale parameters differ between slices.
  bool per_slice_rescale = false;
  /// DICOM: gantry tilt angle found (degrees; 0 when none) and whether slices were resampled.
  double gantry_tilt_deg = 0.0;
  bool tilt_resampled = false;
  /// Warnings about the input (uneven spacing, tilt, values not like HU, assumed frame...).
  std::vector<std::string> warnings;
};

/// A volume and the report of reading it.
struct ReadVolumeResult {
  Volume volume;
  ReadVolumeReport report;
};

/// Reads a volume file or a DICOM / image-stack folder (see the file comment).
/// The result satisfies Volume::validate(); volume.source = input.
/// \throws InvalidParameter when params are invalid.
/// \throws InvalidInput for every problem with the input (not found, truncated or
///   over-long data, inconsistent header, unknown type / encoding, empty folder,
///   mixed slice sizes, non-images, NaN samples, too large for the memory budget...).
ReadVolumeResult read_volume(const std::filesystem::path& input, const ReadVolumeParams& params = {});

/// The report as JSON (every field; warnings as an array).
nlohmann::json to_json(const ReadVolumeReport& report);

}  // namespace ctmesh::io
