// ctmesh: CT scans to smooth, watertight triangle and tetrahedral meshes.
// main() only dispatches: every command is a small file cmd_<name>.cpp that parses
// its options into the library's parameter structs, calls the library and prints
// the report. Exceptions are mapped to exit codes here (see cli.h, README).

#include <clocale>
#include <iostream>
#include <locale>
#include <new>

#include "cli.h"
#include "commands.h"
#include "core/errors.h"
#include "core/signals.h"

int main(int argc, char** argv) {
  // Fixed C locale: a decimal comma must never reach an output file.
  std::setlocale(LC_ALL, "C");
  std::locale::global(std::locale::classic());
  ctmesh::install_signal_handlers();

  namespace cli = ctmesh::cli;
  CLI::App app{"ctmesh: CT scans to smooth, watertight, high-quality triangle and tetrahedral meshes"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("ctmesh ") + CTMESH_VERSION);
  for (cli::Register reg : {
           &cli::register_version,
           &cli::register_check,
           &cli::register_mc,
           &cli::register_info,
           &cli::register_phantom,
           &cli::register_reconstruct,
           &cli::register_tetra,
           &cli::register_run,
           &cli::register_report,
           &cli::register_smooth,
           &cli::register_compare,
           &cli::register_repair,
           &cli::register_export,
       })
    reg(app);
  cli::add_global_options(app);  // after the commands: adds --max-memory to each of them

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::RuntimeError& e) {
    return e.get_exit_code();  // a command chose its exit code (e.g. gate failed) and printed why
  } catch (const CLI::ParseError& e) {
    std::cerr << "ctmesh: " << e.what() << " (see 'ctmesh --help')\n";
    return cli::kBadInput;
  } catch (...) {
    std::string message;
    const int code = cli::exit_code_of_current_exception(message);
    std::cerr << "ctmesh: " << message << "\n";
    return code;
  }
  return cli::kOk;
}
