#pragma once
/// \file volume.h
/// The CT volume model: samples on a grid of slices, with physical geometry.
///
/// Conventions (used by every stage; see README "Frames and units"):
/// * Index (i, j, k): i = column (fastest in memory), j = row, k = slice.
///   Linear index = i + nx * (j + ny * k).
/// * Grid frame (mm): the rectilinear frame of the grid itself,
///   g(i, j, k) = (i * spacing_x_mm, j * spacing_y_mm, slice_z_mm[k]), with
///   slice_z_mm[0] == 0 and slice_z_mm strictly increasing. Slice steps may be
///   uneven: the true position of every slice is kept. All reconstruction stages
///   work in this frame.
/// * Patient frame (mm): LPS (x to the patient's Left, y Posterior, z Superior),
///   as DICOM and 3D Slicer use. p = origin_lps_mm + axes * g. The columns of
///   `axes` are orthonormal (readers refuse or resample sheared grids such as
///   gantry-tilted series). det(axes) may be -1 (a mirrored acquisition); then
///   mapping a mesh to the patient frame flips its triangle winding so that
///   normals stay outward (see core/mesh.h, to_patient_frame()).

#include <Eigen/Dense>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace ctmesh {

/// Geometry of a voxel grid; shared by volumes and masks.
struct Grid {
  int nx = 0;  ///< columns (i), >= 1
  int ny = 0;  ///< rows (j), >= 1
  int nz = 0;  ///< slices (k), >= 1
  double spacing_x_mm = 1.0;  ///< pixel spacing along i, > 0
  double spacing_y_mm = 1.0;  ///< pixel spacing along j, > 0
  /// Offset of each slice along axes.col(2) in mm; size nz, [0] == 0, strictly increasing.
  std::vector<double> slice_z_mm;
  /// LPS position (mm) of the centre of voxel (0, 0, 0).
  Eigen::Vector3d origin_lps_mm = Eigen::Vector3d::Zero();
  /// Columns: unit direction of the i, j and k axes in LPS. Orthonormal.
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();

  /// A grid with uniform slice spacing.
  static Grid uniform(int nx, int ny, int nz, double sx_mm, double sy_mm, double sz_mm);

  std::size_t voxel_count() const {
    return static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny) * static_cast<std::size_t>(nz);
  }
  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i) +
           static_cast<std::size_t>(nx) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(ny) * static_cast<std::size_t>(k));
  }
  /// Grid-frame position (mm) of voxel centre (i, j, k).
  Eigen::Vector3d grid_mm(int i, int j, int k) const {
    return {i * spacing_x_mm, j * spacing_y_mm, slice_z_mm[static_cast<std::size_t>(k)]};
  }
  /// Grid-frame z (mm) of a fractional slice index, linear between true slice positions
  /// (extrapolated with the first / last step outside [0, nz-1]).
  double slice_z_at(double k) const;
  /// Fractional slice index of a grid-frame z (mm), linear between the true slice positions and
  /// extrapolated with the first / last step outside them (the inverse of slice_z_at()); 0 for
  /// a single slice.
  double fractional_slice(double z) const;
  /// Maps a grid-frame point (mm) to the LPS patient frame.
  Eigen::Vector3d to_lps(const Eigen::Vector3d& grid_point_mm) const { return origin_lps_mm + axes * grid_point_mm; }
  /// Maps an LPS point to the grid frame (inverse of to_lps()).
  Eigen::Vector3d to_grid(const Eigen::Vector3d& lps_mm) const { return axes.transpose() * (lps_mm - origin_lps_mm); }
  /// True when det(axes) < 0: index space is left-handed in LPS.
  bool mirrored() const;
  /// Mean slice step (mm); 0 for a single slice.
  double mean_slice_step_mm() const;
  /// Largest relative deviation of a slice step from the mean step (0 for uniform).
  double slice_step_unevenness() const;
  /// Throws InvalidInput naming `what` when a field is out of range or sizes disagree.
  void validate(const std::string& what = "grid") const;
};

/// An index box of a grid: voxels lo[a] .. hi[a] (inclusive) along i, j, k. Arrays laid out
/// "in box order" hold one value per box voxel, i fastest, then j, then k (a cropped grid's
/// memory order).
struct VoxelBox {
  int lo[3] = {0, 0, 0};
  int hi[3] = {-1, -1, -1};

  /// The box of every voxel of `g`.
  static VoxelBox whole(const Grid& g) { return {{0, 0, 0}, {g.nx - 1, g.ny - 1, g.nz - 1}}; }
  bool empty() const { return hi[0] < lo[0] || hi[1] < lo[1] || hi[2] < lo[2]; }
  int size(int axis) const { return hi[axis] - lo[axis] + 1; }
  std::size_t voxel_count() const {
    return empty() ? 0
                   : static_cast<std::size_t>(size(0)) * static_cast<std::size_t>(size(1)) *
                         static_cast<std::size_t>(size(2));
  }
  bool contains(int i, int j, int k) const {
    return i >= lo[0] && i <= hi[0] && j >= lo[1] && j <= hi[1] && k >= lo[2] && k <= hi[2];
  }
  /// Position of grid voxel (i, j, k) (which the box contains) in box order.
  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i - lo[0]) +
           static_cast<std::size_t>(size(0)) *
               (static_cast<std::size_t>(j - lo[1]) + static_cast<std::size_t>(size(1)) * static_cast<std::size_t>(k - lo[2]));
  }
  bool operator==(const VoxelBox& o) const {
    return lo[0] == o.lo[0] && lo[1] == o.lo[1] && lo[2] == o.lo[2] && hi[0] == o.hi[0] && hi[1] == o.hi[1] &&
           hi[2] == o.hi[2];
  }
};

/// What the sample values of a Volume mean.
enum class ValueUnit {
  hounsfield,  ///< Hounsfield units (after DICOM rescale slope / intercept)
  raw,         ///< scanner or display units that are not HU (e.g. an 8-bit windowed export)
};

/// A scalar CT volume. Samples are float (image buffers only; geometry is double).
struct Volume {
  Grid grid;
  std::vector<float> values;  ///< grid.voxel_count() samples, linear index of Grid::index()
  ValueUnit unit = ValueUnit::hounsfield;
  std::string source;  ///< file or folder it was read from ("" for generated volumes)

  float at(int i, int j, int k) const { return values[grid.index(i, j, k)]; }
  /// Trilinear interpolation at a grid-frame point (mm; true slice positions along k). Outside
  /// the grid the nearest border value is returned and *inside (when given) is set to false.
  double sample_grid_mm(const Eigen::Vector3d& grid_point_mm, bool* inside = nullptr) const;
  /// Throws InvalidInput (naming `source`) when the grid is invalid, the sample count
  /// does not match, or a sample is not finite.
  void validate() const;
};

/// A binary (0/1) or small-label mask on a grid.
struct Mask {
  Grid grid;
  std::vector<std::uint8_t> labels;  ///< grid.voxel_count() labels; 0 = background
  std::uint8_t at(int i, int j, int k) const { return labels[grid.index(i, j, k)]; }
};

const char* to_string(ValueUnit unit);

}  // namespace ctmesh
