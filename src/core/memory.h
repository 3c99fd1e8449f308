#pragma once
/// \file memory.h
/// Memory budget for allocations whose size comes from untrusted input (file
/// headers, user options). Readers call check_allocation() before allocating so
/// that a header announcing a huge volume is refused with a clear message
/// instead of exhausting the machine.

#include <cstddef>
#include <string>

namespace ctmesh {

/// Physical memory of this machine in bytes (0 if unknown).
std::size_t physical_memory_bytes();

/// Current budget in bytes. Default: 75 % of physical memory (8 GiB if unknown).
std::size_t memory_budget_bytes();
/// Sets the budget (the CLI's --max-memory); 0 restores the default.
void set_memory_budget_bytes(std::size_t bytes);

/// Throws InvalidInput "<what>: needs N MiB, more than the memory budget of M MiB"
/// when `bytes` exceeds the budget (overflowed products should be passed as SIZE_MAX).
void check_allocation(std::size_t bytes, const std::string& what);

/// a * b, or SIZE_MAX on overflow.
std::size_t saturating_mul(std::size_t a, std::size_t b);

}  // namespace ctmesh
