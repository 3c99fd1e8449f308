#include <iostream>

#include "commands.h"

namespace ctmesh::cli {

void register_version(CLI::App& app) {
  auto* cmd = app.add_subcommand("version", "Print the ctmesh version");
  cmd->callback([]() { std::cout << "ctmesh " << CTMESH_VERSION << "\n"; });
}

}  // namespace ctmesh::cli
