#pragma once
/// \file commands.h
/// Registration functions of all subcommands, one per cmd_<name>.cpp.

#include "cli.h"

namespace ctmesh::cli {

void register_version(CLI::App& app);
void register_check(CLI::App& app);
void register_mc(CLI::App& app);
void register_info(CLI::App& app);
void register_phantom(CLI::App& app);
void register_reconstruct(CLI::App& app);
void register_tetra(CLI::App& app);
void register_run(CLI::App& app);
void register_report(CLI::App& app);
void register_smooth(CLI::App& app);
void register_compare(CLI::App& app);
void register_repair(CLI::App& app);
void register_export(CLI::App& app);

}  // namespace ctmesh::cli
