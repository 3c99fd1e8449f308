#pragma once
/// \file components.h
/// 3-D connected components and cavity filling of masks (iterative, no recursion).

#include "core/volume.h"

#include <cstddef>
#include <cstdint>
#include <vector>

namespace ctmesh::segment {

/// Voxel adjacency of a component.
enum class Connectivity {
  six = 6,          ///< face neighbours; the convention of the bone mask and marching cubes
  twenty_six = 26,  ///< face, edge and corner neighbours; the dual of `six` for the background
};

/// Components of the voxels with label != 0 (or == 0, see label_components()).
struct Components {
  /// Per voxel (layout of the mask): 0 = not part of any component, else 1..count().
  /// Components are numbered in the order of their first voxel in memory order.
  std::vector<std::int32_t> labels;
  /// sizes[c - 1] = number of voxels of component c.
  std::vector<std::size_t> sizes;
  std::size_t count() const { return sizes.size(); }
};

/// Labels the connected components of the voxels whose label is != 0
/// (or == 0 when `of_background` is true), with a breadth-first flood fill on an
/// explicit queue. O(voxels · neighbours).
/// \throws InvalidInput if the mask's label count does not match its grid.
Components label_components(const Mask& mask, Connectivity connectivity = Connectivity::six,
                            bool of_background = false);

/// Fills the cavities of a mask: background regions (6-connected) that do not touch the
/// border of the volume are set to 1. 6-connected background, not 26: marching cubes of the
/// mask (the reconstruction's carrier) closes a pocket that leaks only through a voxel edge or
/// corner into its own shell, so 26-connected filling left tiny inward shells that fail the
/// print gate (*measured* on vtk_headsq at 1150: 3 extra carrier shells).
/// A region open to the first or last slice (e.g. a spinal canal cut by the slab) is
/// not a cavity. Returns the number of voxels filled.
/// \throws InvalidInput if the mask's label count does not match its grid.
std::size_t fill_cavities(Mask& mask);

}  // namespace ctmesh::segment
