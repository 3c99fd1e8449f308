#pragma once
/// \file signals.h
/// SIGINT / SIGTERM handling for the CLI: the handler removes every registered
/// temporary output file (core/atomic_file.h), prints one line and exits with
/// 128 + signal number. Only async-signal-safe calls are made in the handler.

namespace ctmesh {

/// Installs the handlers (idempotent).
void install_signal_handlers();

/// Registers a temporary file path for removal on a signal; returns a slot id,
/// or -1 when all slots are in use (the file is then still removed by AtomicFile
/// on normal failure paths).
int register_temp_file(const char* path);
/// Forgets a slot returned by register_temp_file().
void unregister_temp_file(int slot);

}  // namespace ctmesh
