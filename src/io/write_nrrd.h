#pragma once
/// \file write_nrrd.h
/// Writing volumes and masks as NRRD (phantoms, masks, debugging output).
///
/// The file is attached (`NRRD0004`, header + data), little endian, with
/// `space: left-posterior-superior`, `space directions` (axes scaled by the pixel
/// spacing and, for k, by the mean slice step) and `space origin` (centre of voxel 0).
/// Samples are stored as the smallest integer type that holds every value exactly
/// (uint8, int8, uint16, int16, int32) and as float otherwise; masks as uint8.
/// Key/value pairs restore what NRRD cannot express, and read_volume() reads them back:
/// * `ctmesh_unit:=hounsfield|raw|label`
/// * `ctmesh_slice_z_mm:=z0 z1 ...` (only when slice steps are uneven: the true
///   per-slice offsets along axes.col(2), so the grid round-trips exactly).
/// The output is written atomically (core/atomic_file.h).

#include <filesystem>

#include "core/volume.h"

namespace ctmesh::io {

/// Parameters of write_nrrd().
struct WriteNrrdParams {
  bool gzip = true;  ///< gzip encoding (default) or raw.
  /// zlib level 1..9 for gzip; default 3 (fast, within ~10 % of level 9 on CT data).
  int gzip_level = 3;
  /// Throws InvalidParameter when gzip_level is outside 1..9.
  void validate() const;
};

/// Writes a volume. \throws InvalidInput if the volume is invalid (Volume::validate()),
/// IoError if the file cannot be written (nothing is left behind then).
void write_nrrd(const Volume& volume, const std::filesystem::path& path, const WriteNrrdParams& params = {});

/// Writes a mask as uint8 labels (`ctmesh_unit:=label`). Same errors as above.
void write_nrrd(const Mask& mask, const std::filesystem::path& path, const WriteNrrdParams& params = {});

}  // namespace ctmesh::io
