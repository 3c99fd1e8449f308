// libFuzzer target: PLY (ASCII, binary little and big endian).
// Input layout: fuzz::lay_out() in fuzz_common.h; read through the public reader API.
#include "fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  ctmesh::fuzz::init();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  ctmesh::fuzz::run_one("ply", data, size);
  return 0;
}
