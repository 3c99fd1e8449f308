#include "cli.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <new>
#include <sstream>
#include <unistd.h>

#include "core/atomic_file.h"
#include "core/errors.h"
#include "core/memory.h"
#include "core/progress.h"
#include "exporters/export.h"

namespace ctmesh::cli {

void add_common_options(CLI::App& cmd, CommonOptions& options) {
  cmd.add_flag("-q,--quiet", options.quiet, "No progress display and no human-readable report");
  cmd.add_flag("--json", options.json, "Print the report as JSON on stdout");
  cmd.add_option("--report", options.report_path, "Also write the JSON report to this file");
}

void add_global_options(CLI::App& app) {
  const std::string help = "Memory budget in MiB for data sized by the input (default 0 = 75 % of physical memory, " +
                           std::to_string(memory_budget_bytes() >> 20) + " MiB here)";
  auto set_budget = [](double mib) { set_memory_budget_bytes(static_cast<std::size_t>(mib * 1048576.0)); };
  app.add_option_function<double>("--max-memory", set_budget, help)->check(CLI::NonNegativeNumber);
  for (CLI::App* sub : app.get_subcommands({}))
    sub->add_option_function<double>("--max-memory", set_budget, help)->check(CLI::NonNegativeNumber);
}

void apply_common_options(const CommonOptions& options) {
  set_progress_enabled(!options.quiet && !options.json && ::isatty(2));
}

void emit_report(const CommonOptions& options, const nlohmann::json& report, const std::string& human) {
  if (!options.report_path.empty()) {
    write_file_atomically(options.report_path, [&](const std::filesystem::path& tmp) {
      std::ofstream out(tmp);
      out << report.dump(2) << "\n";
      out.close();
      if (!out) throw IoError(options.report_path + ": cannot write the report");
    });
  }
  if (options.json)
    std::cout << report.dump(2) << std::endl;
  else if (!options.quiet && !human.empty())
    std::cout << human << std::flush;
}

void print_warnings(const CommonOptions& options, const std::string& command, const std::vector<std::string>& warnings) {
  if (options.quiet || options.json) return;
  for (const std::string& w : warnings) std::fprintf(stderr, "ctmesh %s: warning: %s\n", command.c_str(), w.c_str());
}

int exit_code_of_current_exception(std::string& message) {
  try {
    throw;
  } catch (const InvalidParameter& e) {
    message = std::string("invalid option: ") + e.what();
    return kBadInput;
  } catch (const InvalidInput& e) {
    message = e.what();
    return kBadInput;
  } catch (const GateFailed& e) {
    message = e.what();
    return kCheckFailed;
  } catch (const IoError& e) {
    message = e.what();
    return kOutputFailed;
  } catch (const ExternalToolError& e) {
    message = e.what();
    return kInternal;
  } catch (const std::bad_alloc&) {
    message = "out of memory (see --max-memory)";
    return kInternal;
  } catch (const std::exception& e) {
    message = std::string("internal error: ") + e.what();
    return kInternal;
  } catch (...) {
    message = "internal error: unknown exception";
    return kInternal;
  }
}

void require_mesh_output(const std::string& output) {
  const std::filesystem::path out(output);
  if (!exporters::is_supported_mesh_path(out)) {
    std::string list;
    for (const auto& e : exporters::supported_mesh_extensions()) list += (list.empty() ? "" : ", ") + e;
    throw InvalidParameter("-o " + output + ": unsupported mesh format (use one of " + list + ")");
  }
  const std::filesystem::path dir = out.has_parent_path() ? out.parent_path() : std::filesystem::path(".");
  if (!std::filesystem::is_directory(dir)) throw IoError(output + ": output folder " + dir.string() + " does not exist");
  if (::access(dir.c_str(), W_OK) != 0)
    throw IoError(output + ": cannot write into the output folder " + dir.string() + ": " + std::strerror(errno));
}

std::array<double, 3> parse_triple(const std::string& text, const std::string& option) {
  std::array<double, 3> v{};
  std::stringstream s(text);
  std::string part;
  int n = 0;
  while (std::getline(s, part, ',')) {
    if (n >= 3) throw InvalidParameter(option + ": expected three comma-separated numbers, got '" + text + "'");
    try {
      std::size_t used = 0;
      v[n] = std::stod(part, &used);
      if (used != part.size() || !std::isfinite(v[n])) throw std::invalid_argument("");
    } catch (const std::exception&) {
      throw InvalidParameter(option + ": '" + part + "' is not a number");
    }
    ++n;
  }
  if (n != 3) throw InvalidParameter(option + ": expected three comma-separated numbers, got '" + text + "'");
  return v;
}

std::string lower_extension(const std::filesystem::path& path) {
  std::string name = path.filename().string();
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  for (const char* dbl : {".nii.gz", ".tar.gz"})
    if (name.size() > std::string(dbl).size() && name.compare(name.size() - std::strlen(dbl), std::string::npos, dbl) == 0)
      return dbl;
  const auto dot = name.rfind('.');
  return dot == std::string::npos || dot == 0 ? std::string() : name.substr(dot);
}

}  // namespace ctmesh::cli
