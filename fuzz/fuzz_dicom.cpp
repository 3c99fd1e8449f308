// libFuzzer target: the DICOM series reader (GDCM): up to 4 slices split by fuzz::kSplit, read as a folder.
// Input layout: fuzz::lay_out() in fuzz_common.h; read through the public reader API.
#include "fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  ctmesh::fuzz::init();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  ctmesh::fuzz::run_one("dicom", data, size);
  return 0;
}
