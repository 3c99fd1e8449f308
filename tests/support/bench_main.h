#pragma once
// The main() of every benchmark program (not a ctest): -h / --help prints the usage and exits 0;
// an exception ends in one line on stderr and exit 2, never an abort.

#include <cstdio>
#include <cstring>
#include <exception>

namespace ctmesh::test {

template <class Body>
int bench_main(int argc, char** argv, const char* usage, Body&& body) {
  for (int i = 1; i < argc; ++i)
    if (std::strcmp(argv[i], "-h") == 0 || std::strcmp(argv[i], "--help") == 0) {
      std::printf("%s\n", usage);
      return 0;
    }
  try {
    return body();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", argv[0], e.what());
    return 2;
  }
}

}  // namespace ctmesh::test
