#pragma once
/// \file stats.h
/// Small order statistics shared by the stages.

#include <algorithm>
#include <cstddef>
#include <vector>

namespace ctmesh {

/// The upper median of `v` (the element of rank size/2 after sorting); 0 for an empty vector.
inline double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace ctmesh
