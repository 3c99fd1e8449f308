#pragma once
/// \file errors.h
/// The exception hierarchy of ctmesh. Every public function documents which of
/// these it throws; third-party failures are translated at the stage boundary.
/// Outcomes of checks ("not watertight") are never exceptions: they go in reports.

#include <stdexcept>
#include <string>

namespace ctmesh {

/// A parameter struct field is outside its documented range. The message names
/// the struct, the field and the offending value.
class InvalidParameter : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// The input is unusable: missing or unreadable file, malformed content,
/// inconsistent header, NaN values, empty volume, too large for the memory
/// budget, ... The message names the file (when there is one) and the reason.
/// Readers throw this for every problem with their input (CLI exit code 2).
class InvalidInput : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// An output file could not be written (CLI exit code 3).
class IoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A mesh failed a quality gate where passing it is required (for example exporters::export_mesh()
/// refusing to write a mesh that fails the print gate, or breaks under float32 rounding).
/// The message names the file and the first failed rule (CLI exit code 1).
class GateFailed : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// An external library or tool (TetGen, GDCM, libzip, ...) failed.
class ExternalToolError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A run was interrupted by SIGINT or SIGTERM (see core/cancel.h).
class Interrupted : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

namespace detail {
[[noreturn]] void assertion_failed(const char* expr, const char* file, int line);
}  // namespace detail

}  // namespace ctmesh

/// Internal invariant check: throws std::logic_error with file and line in
/// debug builds (NDEBUG not defined); compiled out in release builds.
#ifndef NDEBUG
#define CTMESH_ASSERT(expr) \
  ((expr) ? static_cast<void>(0) : ::ctmesh::detail::assertion_failed(#expr, __FILE__, __LINE__))
#else
#define CTMESH_ASSERT(expr) static_cast<void>(0)
#endif
