#pragma once
/// \file point_cloud.h
/// Oriented point samples of a surface, in the grid frame (mm) of the volume
/// they came from (see core/volume.h).

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace ctmesh {

/// Where a point of the cloud came from (ALGORITHMS.md §4.2-4.3).
enum class PointSource : std::uint8_t {
  contour = 0,  ///< a vertex of a sub-pixel slice contour
  gap = 1,      ///< a between-slices sample (surface nearly parallel to the slices)
  cap = 2,      ///< a cap sample where the bone ends or is cut by the first / last slice
  rim = 3,      ///< a wall sample between the first / last slice and its cap (the cut's rim)
};

/// Cap and rim samples: placed by construction on the plane (and wall) that closes a bone cut by
/// the first or last slice, not measured from an imaged edge. The point filters keep their
/// height, so that nothing of the surface moves beyond the scanned slab.
inline bool is_closing_sample(PointSource s) { return s == PointSource::cap || s == PointSource::rim; }

/// Structure of arrays; every non-empty per-point array has points.size() entries.
struct PointCloud {
  std::vector<Eigen::Vector3d> points;   ///< positions, mm, grid frame
  std::vector<Eigen::Vector3d> normals;  ///< unit outward normals (empty until estimated)
  std::vector<int> slice;                ///< slice index k for contour points, -1 otherwise
  std::vector<PointSource> source;       ///< origin of each point

  std::size_t size() const { return points.size(); }
  bool has_normals() const { return !normals.empty() && normals.size() == points.size(); }
};

}  // namespace ctmesh
