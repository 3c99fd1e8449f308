#pragma once
/// \file cli.h
/// Conventions shared by every `ctmesh <command>`:
/// * exit codes (ExitCode below), one-line errors naming the file and the reason;
/// * --quiet (no progress, no human-readable report) and --json / --report FILE;
/// * outputs written through core/atomic_file.h, so a failure leaves no partial file.
/// Each command lives in its own cmd_<name>.cpp and registers itself in main.cpp.

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace ctmesh::cli {

/// Process exit codes, documented in the README.
enum ExitCode : int {
  kOk = 0,            ///< success (and the gate passed, where there is one)
  kCheckFailed = 1,   ///< a check or quality gate failed; the report says which rule
  kBadInput = 2,      ///< bad usage, unreadable or invalid input
  kOutputFailed = 3,  ///< an output file could not be written
  kInternal = 4,      ///< an external tool or an internal invariant failed
};

/// Options every command has.
struct CommonOptions {
  bool quiet = false;        ///< --quiet: no progress and no human-readable report
  bool json = false;         ///< --json: print the report as JSON on stdout
  std::string report_path;   ///< --report FILE: also write the JSON report there
};

/// Adds --quiet, --json and --report to a subcommand.
void add_common_options(CLI::App& cmd, CommonOptions& options);

/// Adds the options every command shares that act on the whole process, to `app` and to
/// each of its (already registered) subcommands, so both `ctmesh --max-memory 512 mc ...`
/// and `ctmesh mc ... --max-memory 512` work:
/// * --max-memory MIB: memory budget (core/memory.h) for everything sized by an input;
///   0 = the default, 75 % of physical memory. Inputs that would need more are refused
///   with a message saying how much they need (exit 2).
void add_global_options(CLI::App& app);

/// Enables progress output when stderr is a terminal and neither --quiet nor --json is given.
void apply_common_options(const CommonOptions& options);

/// Prints `report` as JSON on stdout when --json, writes it to --report atomically.
/// `human` is printed on stdout otherwise unless --quiet.
void emit_report(const CommonOptions& options, const nlohmann::json& report, const std::string& human);

/// Prints each warning on stderr as "ctmesh COMMAND: warning: TEXT" (one line each), unless
/// --quiet or --json: what a user must know (not HU, tilt, metal, a large volume change) is
/// not left in the JSON report alone.
void print_warnings(const CommonOptions& options, const std::string& command, const std::vector<std::string>& warnings);

/// Refuses a mesh output before any work: an extension exporters::write_mesh() has no writer
/// for (InvalidParameter listing the supported ones) or a folder that does not exist (IoError).
void require_mesh_output(const std::string& output);

/// Parses "X,Y,Z" (three finite numbers). Throws InvalidParameter naming `option`.
std::array<double, 3> parse_triple(const std::string& text, const std::string& option);

/// Lower-cased extension including the dot, with ".nii.gz"-style double extensions kept.
std::string lower_extension(const std::filesystem::path& path);

/// Maps the exception being handled (call inside a catch block) to the documented exit
/// code and sets `message` to the one-line error text (without the "ctmesh: " prefix):
/// InvalidParameter and InvalidInput -> kBadInput, GateFailed -> kCheckFailed, IoError -> kOutputFailed,
/// ExternalToolError, bad_alloc and anything else -> kInternal. Used by main() and by
/// `ctmesh run --batch`, so a case in a batch fails with the same code as on its own.
int exit_code_of_current_exception(std::string& message);

/// The signature of a command registration function: adds the subcommand to `app`
/// and sets its callback. The callback returns through the exception mapping in
/// main.cpp or by throwing CLI::RuntimeError(code) for a non-zero exit without error.
using Register = void (*)(CLI::App& app);

}  // namespace ctmesh::cli
