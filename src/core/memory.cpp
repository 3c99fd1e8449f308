#include "core/memory.h"

#include <atomic>
#include <limits>
#include <unistd.h>

#include "core/errors.h"

namespace ctmesh {
namespace {
std::atomic<std::size_t> g_budget{0};
}

std::size_t physical_memory_bytes() {
  const long pages = ::sysconf(_SC_PHYS_PAGES);
  const long page_size = ::sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page_size <= 0) return 0;
  return static_cast<std::size_t>(pages) * static_cast<std::size_t>(page_size);
}

std::size_t memory_budget_bytes() {
  const std::size_t set = g_budget.load();
  if (set) return set;
  const std::size_t phys = physical_memory_bytes();
  return phys ? phys / 4 * 3 : (std::size_t{8} << 30);
}

void set_memory_budget_bytes(std::size_t bytes) { g_budget.store(bytes); }

void check_allocation(std::size_t bytes, const std::string& what) {
  const std::size_t budget = memory_budget_bytes();
  if (bytes > budget) {
    // MiB, or KiB below 1 MiB (a small --max-memory must not read "needs 0 MiB").
    const auto mib = [](std::size_t b) {
      return b < (std::size_t{1} << 20) ? std::to_string((b + 1023) >> 10) + " KiB" : std::to_string(b >> 20) + " MiB";
    };
    throw InvalidInput(what + ": needs " +
                       (bytes == std::numeric_limits<std::size_t>::max() ? std::string("more than 2^64 bytes")
                                                                         : mib(bytes)) +
                       ", more than the memory budget of " + mib(budget) + " (see --max-memory)");
  }
}

std::size_t saturating_mul(std::size_t a, std::size_t b) {
  if (a != 0 && b > std::numeric_limits<std::size_t>::max() / a) return std::numeric_limits<std::size_t>::max();
  return a * b;
}

}  // namespace ctmesh
