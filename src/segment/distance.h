#pragma once
/// \file distance.h
/// Exact Euclidean distance transforms of masks in millimetres, on the true
/// (possibly anisotropic and unevenly spaced) voxel grid.

#include "core/volume.h"

#include <limits>
#include <vector>

namespace ctmesh::segment {

/// Squared Euclidean distance (mm²) from every voxel centre to the nearest voxel
/// centre with `labels != 0` ("feature" voxels), in the grid frame: x = i * spacing_x_mm,
/// y = j * spacing_y_mm, z = slice_z_mm[k] (true slice positions, uneven steps allowed).
///
/// Separable exact EDT of Felzenszwalb & Huttenlocher (2012, "Distance transforms of
/// sampled functions"): one lower envelope of parabolas per grid line and axis, with the
/// sample positions of that axis (which is what makes uneven slice steps exact).
/// Lines are processed in parallel with TBB. O(voxels) per axis.
/// Feature voxels get 0. When the mask has no feature voxel every value is +infinity.
/// \throws InvalidInput if the mask's grid is invalid or its label count does not match.
std::vector<float> squared_distance_mm2(const Mask& mask);

/// Signed distance (mm) of a mask, positive outside, negative inside, same layout as the mask.
///
/// * voxel outside the mask (label 0): + distance to the nearest mask voxel centre;
/// * voxel inside the mask (label != 0): − distance to the nearest background voxel centre.
///
/// Neighbouring inside/outside voxels therefore carry −s and +s with the same magnitude
/// along an axis, so the zero crossing of the linear interpolation lies halfway between
/// them, i.e. on the boundary of the voxel mask (the 0.5 level of the mask).
/// No value is ever 0. An empty mask gives +infinity everywhere, a full mask −infinity.
/// \throws InvalidInput if the mask's grid is invalid or its label count does not match.
std::vector<float> signed_distance_mm(const Mask& mask);

/// Values of a field on a box of a grid, in box order (VoxelBox); +infinity outside the box.
struct BoxField {
  VoxelBox box;               ///< empty when the field is +infinity everywhere
  std::vector<float> values;  ///< box.voxel_count() values
  float at(int i, int j, int k) const {
    return box.contains(i, j, k) ? values[box.index(i, j, k)] : std::numeric_limits<float>::infinity();
  }
};

/// signed_distance_mm() near the mask only: exact (the same values) on the mask's bounding box
/// grown by `margin_voxels` on every side (clamped to the grid), +infinity elsewhere, and only
/// that box is stored. What an orientation field needs, which is sampled within a voxel of the
/// boundary: a bone that fills 1 % of a 512 x 512 x 300 volume costs 1 % of the full transform
/// in time and memory. Exact inside the box because every mask voxel lies in it, and for an
/// inside voxel the box's border layer (background, since margin_voxels >= 1) is at least as
/// near as any background voxel beyond it (projection onto a box does not lengthen distances).
/// An empty mask gives an empty box.
/// \throws InvalidParameter if margin_voxels < 1; InvalidInput as signed_distance_mm().
BoxField signed_distance_near_mm(const Mask& mask, int margin_voxels);

}  // namespace ctmesh::segment
