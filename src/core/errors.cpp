#include "core/errors.h"

namespace ctmesh::detail {

void assertion_failed(const char* expr, const char* file, int line) {
  throw std::logic_error(std::string("internal error: assertion '") + expr + "' failed at " + file +
                         ":" + std::to_string(line));
}

}  // namespace ctmesh::detail
