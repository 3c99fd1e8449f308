#include "segment/components.h"

#include "core/errors.h"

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

}  // namespace

Components label_components(const Mask& mask, Connectivity connectivity, bool of_background) {
  check_mask(mask, "label_components");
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

std::size_t fill_cavities(Mask& mask) {
  check_mask(mask, "fill_cavities");
  const Components bg = label_components(mask, Connectivity::six, true);
  const int nx = mask.grid.nx, ny = mask.grid.ny, nz = mask.grid.nz;
  std::vector<char> open(bg.count() + 1, 0);  // background components touching the border
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const bool border = i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
        if (!border) continue;
        const std::int32_t c = bg.labels[mask.grid.index(i, j, k)];
        if (c > 0) open[static_cast<std::size_t>(c)] = 1;
      }
  std::size_t filled = 0;
  for (std::size_t v = 0; v < mask.labels.size(); ++v) {
    const std::int32_t c = bg.labels[v];
    if (c > 0 && !open[static_cast<std::size_t>(c)]) {
      mask.labels[v] = 1;
      ++filled;
    }
  }
  return filled;
}

}  // namespace ctmesh::segment
