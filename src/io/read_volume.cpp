// read_volume(): picks the reader by content first (magic bytes), then by extension
// or folder contents, and applies what every format shares: unit decision, common
// warnings and the final validation.

#include "io/read_volume.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "core/errors.h"
#include "io/io_detail.h"

namespace ctmesh::io {

namespace fs = std::filesystem;
using namespace detail;

void ReadVolumeParams::validate() const {
  for (int a = 0; a < 3; ++a)
    if (!(stack_spacing_mm[static_cast<std::size_t>(a)] > 0.0) || !std::isfinite(stack_spacing_mm[static_cast<std::size_t>(a)]))
      throw InvalidParameter("ReadVolumeParams.stack_spacing_mm[" + std::to_string(a) + "] = " +
                             std::to_string(stack_spacing_mm[static_cast<std::size_t>(a)]) + " must be finite and > 0");
  if (!std::isfinite(stack_rescale_slope) || stack_rescale_slope == 0.0)
    throw InvalidParameter("ReadVolumeParams.stack_rescale_slope = " + std::to_string(stack_rescale_slope) +
                           " must be finite and non-zero");
  if (!std::isfinite(stack_rescale_intercept))
    throw InvalidParameter("ReadVolumeParams.stack_rescale_intercept must be finite");
}

namespace {

std::string head_bytes(const fs::path& p, std::size_t n) {
  std::ifstream in(p, std::ios::binary);
  std::string s(n, '\0');
  in.read(&s[0], static_cast<std::streamsize>(n));
  s.resize(static_cast<std::size_t>(std::max<std::streamsize>(0, in.gcount())));
  return s;
}

}  // namespace

ReadVolumeResult read_volume(const fs::path& input, const ReadVolumeParams& params) {
  params.validate();
  std::error_code ec;
  const auto st = fs::status(input, ec);
  Partial part;
  if (!ec && fs::is_regular_file(st)) {
    const std::string head = head_bytes(input, 352);
    std::string ext = lower(input.extension().string());
    if (head.rfind("NRRD000", 0) == 0) {
      part = read_nrrd(input);
    } else {
      fail(input, "unrecognised volume format (expected NRRD)");
    }
  } else if (!ec && fs::is_directory(st)) {
    fail(input, "folder input is not supported yet (expected an NRRD file)");
  } else {
    fail(input, "not found");
  }

  Volume& v = part.volume;
  v.source = input.string();
  decide_unit(v, part.unit_hint, part.unit_reason, params, part.report);
  if (v.grid.nz > 1) {
    const double uneven = v.grid.slice_step_unevenness();
    if (uneven > 0.01) {
      std::ostringstream s;
      s << "uneven slice spacing: steps deviate up to " << uneven * 100.0 << " % from the mean "
        << v.grid.mean_slice_step_mm() << " mm (true slice positions kept)";
      part.report.warnings.push_back(s.str());
    }
  }
  if (v.grid.mirrored())
    part.report.warnings.push_back("index axes are left-handed in LPS (det = -1): meshes flip winding in the patient frame");
  v.validate();
  return {std::move(part.volume), std::move(part.report)};
}

nlohmann::json to_json(const ReadVolumeReport& r) {
  nlohmann::json j;
  j["format"] = r.format;
  j["files_read"] = r.files_read;
  j["stored_type"] = r.stored_type;
  j["encoding"] = r.encoding;
  j["declared_space"] = r.declared_space;
  j["unit_reason"] = r.unit_reason;
  j["rescale_slope"] = r.rescale_slope;
  j["rescale_intercept"] = r.rescale_intercept;
  j["per_slice_rescale"] = r.per_slice_rescale;
  j["gantry_tilt_deg"] = r.gantry_tilt_deg;
  j["tilt_resampled"] = r.tilt_resampled;
  j["warnings"] = r.warnings;
  return j;
}

}  // namespace ctmesh::io
