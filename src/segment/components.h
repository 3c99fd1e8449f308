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
  /// The part of the grid the labels cover: every component lies in it (for foreground
  /// components the foreground's bounding box, for background ones the whole grid; empty when
  /// there is no component). Nothing outside it is stored, so a small bone in a large volume
  /// costs little memory.
  VoxelBox box;
  /// Per voxel of `box`, in box order: 0 = not part of any component, else 1..count().
  /// Components are numbered in the order of their first voxel in the grid's memory order.
  std::vector<std::int32_t> labels;
  /// sizes[c - 1] = number of voxels of component c.
  std::vector<std::size_t> sizes;
  std::size_t count() const { return sizes.size(); }
  /// Label of grid voxel (i, j, k): 0 outside `box`.
  std::int32_t at(int i, int j, int k) const { return box.contains(i, j, k) ? labels[box.index(i, j, k)] : 0; }
};

/// Bounding box of the voxels with label != 0, grown by `margin_voxels` (>= 0) on every side and
/// clamped to the grid; empty() when the mask has no such voxel.
VoxelBox foreground_box(const Mask& mask, int margin_voxels);

/// The part of `mask` inside `box` (non-empty, within the grid) as a mask of its own: same
/// spacing, slice positions shifted to start at 0 (only differences count).
Mask crop_mask(const Mask& mask, const VoxelBox& box);

/// Labels the connected components of the voxels whose label is != 0
/// (or == 0 when `of_background` is true), with a breadth-first flood fill on an
/// explicit queue. O(voxels · neighbours); foreground components are searched and stored only
/// in the foreground's bounding box (Components::box; same labels and numbering as a search of
/// the whole grid).
/// \throws InvalidInput if the mask's label count does not match its grid.
Components label_components(const Mask& mask, Connectivity connectivity = Connectivity::six,
                            bool of_background = false);

/// Fills the cavities of a mask: background regions (6-connected) that do not touch the
/// border of the volume are set to 1. 6-connected background, not 26: marching cubes of the
/// mask (the reconstruction's carrier) closes a pocket that leaks only through a voxel edge or
/// corner into its own shell, so 26-connected filling left tiny inward shells that fail the
/// print gate (*measured* on vtk_headsq at 1150: 3 extra carrier shells).
/// A region open to the first or last slice (e.g. a spinal canal cut by the slab) is
/// not a cavity. Works in the mask's bounding box grown by one voxel: its border layer is
/// background connected to the volume's border (or is that border), so the result is the same
/// as on the whole grid. Returns the number of voxels filled.
/// \throws InvalidInput if the mask's label count does not match its grid.
std::size_t fill_cavities(Mask& mask);

}  // namespace ctmesh::segment
