// libFuzzer target: NIfTI-1: .nii / .nii.gz, or a .hdr/.img pair split by fuzz::kSplit.
// Input layout: fuzz::lay_out() in fuzz_common.h; read through the public reader API.
#include "fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  ctmesh::fuzz::init();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  ctmesh::fuzz::run_one("nifti", data, size);
  return 0;
}
