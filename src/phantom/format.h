#pragma once
// Internal helpers shared by the phantom sources (not part of the public API).

#include <sstream>
#include <string>

namespace ctmesh::phantom::detail {

inline constexpr double kPi = 3.14159265358979323846;

/// A double as text with all 17 significant digits, for error messages.
inline std::string num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

}  // namespace ctmesh::phantom::detail
