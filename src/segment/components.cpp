#include "segment/components.h"

#include "core/errors.h"

#include <algorithm>
#include <string>

namespace ctmesh::segment {
namespace {

void check_mask(const Mask& mask, const char* fn) {
  if (mask.labels.size() != mask.grid.voxel_count() || mask.grid.nx < 1 || mask.grid.ny < 1 || mask.grid.nz < 1)
    throw InvalidInput(std::string(fn) + ": mask has " + std::to_string(mask.labels.size()) +
                       " labels but its grid " + std::to_string(mask.grid.nx) + "x" + std::to_string(mask.grid.ny) +
                       "x" + std::to_string(mask.grid.nz) + " has " + std::to_string(mask.grid.voxel_count()) +
                       " voxels");
}

Components label_whole_grid(const Mask& mask, Connectivity connectivity, bool of_background) {
  const int nx = mask.grid.nx, ny = mask.grid.ny, nz = mask.grid.nz;
  const std::size_t n = mask.grid.voxel_count();
  const std::size_t sx = 1, sy = static_cast<std::size_t>(nx), sz = sy * static_cast<std::size_t>(ny);

  // Neighbour offsets (di, dj, dk) of the chosen connectivity.
  struct Off { int di, dj, dk; };
  std::vector<Off> offs;
  for (int dk = -1; dk <= 1; ++dk)
    for (int dj = -1; dj <= 1; ++dj)
      for (int di = -1; di <= 1; ++di) {
        const int nonzero = (di != 0) + (dj != 0) + (dk != 0);
        if (nonzero == 0) continue;
        if (connectivity == Connectivity::six && nonzero != 1) continue;
        offs.push_back({di, dj, dk});
      }

  Components out;
  out.box = VoxelBox::whole(mask.grid);
  out.labels.assign(n, 0);
  const auto member = [&](std::size_t v) { return (mask.labels[v] != 0) != of_background; };
  std::vector<std::size_t> queue;
  for (std::size_t seed = 0; seed < n; ++seed) {
    if (!member(seed) || out.labels[seed] != 0) continue;
    const std::int32_t id = static_cast<std::int32_t>(out.sizes.size() + 1);
    out.labels[seed] = id;
    queue.clear();
    queue.push_back(seed);
    // The queue is only appended to; `head` walks it (breadth first, no reallocation churn).
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const std::size_t v = queue[head];
      const int i = static_cast<int>(v % sy);
      const int j = static_cast<int>((v / sy) % static_cast<std::size_t>(ny));
      const int k = static_cast<int>(v / sz);
      for (const Off& o : offs) {
        const int a = i + o.di, b = j + o.dj, c = k + o.dk;
        if (a < 0 || b < 0 || c < 0 || a >= nx || b >= ny || c >= nz) continue;
        const std::size_t w = static_cast<std::size_t>(a) * sx + static_cast<std::size_t>(b) * sy +
                              static_cast<std::size_t>(c) * sz;
        if (out.labels[w] != 0 || !member(w)) continue;
        out.labels[w] = id;
        queue.push_back(w);
      }
    }
    out.sizes.push_back(queue.size());
  }
  return out;
}

/// Copies the labels of a cropped mask (crop_mask(mask, box)) back into their places in `mask`.
void paste_box(const Mask& sub, const VoxelBox& box, Mask& mask) {
  const std::size_t w = static_cast<std::size_t>(box.size(0));
  auto from = sub.labels.begin();
  for (int k = box.lo[2]; k <= box.hi[2]; ++k)
    for (int j = box.lo[1]; j <= box.hi[1]; ++j, from += static_cast<std::ptrdiff_t>(w))
      std::copy(from, from + static_cast<std::ptrdiff_t>(w),
                mask.labels.begin() + static_cast<std::ptrdiff_t>(mask.grid.index(box.lo[0], j, k)));
}

std::size_t fill_cavities_whole_grid(Mask& mask) {
  const Components bg = label_components(mask, Connectivity::six, true);
  const int nx = mask.grid.nx, ny = mask.grid.ny, nz = mask.grid.nz;
  std::vector<char> open(bg.count() + 1, 0);  // background components touching the border
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const bool border = i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
        if (!border) continue;
        const std::int32_t c = bg.at(i, j, k);
        if (c > 0) open[static_cast<std::size_t>(c)] = 1;
      }
  std::size_t filled = 0;
  for (std::size_t v = 0; v < mask.labels.size(); ++v) {
    const std::int32_t c = bg.labels[v];  // bg covers the whole grid: box order = memory order
    if (c > 0 && !open[static_cast<std::size_t>(c)]) {
      mask.labels[v] = 1;
      ++filled;
    }
  }
  return filled;
}

}  // namespace

VoxelBox foreground_box(const Mask& mask, int margin_voxels) {
  check_mask(mask, "foreground_box");
  const Grid& G = mask.grid;
  VoxelBox b;
  b.lo[0] = G.nx;
  b.lo[1] = G.ny;
  b.lo[2] = G.nz;
  for (int k = 0; k < G.nz; ++k)
    for (int j = 0; j < G.ny; ++j) {
      const std::size_t row = G.index(0, j, k);
      int first = -1, last = -1;
      for (int i = 0; i < G.nx; ++i)
        if (mask.labels[row + static_cast<std::size_t>(i)] != 0) {
          if (first < 0) first = i;
          last = i;
        }
      if (first < 0) continue;
      b.lo[0] = std::min(b.lo[0], first);
      b.hi[0] = std::max(b.hi[0], last);
      b.lo[1] = std::min(b.lo[1], j);
      b.hi[1] = std::max(b.hi[1], j);
      b.lo[2] = std::min(b.lo[2], k);
      b.hi[2] = std::max(b.hi[2], k);
    }
  if (b.hi[0] < 0) return VoxelBox{};
  const int n[3] = {G.nx, G.ny, G.nz};
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = std::max(0, b.lo[a] - margin_voxels);
    b.hi[a] = std::min(n[a] - 1, b.hi[a] + margin_voxels);
  }
  return b;
}

Mask crop_mask(const Mask& mask, const VoxelBox& box) {
  check_mask(mask, "crop_mask");
  const Grid& G = mask.grid;
  if (box.empty() || box.lo[0] < 0 || box.lo[1] < 0 || box.lo[2] < 0 || box.hi[0] >= G.nx || box.hi[1] >= G.ny ||
      box.hi[2] >= G.nz)
    throw InvalidParameter("crop_mask: the box is empty or leaves the grid");
  Mask sub;
  sub.grid = G;
  sub.grid.nx = box.hi[0] - box.lo[0] + 1;
  sub.grid.ny = box.hi[1] - box.lo[1] + 1;
  sub.grid.nz = box.hi[2] - box.lo[2] + 1;
  sub.grid.slice_z_mm.assign(G.slice_z_mm.begin() + box.lo[2], G.slice_z_mm.begin() + box.hi[2] + 1);
  const double z0 = sub.grid.slice_z_mm.front();
  for (double& z : sub.grid.slice_z_mm) z -= z0;
  sub.labels.resize(sub.grid.voxel_count());
  for (int k = 0; k < sub.grid.nz; ++k)
    for (int j = 0; j < sub.grid.ny; ++j) {
      const auto from = mask.labels.begin() + static_cast<std::ptrdiff_t>(G.index(box.lo[0], j + box.lo[1], k + box.lo[2]));
      std::copy(from, from + sub.grid.nx, sub.labels.begin() + static_cast<std::ptrdiff_t>(sub.grid.index(0, j, k)));
    }
  return sub;
}

Components label_components(const Mask& mask, Connectivity connectivity, bool of_background) {
  check_mask(mask, "label_components");
  if (of_background) return label_whole_grid(mask, connectivity, true);
  const VoxelBox box = foreground_box(mask, 0);
  if (box.empty()) return Components{};
  if (box == VoxelBox::whole(mask.grid)) return label_whole_grid(mask, connectivity, false);
  // The box scanned in memory order visits its voxels in the whole grid's memory order, so the
  // components get the same numbers as a search of the whole grid.
  Components out = label_whole_grid(crop_mask(mask, box), connectivity, false);
  out.box = box;
  return out;
}

std::size_t fill_cavities(Mask& mask) {
  check_mask(mask, "fill_cavities");
  const VoxelBox box = foreground_box(mask, 1);
  if (box.empty()) return 0;
  if (box == VoxelBox::whole(mask.grid)) return fill_cavities_whole_grid(mask);
  Mask sub = crop_mask(mask, box);
  const std::size_t filled = fill_cavities_whole_grid(sub);
  if (filled == 0) return 0;
  paste_box(sub, box, mask);
  return filled;
}

}  // namespace ctmesh::segment
